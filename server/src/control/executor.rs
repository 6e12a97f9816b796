//! Streams a joint trajectory at the control rate: approach, settle, the
//! trial itself, then a short hold while the last mocap frames arrive.
//! Any link error, robot fault, non-finite measurement or abort request stops
//! streaming at once and tells the robot to hold; the samples recorded so far
//! are kept.

use ilc_core::kinematics::{Pose, RobotModel, pose_error};
use ilc_core::tasks::minimum_jerk;

use super::outcome::{Fault, LikelyCause, StopCause, TrialOutcome, TrialRecord};
use crate::clock::Pacer;
use crate::mocap::{MocapFrame, MocapSource, align_to_timeline};
use crate::robot::{JointState, LinkError, RobotLink, RobotStatus};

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
    /// Largest difference between the measured start and the position the
    /// robot was last held at (rad or m, any joint), like MoveIt's allowed
    /// start tolerance: beyond it the robot moved while nobody commanded it,
    /// and the trial is refused.
    pub start_tolerance: f64,
    /// Periods a robot may keep reporting `holding` after commands began
    /// before the trial aborts (it refused to track).
    pub holding_grace_periods: usize,
    /// After a hold the robot settles for this long (s); its measured
    /// position until then becomes the "held" position the next start is
    /// checked against. Later motion is drift, which the check catches.
    pub held_settle_s: f64,
    /// Before anything moves, the tool pose from motion capture must agree
    /// with the forward kinematics of the measured joints within this
    /// distance (m) and angle (rad). The model of a robot not yet calibrated
    /// is off by centimetres, the paper's pot miscalibration by 15 cm and 18°
    /// (what ILC is for), so the defaults (0.3 m, 45°) catch gross mistakes:
    /// millimetres streamed as metres, a wrong registration or up axis,
    /// another rigid body.
    pub tool_check_m: f64,
    pub tool_check_rad: f64,
    /// Periods the check waits for a valid mocap pose while the robot is
    /// commanded to stay where it is; without one the trial goes on and
    /// its mocap gaps are handled as usual.
    pub tool_check_periods: usize,
}

impl Default for ExecOptions {
    fn default() -> Self {
        ExecOptions {
            approach_speed: 0.3,
            min_approach_s: 1.0,
            settle_s: 0.5,
            tail_s: 0.1,
            max_mocap_bracket_s: 0.035,
            start_tolerance: 0.05,
            holding_grace_periods: 12,
            held_settle_s: 1.5,
            tool_check_m: 0.3,
            tool_check_rad: 45f64.to_radians(),
            tool_check_periods: 30,
        }
    }
}

fn stream(link: &mut dyn RobotLink, pacer: &mut dyn Pacer, seq: &mut u64, q: &[f64]) -> Result<(), LinkError> {
    pacer.wait_period(link.period_s());
    *seq += 1;
    link.send(*seq, q)
}

/// One executed sample, for live displays and the streaming recording.
#[derive(Debug, Clone)]
pub struct LiveSample<'a> {
    pub index: usize,
    pub time_s: f64,
    /// The sample's instant on the trial timeline (ns since the Unix epoch).
    pub unix_ns: u64,
    pub commanded: &'a [f64],
    pub measured: &'a [f64],
    /// The newest valid mocap pose, if one arrived this period.
    pub latest_pose: Option<ilc_core::kinematics::Pose>,
    /// Every mocap frame that arrived this period (jumps already marked
    /// untracked), for the live recording.
    pub frames: &'a [MocapFrame],
}

/// What one trial needs besides the hardware.
pub struct TrialPlan<'a> {
    /// One row per control period.
    pub commands: &'a [Vec<f64>],
    /// Where the robot was last held, for the start-state check.
    pub held: Option<&'a [f64]>,
    /// The model whose forward kinematics the pre-motion mocap check uses
    /// (`None`: no check).
    pub model: Option<&'a RobotModel>,
}

