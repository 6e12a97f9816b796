//! Safety limits as a wrapper around any robot link.

use super::link::{JointState, LinkError, RobotLink};

/// Limits checked on every command before it reaches the backend.
#[derive(Debug, Clone, PartialEq)]
pub struct SafetyLimits {
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    /// Largest joint speed (rad/s or m/s) between consecutive commands.
    pub max_velocity: Vec<f64>,
    /// Largest distance between a command and the last measured position.
    pub max_step_from_measured: f64,
}

/// A link that refuses commands outside [`SafetyLimits`]: the offending
/// command never reaches the robot, and the caller decides to hold or abort.
pub struct SafeLink<L: RobotLink> {
    inner: L,
    limits: SafetyLimits,
    last_command: Option<Vec<f64>>,
    last_measured: Option<Vec<f64>>,
}

impl<L: RobotLink> SafeLink<L> {
    pub fn new(inner: L, limits: SafetyLimits) -> SafeLink<L> {
        SafeLink {
            inner,
            limits,
            last_command: None,
            last_measured: None,
        }
    }
    pub fn inner(&self) -> &L {
        &self.inner
    }
    pub fn inner_mut(&mut self) -> &mut L {
        &mut self.inner
    }

    fn check(&self, positions: &[f64]) -> Result<(), LinkError> {
        self.check_row(positions, self.last_command.as_deref(), self.last_measured.as_deref())
    }

    /// `positions` against the limits, the step from `prev` (the command
    /// one period earlier) and from `measured`.
    fn check_row(&self, positions: &[f64], prev: Option<&[f64]>, measured: Option<&[f64]>) -> Result<(), LinkError> {
        let n = self.inner.joint_count();
        if positions.len() != n {
            return Err(LinkError::JointCount {
                expected: n,
                got: positions.len(),
            });
        }
        for (k, &p) in positions.iter().enumerate() {
            if !p.is_finite() {
                return Err(LinkError::Safety(format!("joint {k} command is not finite")));
            }
            if p < self.limits.lower[k] - 1e-9 || p > self.limits.upper[k] + 1e-9 {
                return Err(LinkError::Safety(format!(
                    "joint {k} command {p:.4} outside [{:.4}, {:.4}]",
                    self.limits.lower[k], self.limits.upper[k]
                )));
            }
        }
        let dt = self.inner.period_s();
        if let Some(prev) = prev {
            for k in 0..n {
                let v = (positions[k] - prev[k]).abs() / dt;
                if v > self.limits.max_velocity[k] * (1.0 + 1e-9) {
                    return Err(LinkError::Safety(format!(
                        "joint {k} would move at {v:.3}/s, limit {:.3}/s",
                        self.limits.max_velocity[k]
                    )));
                }
            }
        }
        if let Some(meas) = measured {
            let step = positions
                .iter()
                .zip(meas)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            if step > self.limits.max_step_from_measured {
                return Err(LinkError::Safety(format!(
                    "command is {step:.4} from the measured position, limit {:.4}",
                    self.limits.max_step_from_measured
                )));
            }
        }
        Ok(())
    }
}

