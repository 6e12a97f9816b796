//! Why a console action was refused, in the console's own terms. The HTTP
//! layer alone chooses status codes for these (`http/error.rs`). The
//! components' own errors (`AccessError`, `ControlError`, `PosesFull`, the
//! journal's) convert here, refusals kept whole (`ConsoleError::Access`,
//! `ConsoleError::Control`), failures as the console's own.

use crate::access::{AccessError, LeaseError};
use crate::control::ControlError;
use crate::ids::SessionId;
use crate::learning::PlanId;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConsoleError {
    /// A request field is out of bounds or malformed.
    #[error("{field}: {message}")]
    Invalid { field: String, message: String },
    /// Who the caller is, or what they may do, refused it (`AccessError`).
    #[error(transparent)]
    Access(AccessError),
    #[error("no session {0}")]
    NoSession(SessionId),
    /// A stored session loaded for reading only.
    #[error("session {session} is {note}")]
    ReadOnly { session: SessionId, note: String },
    #[error("session {session} has no trial {trial}")]
    NoTrial { session: SessionId, trial: usize },
    /// An action on (or a read of) the pending plan, with none pending.
    #[error("session {0} has no command awaiting approval; plan first")]
    NothingPending(SessionId),
    /// The action does not fit the session's phase.
    #[error("cannot {action} while the session is {phase}")]
    WrongPhase { action: &'static str, phase: &'static str },
    #[error("the session has converged; change its settings to continue")]
    Converged,
    /// The approval names another plan than the one awaiting approval.
    #[error("plan_id {got} is not the command awaiting approval ({expected}); review the current plan")]
    StalePlan { expected: PlanId, got: PlanId },
    #[error("approve needs the plan_id of the command you reviewed (pending: {expected})")]
    MissingPlanId { expected: PlanId },
    /// The robot side refused it (`ControlError`: the e-stop latched, the
    /// link not ready, a trial running or stopping, shutting down).
    #[error(transparent)]
    Control(ControlError),
    /// Auto-approval was turned off (or narrowed) while the plan was made.
    #[error("auto-approval no longer admits this plan; approve it by hand")]
    AutoApprovalWithdrawn,
    /// The learner or the IK refused the plan (e.g. an unreachable path).
    #[error("{0}")]
    PlanRefused(String),
    /// A held pose could not be captured, or the poses do not register.
    #[error("registration: {0}")]
    Registration(String),
    #[error("calibration: {0}")]
    Calibration(String),
    #[error("floor: {0}")]
    Floor(String),
    #[error("no model {0}")]
    NoModel(u32),
    #[error("no sweep has been started")]
    NoSweep,
    #[error("a sweep is running; cancel it or wait for it")]
    SweepRunning,
    /// The journal or the data folder failed.
    #[error("storage failed: {0}")]
    Storage(String),
    /// A facility this machine lacks (e.g. any graphics adapter for plots).
    #[error("{0}")]
    Unavailable(String),
    #[error("{0}")]
    Internal(String),
}

impl ConsoleError {
    pub fn invalid(field: &str, message: impl std::fmt::Display) -> ConsoleError {
        ConsoleError::Invalid {
            field: field.to_string(),
            message: message.to_string(),
        }
    }
}

impl From<ControlError> for ConsoleError {
    fn from(e: ControlError) -> ConsoleError {
        match e {
            ControlError::ThreadGone => ConsoleError::Internal(e.to_string()),
            refused => ConsoleError::Control(refused),
        }
    }
}

impl From<crate::journal::JournalError> for ConsoleError {
    fn from(e: crate::journal::JournalError) -> ConsoleError {
        ConsoleError::Storage(e.to_string())
    }
}

impl From<AccessError> for ConsoleError {
    fn from(e: AccessError) -> ConsoleError {
        match e {
            // The console's own failures, whichever component met them.
            AccessError::Storage(why) => ConsoleError::Storage(why),
            AccessError::Unavailable(why) => ConsoleError::Unavailable(why),
            refused => ConsoleError::Access(refused),
        }
    }
}

impl From<LeaseError> for ConsoleError {
    fn from(e: LeaseError) -> ConsoleError {
        ConsoleError::Access(AccessError::Lease(e))
    }
}

impl From<crate::registration::PosesFull> for ConsoleError {
    fn from(e: crate::registration::PosesFull) -> ConsoleError {
        ConsoleError::invalid("poses", e.to_string())
    }
}
