//! Why a console action was refused, in the console's own terms. The HTTP
//! layer alone chooses status codes for these (`http/error.rs`). Errors of
//! the adapters below convert where they are defined (`journal`,
//! `recording`), so this file depends on nothing but the lease's refusals.

use crate::access::LeaseError;
use crate::control::ControlError;
use crate::ids::SessionId;
use crate::learning::PlanId;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConsoleError {
    /// A request field is out of bounds or malformed.
    #[error("{field}: {message}")]
    Invalid { field: String, message: String },
    #[error(transparent)]
    Access(#[from] LeaseError),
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
    #[error("the emergency stop is latched; reset it first")]
    EstopLatched,
    /// The link cannot take motion now (no controller listens, say).
    #[error("the robot link is not ready: {0}")]
    LinkNotReady(String),
    #[error("another trial is executing on the robot")]
    RobotBusy,
    /// Auto-approval was turned off (or narrowed) while the plan was made.
    #[error("auto-approval no longer admits this plan; approve it by hand")]
    AutoApprovalWithdrawn,
    #[error("a trial is still stopping")]
    TrialStopping,
    #[error("the console is shutting down")]
    ShuttingDown,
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
            ControlError::ShuttingDown => ConsoleError::ShuttingDown,
            ControlError::EstopLatched => ConsoleError::EstopLatched,
            ControlError::LinkNotReady(reason) => ConsoleError::LinkNotReady(reason),
            ControlError::RobotBusy => ConsoleError::RobotBusy,
            ControlError::TrialStopping => ConsoleError::TrialStopping,
            ControlError::ThreadGone => ConsoleError::Internal(e.to_string()),
        }
    }
}

impl From<crate::journal::JournalError> for ConsoleError {
    fn from(e: crate::journal::JournalError) -> ConsoleError {
        ConsoleError::Storage(e.to_string())
    }
}

impl From<crate::access::AccessError> for ConsoleError {
    fn from(e: crate::access::AccessError) -> ConsoleError {
        use crate::access::AccessError as A;
        match e {
            A::Unauthenticated(why) => ConsoleError::Unauthenticated(why),
            A::Forbidden(why) => ConsoleError::Forbidden(why),
            A::SignInsBusy => ConsoleError::SignInsBusy,
            A::Throttled { retry_after_s } => ConsoleError::Throttled { retry_after_s },
            A::Lease(e) => ConsoleError::Access(e),
            A::Storage(why) => ConsoleError::Storage(why),
            A::Unavailable(why) => ConsoleError::Unavailable(why),
        }
    }
}

impl From<crate::registration::PosesFull> for ConsoleError {
    fn from(e: crate::registration::PosesFull) -> ConsoleError {
        ConsoleError::invalid("poses", e.to_string())
    }
}