impl<L: RobotLink> RobotLink for SafeLink<L> {
    fn joint_count(&self) -> usize {
        self.inner.joint_count()
    }
    fn period_s(&self) -> f64 {
        self.inner.period_s()
    }
    fn send(&mut self, seq: u64, positions: &[f64]) -> Result<(), LinkError> {
        self.check(positions)?;
        self.inner.send(seq, positions)?;
        self.last_command = Some(positions.to_vec());
        Ok(())
    }
    fn state(&mut self) -> Result<JointState, LinkError> {
        let s = self.inner.state()?;
        self.last_measured = Some(s.positions.clone());
        Ok(s)
    }
    fn hold(&mut self) -> Result<(), LinkError> {
        self.last_command = None;
        self.inner.hold()
    }
    fn heartbeat(&mut self) -> Result<(), LinkError> {
        self.inner.heartbeat()
    }
    fn wants_plan(&self) -> bool {
        self.inner.wants_plan()
    }
    /// Every row is checked before the backend may send any: a trajectory
    /// that would be refused midway never leaves. (Each row is checked
    /// again as it is streamed, against the measured position too.)
    fn plan(&mut self, rows: &[Vec<f64>]) -> Result<(), LinkError> {
        let mut prev = self.last_command.clone();
        for (i, row) in rows.iter().enumerate() {
            let measured = if i == 0 { self.last_measured.as_deref() } else { None };
            self.check_row(row, prev.as_deref(), measured).map_err(|e| match e {
                LinkError::Safety(m) => LinkError::Safety(format!("planned period {i}: {m}")),
                e => e,
            })?;
            prev = Some(row.clone());
        }
        self.inner.plan(rows)
    }
    fn readiness(&self) -> Result<(), LinkError> {
        self.inner.readiness()
    }
    fn topics(&self) -> Vec<crate::ros2::TopicHealth> {
        self.inner.topics()
    }
    fn stats(&self) -> super::LinkStats {
        self.inner.stats()
    }
    fn security(&self) -> super::LinkSecurity {
        self.inner.security()
    }
    fn describe(&self) -> String {
        self.inner.describe()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::RobotStatus;

    /// A link that records what reached it.
    #[derive(Default)]
    struct Recorder {
        planned: Option<Vec<Vec<f64>>>,
    }

    impl RobotLink for Recorder {
        fn joint_count(&self) -> usize {
            2
        }
        fn period_s(&self) -> f64 {
            0.01
        }
        fn send(&mut self, _seq: u64, _positions: &[f64]) -> Result<(), LinkError> {
            Ok(())
        }
        fn state(&mut self) -> Result<JointState, LinkError> {
            Ok(JointState {
                time_s: 0.0,
                command_seq: 0,
                positions: vec![0.0, 0.0],
                status: RobotStatus::Holding,
            })
        }
        fn hold(&mut self) -> Result<(), LinkError> {
            Ok(())
        }
        fn wants_plan(&self) -> bool {
            true
        }
        fn plan(&mut self, rows: &[Vec<f64>]) -> Result<(), LinkError> {
            self.planned = Some(rows.to_vec());
            Ok(())
        }
    }

    fn link() -> SafeLink<Recorder> {
        let mut l = SafeLink::new(
            Recorder::default(),
            SafetyLimits {
                lower: vec![-1.0; 2],
                upper: vec![1.0; 2],
                max_velocity: vec![1.0; 2],
                max_step_from_measured: 0.05,
            },
        );
        l.state().unwrap();
        l
    }

    #[test]
    fn a_plan_with_one_bad_row_never_reaches_the_backend() {
        let ramp: Vec<Vec<f64>> = (0..50).map(|k| vec![k as f64 * 0.005, 0.0]).collect();
        let mut l = link();
        l.plan(&ramp).unwrap();
        assert_eq!(l.inner().planned.as_ref().map(Vec::len), Some(50));

        // Too fast between two periods (0.02 per 10 ms = 2/s, limit 1/s).
        let mut fast = ramp.clone();
        fast[30][1] = 0.02;
        let mut l = link();
        let e = l.plan(&fast).unwrap_err().to_string();
        assert!(e.contains("planned period 30") && e.contains("joint 1"), "{e}");
        assert!(l.inner().planned.is_none());

        // Outside the joint limits, late in the motion.
        let mut out: Vec<Vec<f64>> = (0..400).map(|k| vec![k as f64 * 0.005, 0.0]).collect();
        out.truncate(250);
        let mut l = link();
        let e = l.plan(&out).unwrap_err().to_string();
        assert!(e.contains("planned period 201") && e.contains("outside"), "{e}");
        assert!(l.inner().planned.is_none());

        // The first row too far from where the robot is.
        let mut l = link();
        let e = l.plan(&[vec![0.2, 0.0]]).unwrap_err().to_string();
        assert!(e.contains("planned period 0") && e.contains("measured"), "{e}");
        assert!(l.inner().planned.is_none());
    }
}
