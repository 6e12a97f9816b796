//! Why access was refused. The console's error converts these into its own
//! variants (`error.rs`), so the HTTP layer still chooses status codes in
//! one place.

use super::LeaseError;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AccessError {
    /// No credentials, or ones that are not (or no longer) valid.
    #[error("{0}")]
    Unauthenticated(String),
    /// Credentials that do not allow this request (a missing CSRF token, a
    /// foreign Origin, a proxy user without a role).
    #[error("{0}")]
    Forbidden(String),
    /// More sign-ins at once than passwords may be checked.
    #[error("too many sign-ins at once; retry in 1 s")]
    SignInsBusy,
    /// Too many failed sign-ins; try again after this long.
    #[error("too many failed sign-ins; try again in {retry_after_s} s")]
    Throttled { retry_after_s: u64 },
    #[error(transparent)]
    Lease(#[from] LeaseError),
    /// The accounts or the journal could not be read.
    #[error("{0}")]
    Storage(String),
    /// A control change could not be journalled, or a thread not started.
    #[error("{0}")]
    Unavailable(String),
}

impl From<crate::journal::JournalError> for AccessError {
    fn from(e: crate::journal::JournalError) -> AccessError {
        AccessError::Storage(e.to_string())
    }
}
