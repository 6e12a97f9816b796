//! A session's phase as a pure state machine: what may happen next, and
//! nothing else. No I/O, no locks; unit-tested without sockets.

use std::sync::Arc;

use ilc_core::ilc::StopReason;

use crate::error::ConsoleError;
use crate::ids::SessionId;
use crate::learning::PlanId;

/// `P` is what a pending plan carries (the command and its preview).
pub enum Phase<P> {
    Ready,
    /// The law and the IK are running for the next trial.
    Planning,
    AwaitingApproval {
        plan: Arc<P>,
        plan_id: PlanId,
    },
    Executing {
        trial: usize,
        plan_id: PlanId,
    },
    Converged(StopReason),
}

/// A session's state as the API and its events name it: its phase, or
/// read-only for a stored session this console will show but never run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum SessionState {
    Ready,
    Planning,
    PendingApproval,
    Executing,
    Converged,
    ReadOnly,
}

impl SessionState {
    pub fn as_str(self) -> &'static str {
        match self {
            SessionState::Ready => "ready",
            SessionState::Planning => "planning",
            SessionState::PendingApproval => "pending_approval",
            SessionState::Executing => "executing",
            SessionState::Converged => "converged",
            SessionState::ReadOnly => "read_only",
        }
    }
}

impl<P> Phase<P> {
    pub fn state(&self) -> SessionState {
        match self {
            Phase::Ready => SessionState::Ready,
            Phase::Planning => SessionState::Planning,
            Phase::AwaitingApproval { .. } => SessionState::PendingApproval,
            Phase::Executing { .. } => SessionState::Executing,
            Phase::Converged(_) => SessionState::Converged,
        }
    }

