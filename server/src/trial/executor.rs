//! Streams a joint trajectory at the control rate: approach, settle, the
//! trial itself, then a short hold while the last mocap frames arrive.
//! Any link error or an abort request stops streaming at once and tells the
//! robot to hold; the samples recorded so far are kept.

use std::time::{Duration, Instant};

use ilc_core::tasks::minimum_jerk;

use crate::mocap::{AlignedPoses, MocapFrame, MocapSource, align_to_timeline};
use crate::robot::{LinkError, RobotLink};

/// Decides how long each control period lasts in wall-clock time.
pub trait Pacer: Send {
    /// Called before each command; returns once the period has started.
    fn wait_period(&mut self, period_s: f64);
    /// Measured period jitter so far (s): command-to-command interval minus nominal.
    fn jitter_s(&self) -> &[f64] {
        &[]
    }
}

/// For simulated robots whose clock advances with each command: no waiting.
pub struct FreeRunning;

impl Pacer for FreeRunning {
    fn wait_period(&mut self, _period_s: f64) {}
}

/// Wall-clock pacing for real robots and the live simulator.
pub struct RealTime {
    next: Option<Instant>,
    last: Option<Instant>,
    jitter: Vec<f64>,
}

impl RealTime {
    pub fn new() -> RealTime {
        RealTime {
            next: None,
            last: None,
            jitter: Vec::new(),
        }
    }
}

impl Default for RealTime {
    fn default() -> Self {
        RealTime::new()
    }
}