/// Runs `commands` (one row per control period) on `link`.
pub fn run_trial(
    link: &mut dyn RobotLink,
    mocap: &mut dyn MocapSource,
    commands: &[Vec<f64>],
    options: &ExecOptions,
    pacer: &mut dyn Pacer,
    abort_requested: &dyn Fn() -> Option<StopCause>,
) -> TrialRecord {
    let plan = TrialPlan {
        commands,
        held: None,
        model: None,
    };
    let mut record = TrialRecord::empty(commands.len());
    run_trial_into(
        &mut record,
        link,
        mocap,
        &plan,
        options,
        pacer,
        abort_requested,
        &mut |_| {},
    );
    record
}

enum Stop {
    Abort(StopCause),
    Fail(Fault),
}

impl From<LinkError> for Stop {
    fn from(e: LinkError) -> Stop {
        Stop::Abort(StopCause::Link(e))
    }
}

/// The pre-motion check: the robot is told to stay where it is until a
/// valid mocap pose arrives, which must agree with the forward kinematics
/// of the joints measured then.
#[allow(clippy::too_many_arguments)]
fn check_tool(
    link: &mut dyn RobotLink,
    mocap: &mut dyn MocapSource,
    pacer: &mut dyn Pacer,
    seq: &mut u64,
    start: &[f64],
    model: &RobotModel,
    options: &ExecOptions,
    requested: &dyn Fn() -> Option<Stop>,
) -> Result<Option<(f64, Pose)>, Stop> {
    // Only frames from now on describe where the tool is. A stream that is
    // silent now (restarting, say) gets the window to come back; whether it
    // did is decided where the trial itself reads mocap, as before the check.
    let poll = |mocap: &mut dyn MocapSource| match mocap.poll() {
        Ok(frames) => Ok(frames),
        Err(crate::mocap::MocapError::Silent) => Ok(Vec::new()),
        Err(e) => Err(Stop::Abort(StopCause::Mocap(e.to_string()))),
    };
    poll(mocap)?;
    for _ in 0..options.tool_check_periods {
        if let Some(stop) = requested() {
            return Err(stop);
        }
        stream(link, pacer, seq, start)?;
        let state = link.state()?;
        check_state(&state, 0, usize::MAX, 0)?;
        let frames = poll(mocap)?;
        let Some((time_s, measured)) = frames.iter().rev().find_map(|f| f.pose.map(|p| (f.capture_time_s, p))) else {
            continue;
        };
        if !pose_is_finite(&measured) {
            return Err(Stop::Fail(Fault::NonFinite {
                what: "mocap pose",
                sample: 0,
            }));
        }
        let expected = model.forward(&state.positions);
        let e = pose_error(&expected, &measured);
        let (distance_m, angle_rad) = (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm());
        if distance_m > options.tool_check_m || angle_rad > options.tool_check_rad {
            return Err(Stop::Abort(StopCause::ToolMismatch {
                distance_m,
                angle_deg: angle_rad.to_degrees(),
                tolerance_m: options.tool_check_m,
                tolerance_deg: options.tool_check_rad.to_degrees(),
                cause: LikelyCause::of(&measured, &expected, distance_m, angle_rad),
            }));
        }
        return Ok(Some((time_s, measured)));
    }
    tracing::warn!("no valid mocap pose before motion; the tool check was skipped");
    Ok(None)
}

/// The fastest the tool can move (m/s) if every joint ran at its URDF
/// velocity limit: each revolute joint's speed times the reach, plus each
/// prismatic joint's speed. `None` when a joint has no limit.
fn tool_speed_limit(model: &RobotModel) -> Option<f64> {
    let (_, reach) = model.reach();
    model.joints().iter().try_fold(0.0, |sum, j| {
        let v = j.velocity_limit?;
        Some(
            sum + match j.kind {
                ilc_core::kinematics::JointKind::Revolute => v * reach,
                ilc_core::kinematics::JointKind::Prismatic => v,
            },
        )
    })
}

/// Mocap noise and latency jitter a jump may add beyond the speed bound (m).
const JUMP_MARGIN_M: f64 = 0.01;

