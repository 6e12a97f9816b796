//! Typed ids, so that a trial number, a plan or a count is never passed
//! where a session is meant.
//!
//! A session's number: the journal hands them out from 1 up and never
//! again; the API documents 0 to 2³¹ − 1 in paths (a larger one names no
//! session).

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct SessionId(pub u64);

impl std::fmt::Display for SessionId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

impl std::str::FromStr for SessionId {
    type Err = std::num::ParseIntError;
    fn from_str(s: &str) -> Result<SessionId, Self::Err> {
        s.parse().map(SessionId)
    }
}