impl Pacer for RealTime {
    fn wait_period(&mut self, period_s: f64) {
        let period = Duration::from_secs_f64(period_s);
        let next = *self.next.get_or_insert_with(Instant::now);
        // Sleep most of the way, then spin for the last bit: sleep alone
        // overshoots by the scheduler's granularity.
        loop {
            let now = Instant::now();
            if now >= next {
                break;
            }
            let left = next - now;
            if left > Duration::from_micros(400) {
                std::thread::sleep(left - Duration::from_micros(250));
            } else {
                std::hint::spin_loop();
            }
        }
        let now = Instant::now();
        if let Some(last) = self.last {
            self.jitter.push((now - last).as_secs_f64() - period_s);
        }
        self.last = Some(now);
        // Keep the schedule; if we fell behind by more than a period, restart it.
        let mut n = next + period;
        if now > n {
            n = now + period;
        }
        self.next = Some(n);
    }
    fn jitter_s(&self) -> &[f64] {
        &self.jitter
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct ExecOptions {
    /// Peak joint speed of the approach move to the first command (rad/s).
    pub approach_speed: f64,
    /// Shortest approach (s).
    pub min_approach_s: f64,
    /// Hold at the first command before the trial starts (s).
    pub settle_s: f64,
    /// Hold after the last command while late mocap frames arrive (s).
    pub tail_s: f64,
    /// Interpolation between mocap frames further apart than this is a gap (s).
    pub max_mocap_bracket_s: f64,
}

impl Default for ExecOptions {
    fn default() -> Self {
        ExecOptions {
            approach_speed: 0.3,
            min_approach_s: 1.0,
            settle_s: 0.5,
            tail_s: 0.1,
            max_mocap_bracket_s: 0.035,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum TrialOutcome {
    Completed,
    /// Stopped early; `samples` of the trial had been executed.
    Aborted {
        reason: String,
        samples: usize,
    },
}

/// Everything measured during one trial, on the command timeline.
#[derive(Debug, Clone)]
pub struct TrialRecord {
    /// Measurement time of each executed sample (s, link clock).
    pub times_s: Vec<f64>,
    pub commanded: Vec<Vec<f64>>,
    pub measured_joints: Vec<Vec<f64>>,
    /// Tool poses aligned to `times_s`; `None` if mocap delivered nothing valid.
    pub poses: Option<AlignedPoses>,
    pub mocap_frames: usize,
    pub invalid_mocap_frames: usize,
    pub outcome: TrialOutcome,
}

impl TrialRecord {
    pub fn completed(&self) -> bool {
        self.outcome == TrialOutcome::Completed
    }
}

fn stream(link: &mut dyn RobotLink, pacer: &mut dyn Pacer, seq: &mut u64, q: &[f64]) -> Result<(), LinkError> {
    pacer.wait_period(link.period_s());
    *seq += 1;
    link.send(*seq, q)
}

/// One executed sample, for live displays.
#[derive(Debug, Clone)]
pub struct LiveSample<'a> {
    pub index: usize,
    pub time_s: f64,
    pub commanded: &'a [f64],
    pub measured: &'a [f64],
    /// The newest valid mocap pose, if one arrived this period.
    pub latest_pose: Option<ilc_core::kinematics::Pose>,
}

/// Runs `commands` (one row per control period) on `link`.
pub fn run_trial(
    link: &mut dyn RobotLink,
    mocap: &mut dyn MocapSource,
    commands: &[Vec<f64>],
    options: &ExecOptions,
    pacer: &mut dyn Pacer,
    abort_requested: &dyn Fn() -> Option<String>,
) -> TrialRecord {
    run_trial_observed(link, mocap, commands, options, pacer, abort_requested, &mut |_| {})
}

/// As [`run_trial`], calling `observer` after every executed sample. The
/// observer runs on the control thread: it must not block.
pub fn run_trial_observed(
    link: &mut dyn RobotLink,
    mocap: &mut dyn MocapSource,
    commands: &[Vec<f64>],
    options: &ExecOptions,
    pacer: &mut dyn Pacer,
    abort_requested: &dyn Fn() -> Option<String>,
    observer: &mut dyn FnMut(LiveSample<'_>),
) -> TrialRecord {
    let mut record = TrialRecord {
        times_s: Vec::with_capacity(commands.len()),
        commanded: Vec::with_capacity(commands.len()),
        measured_joints: Vec::with_capacity(commands.len()),
        poses: None,
        mocap_frames: 0,
        invalid_mocap_frames: 0,
        outcome: TrialOutcome::Completed,
    };
    let mut frames: Vec<MocapFrame> = Vec::new();
    let abort = |record: &mut TrialRecord, link: &mut dyn RobotLink, reason: String| {
        let _ = link.hold();
        record.outcome = TrialOutcome::Aborted {
            reason,
            samples: record.commanded.len(),
        };
    };
    let Some(first) = commands.first() else {
        record.outcome = TrialOutcome::Aborted {
            reason: "empty command".into(),
            samples: 0,
        };
        return record;
    };
    let period = link.period_s();
    let mut seq = 0;

    // Approach and settle: not part of the trial's data.
    let start = match link.state() {
        Ok(s) => s.positions,
        Err(e) => {
            abort(&mut record, link, e.to_string());
            return record;
        }
    };
    let distance = start.iter().zip(first).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    // Minimum-jerk peak speed is 1.875 × the mean speed.
    let approach_s = (1.875 * distance / options.approach_speed).max(options.min_approach_s);
    let approach_n = (approach_s / period).ceil() as usize;
    let settle_n = (options.settle_s / period).ceil() as usize;
    for i in 1..=approach_n + settle_n {
        let s = minimum_jerk(i as f64 / approach_n as f64);
        let q: Vec<f64> = start.iter().zip(first).map(|(a, b)| a + (b - a) * s).collect();
        if let Some(reason) = abort_requested() {
            abort(&mut record, link, reason);
            return record;
        }
        // Reading the state each period keeps the safety wrapper's view of
        // the robot current and notices a silent link during the approach.
        if let Err(e) = stream(link, pacer, &mut seq, &q).and_then(|_| link.state().map(|_| ())) {
            abort(&mut record, link, e.to_string());
            return record;
        }
    }
    // Frames from before the trial are not the trial's.
    if let Err(e) = mocap.poll() {
        abort(&mut record, link, e.to_string());
        return record;
    }

    for q in commands {
        if let Some(reason) = abort_requested() {
            abort(&mut record, link, reason);
            break;
        }
        if let Err(e) = stream(link, pacer, &mut seq, q) {
            abort(&mut record, link, e.to_string());
            break;
        }
        match link.state() {
            Ok(s) => {
                record.times_s.push(s.time_s);
                record.commanded.push(q.clone());
                record.measured_joints.push(s.positions);
            }
            Err(e) => {
                abort(&mut record, link, e.to_string());
                break;
            }
        }
        let latest_pose = match mocap.poll() {
            Ok(f) => {
                let latest = f.iter().rev().find_map(|f| f.pose);
                frames.extend(f);
                latest
            }
            Err(e) => {
                abort(&mut record, link, e.to_string());
                break;
            }
        };
        let j = record.commanded.len() - 1;
        observer(LiveSample {
            index: j,
            time_s: record.times_s[j],
            commanded: &record.commanded[j],
            measured: &record.measured_joints[j],
            latest_pose,
        });
    }
    if record.completed() {
        let last = commands.last().expect("non-empty");
        for _ in 0..(options.tail_s / period).ceil() as usize {
            if stream(link, pacer, &mut seq, last)
                .and_then(|_| link.state().map(|_| ()))
                .is_err()
            {
                break;
            }
        }
        if let Ok(f) = mocap.poll() {
            frames.extend(f);
        }
    }
    let _ = link.hold();
    record.mocap_frames = frames.len();
    record.invalid_mocap_frames = frames.iter().filter(|f| f.pose.is_none()).count();
    if !record.times_s.is_empty() {
        record.poses = align_to_timeline(&frames, &record.times_s, options.max_mocap_bracket_s);
    }
    record
}