/// Marks frames whose pose jumped farther from the last accepted one than
/// the joints' speeds allow (a marker swap, a reflection): `pose = None`, so
/// the learner never sees them. Returns how many.
fn reject_jumps(frames: &mut [MocapFrame], last: &mut Option<(f64, Pose)>, speed_m_s: f64) -> usize {
    let mut rejected = 0;
    for f in frames {
        let Some(p) = f.pose else { continue };
        if let Some((t0, p0)) = last {
            let allowed = speed_m_s * (f.capture_time_s - *t0).max(0.0) + JUMP_MARGIN_M;
            if (p.translation.vector - p0.translation.vector).norm() > allowed {
                f.pose = None;
                rejected += 1;
                continue;
            }
        }
        *last = Some((f.capture_time_s, p));
    }
    rejected
}

/// Checks one state read during streaming: faults always stop; `holding`
/// stops once the robot had `grace` periods to start tracking.
fn check_state(s: &JointState, streamed: usize, grace: usize, sample: usize) -> Result<(), Stop> {
    if s.positions.iter().any(|p| !p.is_finite()) {
        return Err(Stop::Fail(Fault::NonFinite {
            what: "joint measurement",
            sample,
        }));
    }
    match s.status {
        RobotStatus::Fault => Err(Stop::Abort(StopCause::RobotFault)),
        RobotStatus::Holding if streamed > grace => Err(Stop::Abort(StopCause::RobotHolding)),
        _ => Ok(()),
    }
}

