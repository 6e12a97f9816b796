//! The stop rule: stop when e_norm stops improving or the budget is spent.

/// When to stop learning.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StopRule {
    /// Stop after this many consecutive trials without a new best e_norm.
    pub patience: usize,
    /// Stop after this many trials in all (trial 1 included).
    pub max_trials: usize,
    /// A trial is an improvement only if it beats the best by this fraction.
    pub min_relative_improvement: f64,
    /// Stop as soon as a trial reaches the repeatability floor (within a
    /// factor): below it learning only chases noise, so waiting out the
    /// patience spends trials for nothing.
    pub floor: Option<FloorTarget>,
}

/// The measured repeatability floor and how close to it is close enough.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FloorTarget {
    /// e_norm of the non-repeatable error (what repeating one command shows).
    pub e_norm: f64,
    /// Stop at `factor · e_norm`; ≥ 1 (the operator's choice, 1.5 by default).
    pub factor: f64,
}

impl FloorTarget {
    pub const DEFAULT_FACTOR: f64 = 1.5;
    /// The e_norm a trial must reach.
    pub fn threshold(&self) -> f64 {
        self.e_norm * self.factor
    }
}

impl Default for StopRule {
    fn default() -> Self {
        // The paper stops as soon as e_norm "does not improve between trials";
        // one trial of patience is that rule, two forgive a single noisy trial.
        StopRule {
            patience: 2,
            max_trials: 30,
            min_relative_improvement: 0.0,
            floor: None,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// `patience` trials in a row did not improve on the best.
    NoImprovement,
    /// The trial budget is spent.
    MaxTrials,
    /// A trial reached the repeatability floor (times its factor).
    AtFloor,
}

impl StopReason {
    pub fn as_str(self) -> &'static str {
        match self {
            StopReason::NoImprovement => "no_improvement",
            StopReason::MaxTrials => "max_trials",
            StopReason::AtFloor => "at_floor",
        }
    }
}

/// Follows a session's e_norm trial by trial.
#[derive(Debug, Clone)]
pub struct StopTracker {
    rule: StopRule,
    trials: usize,
    best: Option<(usize, f64)>,
    since_best: usize,
}

impl StopTracker {
    pub fn new(rule: StopRule) -> StopTracker {
        StopTracker {
            rule,
            trials: 0,
            best: None,
            since_best: 0,
        }
    }

    /// Records the next trial's e_norm and says whether to stop now.
    pub fn observe(&mut self, e_norm: f64) -> Option<StopReason> {
        self.trials += 1;
        let improved = match self.best {
            None => true,
            Some((_, best)) => e_norm < best * (1.0 - self.rule.min_relative_improvement),
        };
        if improved {
            self.best = Some((self.trials, e_norm));
            self.since_best = 0;
        } else {
            self.since_best += 1;
        }
        if let Some(floor) = self.rule.floor
            && e_norm <= floor.threshold()
        {
            Some(StopReason::AtFloor)
        } else if self.since_best >= self.rule.patience.max(1) {
            Some(StopReason::NoImprovement)
        } else if self.trials >= self.rule.max_trials {
            Some(StopReason::MaxTrials)
        } else {
            None
        }
    }

    /// Changes the rule; the counts so far are kept.
    pub fn set_rule(&mut self, rule: StopRule) {
        self.rule = rule;
        self.since_best = 0;
    }

    /// Best trial so far (1-based) and its e_norm.
    pub fn best(&self) -> Option<(usize, f64)> {
        self.best
    }
    pub fn trials(&self) -> usize {
        self.trials
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stops_after_patience_without_improvement_and_keeps_the_best() {
        let mut t = StopTracker::new(StopRule {
            patience: 2,
            max_trials: 100,
            min_relative_improvement: 0.0,
            floor: None,
        });
        for e in [1.0, 0.5, 0.25] {
            assert_eq!(t.observe(e), None);
        }
        assert_eq!(t.observe(0.3), None);
        assert_eq!(t.observe(0.26), Some(StopReason::NoImprovement));
        assert_eq!(t.best(), Some((3, 0.25)));
    }

    #[test]
    fn stops_at_the_budget() {
        let mut t = StopTracker::new(StopRule {
            patience: 5,
            max_trials: 3,
            min_relative_improvement: 0.0,
            floor: None,
        });
        assert_eq!(t.observe(3.0), None);
        assert_eq!(t.observe(2.0), None);
        assert_eq!(t.observe(1.0), Some(StopReason::MaxTrials));
    }

    #[test]
    fn relative_threshold_ignores_tiny_gains() {
        let mut t = StopTracker::new(StopRule {
            patience: 1,
            max_trials: 10,
            min_relative_improvement: 0.1,
            floor: None,
        });
        assert_eq!(t.observe(1.0), None);
        assert_eq!(t.observe(0.95), Some(StopReason::NoImprovement));
    }

    #[test]
    fn stops_at_the_floor_before_patience_runs_out() {
        let mut t = StopTracker::new(StopRule {
            patience: 10,
            max_trials: 100,
            min_relative_improvement: 0.0,
            floor: Some(FloorTarget {
                e_norm: 1e-4,
                factor: 1.5,
            }),
        });
        assert_eq!(t.observe(1e-2), None);
        assert_eq!(t.observe(1.6e-4), None);
        assert_eq!(t.observe(1.4e-4), Some(StopReason::AtFloor));
    }
}