    pub fn name(&self) -> &'static str {
        self.state().as_str()
    }

    fn wrong(&self, action: &'static str) -> ConsoleError {
        ConsoleError::WrongPhase {
            action,
            phase: self.name(),
        }
    }

    /// Ready → Planning.
    pub fn begin_planning(&mut self) -> Result<(), ConsoleError> {
        match self {
            Phase::Ready => {
                *self = Phase::Planning;
                Ok(())
            }
            Phase::Converged(_) => Err(ConsoleError::Converged),
            _ => Err(self.wrong("plan")),
        }
    }

    /// Planning → AwaitingApproval.
    pub fn planned(&mut self, plan: Arc<P>, plan_id: PlanId) {
        debug_assert!(matches!(self, Phase::Planning));
        *self = Phase::AwaitingApproval { plan, plan_id };
    }

    /// Planning → Ready (the plan failed).
    pub fn planning_failed(&mut self) {
        if matches!(self, Phase::Planning) {
            *self = Phase::Ready;
        }
    }

    pub fn pending(&self) -> Option<(&Arc<P>, &PlanId)> {
        match self {
            Phase::AwaitingApproval { plan, plan_id } => Some((plan, plan_id)),
            _ => None,
        }
    }

    /// Checks that `given` approves exactly the pending plan, without changing phase.
    pub fn check_approval(
        &self,
        session: SessionId,
        given: Option<&PlanId>,
    ) -> Result<(&Arc<P>, &PlanId), ConsoleError> {
        let (plan, plan_id) = self.pending().ok_or(ConsoleError::NothingPending(session))?;
        match given {
            None => Err(ConsoleError::MissingPlanId {
                expected: plan_id.clone(),
            }),
            Some(g) if g != plan_id => Err(ConsoleError::StalePlan {
                expected: plan_id.clone(),
                got: g.clone(),
            }),
            Some(_) => Ok((plan, plan_id)),
        }
    }

    /// AwaitingApproval → Executing, after [`Self::check_approval`].
    pub fn execute(&mut self, trial: usize) -> Result<Arc<P>, ConsoleError> {
        match std::mem::replace(self, Phase::Ready) {
            Phase::AwaitingApproval { plan, plan_id } => {
                *self = Phase::Executing { trial, plan_id };
                Ok(plan)
            }
            other => {
                let e = other.wrong("execute");
                *self = other;
                Err(e)
            }
        }
    }

    /// AwaitingApproval → Ready, handing back the dropped plan.
    pub fn drop_pending(&mut self, session: SessionId) -> Result<(Arc<P>, PlanId), ConsoleError> {
        match std::mem::replace(self, Phase::Ready) {
            Phase::AwaitingApproval { plan, plan_id } => Ok((plan, plan_id)),
            other => {
                *self = other;
                Err(ConsoleError::NothingPending(session))
            }
        }
    }

    /// Executing → Ready or Converged.
    pub fn trial_ended(&mut self, stopped: Option<StopReason>) {
        *self = match stopped {
            Some(r) => Phase::Converged(r),
            None => Phase::Ready,
        };
    }

    /// Settings change only between trials.
    pub fn check_settings_change(&self) -> Result<(), ConsoleError> {
        match self {
            Phase::Ready | Phase::Converged(_) => Ok(()),
            _ => Err(self.wrong("change settings")),
        }
    }

    /// After a settings change: a converged session may go on.
    pub fn settings_changed(&mut self, stopped: Option<StopReason>) {
        if let Phase::Ready | Phase::Converged(_) = self {
            *self = match stopped {
                Some(r) => Phase::Converged(r),
                None => Phase::Ready,
            };
        }
    }

    /// The trial on the robot and the plan it runs.
    pub fn executing(&self) -> Option<(usize, &PlanId)> {
        match self {
            Phase::Executing { trial, plan_id } => Some((*trial, plan_id)),
            _ => None,
        }
    }

    pub fn converged(&self) -> Option<StopReason> {
        match self {
            Phase::Converged(r) => Some(*r),
            _ => None,
        }
    }

    pub fn is_executing(&self) -> bool {
        matches!(self, Phase::Executing { .. })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    type P = Phase<&'static str>;

    fn pending(p: &mut P, plan: &'static str, id: &str) {
        p.begin_planning().unwrap();
        p.planned(Arc::new(plan), PlanId::parse(id));
    }

    #[test]
    fn a_trial_goes_ready_planning_pending_executing_ready() {
        let mut p = P::Ready;
        p.begin_planning().unwrap();
        assert_eq!(p.name(), "planning");
        assert!(p.begin_planning().is_err(), "one plan at a time");
        assert!(p.check_settings_change().is_err());
        p.planned(Arc::new("cmd"), PlanId::parse("a"));
        assert_eq!(p.name(), "pending_approval");
        p.check_approval(SessionId(1), Some(&PlanId::parse("a"))).unwrap();
        assert_eq!(*p.execute(1).unwrap(), "cmd");
        assert!(p.is_executing());
        assert!(p.drop_pending(SessionId(1)).is_err());
        p.trial_ended(None);
        assert_eq!(p.name(), "ready");
        p.begin_planning().unwrap();
        p.planning_failed();
        assert_eq!(p.name(), "ready");
    }

    #[test]
    fn approval_is_bound_to_the_plan_id() {
        let mut p = P::Ready;
        pending(&mut p, "first", "id-1");
        let (plan, _) = p.drop_pending(SessionId(1)).unwrap();
        assert_eq!(*plan, "first");
        // A new plan after the rejection: the old id no longer approves anything.
        pending(&mut p, "second", "id-2");
        assert!(matches!(
            p.check_approval(SessionId(1), Some(&PlanId::parse("id-1"))),
            Err(ConsoleError::StalePlan { .. })
        ));
        assert!(matches!(
            p.check_approval(SessionId(1), None),
            Err(ConsoleError::MissingPlanId { .. })
        ));
        assert_eq!(p.name(), "pending_approval", "a refused approval changes nothing");
        assert!(p.check_approval(SessionId(1), Some(&PlanId::parse("id-2"))).is_ok());
    }

    #[test]
    fn convergence_blocks_planning_until_settings_change() {
        let mut p = P::Executing {
            trial: 3,
            plan_id: PlanId::parse("x"),
        };
        p.trial_ended(Some(StopReason::NoImprovement));
        assert!(matches!(p.begin_planning(), Err(ConsoleError::Converged)));
        p.check_settings_change().unwrap();
        p.settings_changed(None);
        p.begin_planning().unwrap();
    }

    #[test]
    fn plan_ids_hash_the_exact_command() {
        let a = PlanId::of(1, &[vec![0.1, 0.2]]);
        assert_eq!(a, PlanId::of(1, &[vec![0.1, 0.2]]));
        assert_ne!(a, PlanId::of(1, &[vec![0.1, 0.2 + 1e-15]]));
        assert_ne!(a, PlanId::of(2, &[vec![0.1, 0.2]]));
        assert_eq!(a.as_str().len(), 64);
    }
}