/// As [`run_trial`], calling `observer` after every executed sample (on the
/// control thread: it must not block) and filling `record` as it goes: if
/// anything below panics, the samples executed so far are still in `record`.
#[allow(clippy::too_many_arguments)]
pub fn run_trial_into(
    record: &mut TrialRecord,
    link: &mut dyn RobotLink,
    mocap: &mut dyn MocapSource,
    plan: &TrialPlan<'_>,
    options: &ExecOptions,
    pacer: &mut dyn Pacer,
    abort_requested: &dyn Fn() -> Option<StopCause>,
    observer: &mut dyn FnMut(LiveSample<'_>),
) {
    let mut frames: Vec<MocapFrame> = Vec::new();
    let result = stream_trial(
        link,
        mocap,
        plan,
        options,
        pacer,
        abort_requested,
        observer,
        record,
        &mut frames,
    );
    if let Err(e) = link.hold() {
        // Handled once, here: the caller sees the abort reason, the log the hold failure.
        tracing::error!(error = %e, "hold after the trial failed");
    }
    let samples = record.commanded.len();
    match result {
        Ok(()) => {}
        Err(Stop::Abort(cause)) => record.outcome = TrialOutcome::Aborted { cause, samples },
        Err(Stop::Fail(fault)) => record.outcome = TrialOutcome::Failed { fault, samples },
    }
    record.mocap_frames = frames.len();
    record.invalid_mocap_frames = frames.iter().filter(|f| f.pose.is_none()).count();
    if !record.times_s.is_empty() {
        record.poses = align_to_timeline(&frames, &record.times_s, options.max_mocap_bracket_s);
    }
}

#[allow(clippy::too_many_arguments)]
fn stream_trial(
    link: &mut dyn RobotLink,
    mocap: &mut dyn MocapSource,
    plan: &TrialPlan<'_>,
    options: &ExecOptions,
    pacer: &mut dyn Pacer,
    abort_requested: &dyn Fn() -> Option<StopCause>,
    observer: &mut dyn FnMut(LiveSample<'_>),
    record: &mut TrialRecord,
    frames: &mut Vec<MocapFrame>,
) -> Result<(), Stop> {
    let commands = plan.commands;
    let requested = || abort_requested().map(Stop::Abort);
    let Some(first) = commands.first() else {
        return Err(Stop::Abort(StopCause::EmptyCommand));
    };
    let period = link.period_s();
    let mut seq = 0;

    // The start-state check: nothing moves if the robot is not where it was held.
    let start_state = link.state()?;
    check_state(&start_state, 0, usize::MAX, 0)?;
    let start = start_state.positions;
    if let Some(held) = plan.held {
        for (joint, (&measured, &held)) in start.iter().zip(held).enumerate() {
            if (measured - held).abs() > options.start_tolerance {
                return Err(Stop::Abort(StopCause::StartMismatch {
                    joint,
                    measured,
                    held,
                    tolerance: options.start_tolerance,
                }));
            }
        }
    }

    let mut last_pose = match plan.model {
        Some(model) => check_tool(link, mocap, pacer, &mut seq, &start, model, options, &requested)?,
        None => None,
    };
    let tool_speed = plan.model.and_then(tool_speed_limit);

    // Approach and settle: not part of the trial's data.
    let distance = start.iter().zip(first).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    // Minimum-jerk peak speed is 1.875 × the mean speed.
    let approach_s = (1.875 * distance / options.approach_speed).max(options.min_approach_s);
    let approach_n = (approach_s / period).ceil() as usize;
    let settle_n = (options.settle_s / period).ceil() as usize;
    // A holding robot switches to tracking one round trip after the first
    // command: the grace counts from there.
    let grace = options.holding_grace_periods + link.stats().round_trip_periods(period);
    let approach = |i: usize| -> Vec<f64> {
        let s = minimum_jerk(i as f64 / approach_n as f64);
        start.iter().zip(first).map(|(a, b)| a + (b - a) * s).collect()
    };
    let tail_n = (options.tail_s / period).ceil() as usize;
    let last = commands.last().expect("non-empty");
    if link.wants_plan() {
        // A trajectory controller gets the whole motion before it starts.
        let rows: Vec<Vec<f64>> = (1..=approach_n + settle_n)
            .map(approach)
            .chain(commands.iter().cloned())
            .chain(std::iter::repeat_n(last.clone(), tail_n))
            .collect();
        link.plan(&rows)?;
    }
    for i in 1..=approach_n + settle_n {
        let q = approach(i);
        if let Some(stop) = requested() {
            return Err(stop);
        }
        // Reading the state each period keeps the safety wrapper's view of
        // the robot current and notices a silent link during the approach.
        stream(link, pacer, &mut seq, &q)?;
        check_state(&link.state()?, i, grace, 0)?;
    }
    // Frames from before the trial are not the trial's.
    mocap.poll().map_err(|e| Stop::Abort(StopCause::Mocap(e.to_string())))?;

    let streamed_before = approach_n + settle_n;
    for (j, q) in commands.iter().enumerate() {
        if let Some(stop) = requested() {
            return Err(stop);
        }
        stream(link, pacer, &mut seq, q)?;
        if j == 0 {
            record.started_unix_ns = crate::clock::unix_ns_now();
        }
        let s = link.state()?;
        check_state(&s, streamed_before + j + 1, grace, j)?;
        record.times_s.push(s.time_s);
        record.commanded.push(q.clone());
        record.measured_joints.push(s.positions);
        let f = mocap.poll().map_err(|e| Stop::Abort(StopCause::Mocap(e.to_string())))?;
        if f.iter().any(|f| f.pose.is_some_and(|p| !pose_is_finite(&p))) {
            return Err(Stop::Fail(Fault::NonFinite {
                what: "mocap pose",
                sample: j,
            }));
        }
        let mut f = f;
        if let Some(speed) = tool_speed {
            record.rejected_mocap_jumps += reject_jumps(&mut f, &mut last_pose, speed);
        }
        let latest_pose = f.iter().rev().find_map(|f| f.pose);
        let this_period = frames.len();
        frames.extend(f);
        observer(LiveSample {
            index: j,
            time_s: record.times_s[j],
            unix_ns: record.started_unix_ns + (j as f64 * period * 1e9) as u64,
            commanded: &record.commanded[j],
            measured: &record.measured_joints[j],
            latest_pose,
            frames: &frames[this_period..],
        });
    }
    for _ in 0..tail_n {
        if stream(link, pacer, &mut seq, last)
            .and_then(|_| link.state().map(|_| ()))
            .is_err()
        {
            break;
        }
    }
    if let Ok(f) = mocap.poll() {
        frames.extend(f.into_iter().filter(|f| f.pose.is_none_or(|p| pose_is_finite(&p))));
    }
    Ok(())
}

fn pose_is_finite(p: &ilc_core::kinematics::Pose) -> bool {
    p.translation.vector.iter().all(|v| v.is_finite()) && p.rotation.coords.iter().all(|v| v.is_finite())
}
