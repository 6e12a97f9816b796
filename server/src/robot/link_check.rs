//! The link conformance check (docs/safety.md §4): what the robot side must
//! do on its own. By default it commands no motion: it sends heartbeats and
//! one hold, then stops sending and watches the states the robot keeps
//! sending; that shows a holding robot keeps holding, not that the robot's
//! silence watchdog works. With `track_in_place` it also streams the
//! measured position back as the command (zero displacement: the robot
//! tracks without moving) and then holds, and then falls silent, so both
//! the hold and the watchdog are seen to take a tracking robot to holding.
//! Generic over [`RobotLink`]; `ilc-console link-check` runs it.

use std::time::{Duration, Instant};

use super::link::{JointState, RobotLink, RobotStatus};

/// A requirement of docs/safety.md §4 that the check can observe.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Requirement {
    /// R1: the controller answers and streams states at its control period.
    StateStream,
    /// R2: told to hold, it reports holding and its joints stay still.
    HoldOnCommand,
    /// R3: with nothing from the console for 100 ms, it holds on its own
    /// and keeps saying so.
    HoldOnSilence,
}

impl Requirement {
    pub fn code(self) -> &'static str {
        match self {
            Requirement::StateStream => "R1",
            Requirement::HoldOnCommand => "R2",
            Requirement::HoldOnSilence => "R3",
        }
    }
    pub fn title(self) -> &'static str {
        match self {
            Requirement::StateStream => "answers and streams states at its control period",
            Requirement::HoldOnCommand => "holds when told to hold",
            Requirement::HoldOnSilence => "holds on its own within 100 ms of console silence",
        }
    }
}

/// One requirement's verdict, with what was seen.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Finding {
    pub requirement: Requirement,
    pub passed: bool,
    pub detail: String,
}

/// How the check runs.
#[derive(Debug, Clone)]
pub struct CheckOptions {
    /// States per second the robot must at least send (80 % of the control rate).
    pub min_state_rate_hz: f64,
    /// How far a holding joint may move (rad or m): sensor noise, not motion.
    pub still_tolerance: f64,
    /// How long the console stays silent (longer than the 100 ms the protocol allows).
    pub silence: Duration,
    /// The protocol's limit: the robot holds this soon after silence begins.
    pub hold_within: Duration,
    /// Stream the measured position as the command before the hold and
    /// before the silence (see the module's doc).
    pub track_in_place: bool,
}

impl CheckOptions {
    pub fn for_rate(control_rate_hz: f64) -> CheckOptions {
        CheckOptions {
            min_state_rate_hz: 0.8 * control_rate_hz,
            still_tolerance: 0.002,
            silence: Duration::from_millis(500),
            hold_within: Duration::from_millis(100),
            track_in_place: false,
        }
    }
}

/// Every new state over `duration`, calling `between` about every 100 ms
/// (heartbeats, or nothing during the silence).
fn watch(
    link: &mut dyn RobotLink,
    duration: Duration,
    between: &mut dyn FnMut(&mut dyn RobotLink),
) -> Vec<(Duration, JointState)> {
    let start = Instant::now();
    let mut seen: Vec<(Duration, JointState)> = Vec::new();
    let mut last_beat = Instant::now();
    while start.elapsed() < duration {
        if last_beat.elapsed() >= Duration::from_millis(100) {
            between(link);
            last_beat = Instant::now();
        }
        if let Ok(s) = link.state()
            && seen.last().is_none_or(|(_, last)| last.time_s != s.time_s)
        {
            seen.push((start.elapsed(), s));
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    seen
}

fn max_motion(states: &[(Duration, JointState)], from: &[f64]) -> f64 {
    states
        .iter()
        .flat_map(|(_, s)| s.positions.iter().zip(from).map(|(a, b)| (a - b).abs()))
        .fold(0.0, f64::max)
}

/// The states from `hold_within` on, and how they held against `from`.
struct Settled {
    states: usize,
    not_holding: usize,
    moved: f64,
}

impl Settled {
    fn of(states: &[(Duration, JointState)], from: &[f64], hold_within: Duration) -> Settled {
        let late: Vec<_> = states.iter().filter(|(t, _)| *t >= hold_within).cloned().collect();
        Settled {
            states: late.len(),
            not_holding: late.iter().filter(|(_, s)| s.status != RobotStatus::Holding).count(),
            moved: max_motion(&late, from),
        }
    }

    fn held(&self, tolerance: f64) -> bool {
        self.states > 0 && self.not_holding == 0 && self.moved <= tolerance
    }
}

/// Streams `q` (the measured position) as the command for 500 ms, one per
/// period. Stops at once, holding, if the robot moves away from `q` by more
/// than `tolerance` or its state cannot be read (a controller with other
/// units, joint order or offsets would move). `Ok` with what was seen when
/// the robot said it tracks and its acknowledgements followed the commands;
/// `Err` with what went wrong otherwise.
fn track_in_place(link: &mut dyn RobotLink, q: &[f64], tolerance: f64) -> Result<String, String> {
    let period = Duration::from_secs_f64(link.period_s());
    let start = Instant::now();
    let mut sent = 0;
    let (mut first_ack, mut last) = (None, None);
    let stop = |link: &mut dyn RobotLink, why: String| {
        if let Err(e) = link.hold() {
            tracing::error!("link check: the hold failed: {e}");
        }
        Err(why)
    };
    while start.elapsed() < Duration::from_millis(500) {
        sent += 1;
        if let Err(e) = link.send(sent, q) {
            return stop(link, format!("a command could not be sent: {e}"));
        }
        match link.state() {
            Ok(s) => {
                let moved = max_motion(&[(Duration::ZERO, s.clone())], q);
                if moved > tolerance {
                    return stop(
                        link,
                        format!("commanded to stay where it was, the robot moved {moved:.4} (stopped, holding)"),
                    );
                }
                first_ack.get_or_insert(s.command_seq);
                last = Some(s);
            }
            Err(e) => return stop(link, format!("commanded in place, its state failed: {e}")),
        }
        std::thread::sleep(period);
    }
    let (Some(first_ack), Some(last)) = (first_ack, last) else {
        return Err("no state while commanded".into());
    };
    // The acknowledgements (the link's own seqs, one per command here) must
    // follow the commands, not stop at the first.
    let advanced = last.command_seq.saturating_sub(first_ack);
    if last.status == RobotStatus::Tracking && advanced + 12 >= sent {
        Ok(format!(
            "tracked in place ({sent} commands, acknowledgements advanced by {advanced})"
        ))
    } else {
        Err(format!(
            "told to track in place it reported {:?}, its acknowledgements advanced by {advanced} over {sent} commands",
            last.status
        ))
    }
}

/// What `track_in_place` found, as the finding's prefix, and whether it passed.
fn tracked(link: &mut dyn RobotLink, q: &[f64], options: &CheckOptions, then: &str) -> (bool, String) {
    if !options.track_in_place {
        return (true, String::new());
    }
    match track_in_place(link, q, options.still_tolerance) {
        Ok(seen) => (true, format!("{seen}, then {then}: ")),
        Err(why) => (false, format!("{why}; then {then}: ")),
    }
}

fn heartbeat(link: &mut dyn RobotLink) {
    if let Err(e) = link.heartbeat() {
        tracing::warn!("link check: heartbeat failed: {e}");
    }
}

/// Runs R1–R3 on a connected link; the robot ends holding. Commands
/// nothing but the measured position, and that only with `track_in_place`.
pub fn check(link: &mut dyn RobotLink, options: &CheckOptions) -> Vec<Finding> {
    let mut findings = Vec::new();
    // R1: one second of heartbeats.
    let states = watch(link, Duration::from_secs(1), &mut heartbeat);
    let rate = states.len() as f64;
    findings.push(Finding {
        requirement: Requirement::StateStream,
        passed: rate >= options.min_state_rate_hz,
        detail: format!(
            "{rate:.0} states in 1 s (at least {:.0} required)",
            options.min_state_rate_hz
        ),
    });
    let Some((_, before)) = states.last().cloned() else {
        for requirement in [Requirement::HoldOnCommand, Requirement::HoldOnSilence] {
            findings.push(Finding {
                requirement,
                passed: false,
                detail: "not checked: the robot sent no state".into(),
            });
        }
        return findings;
    };
    // R2: (tracking in place first, if asked) hold, then half a second of heartbeats.
    let (tracked_ok, tracked_seen) = tracked(link, &before.positions, options, "held");
    let hold = link.hold();
    let states = watch(link, Duration::from_millis(500), &mut heartbeat);
    let settled = Settled::of(&states, &before.positions, options.hold_within);
    findings.push(Finding {
        requirement: Requirement::HoldOnCommand,
        passed: hold.is_ok() && tracked_ok && settled.held(options.still_tolerance),
        detail: match hold {
            Err(e) => format!("the hold could not be sent: {e}"),
            Ok(()) => format!(
                "{tracked_seen}{} states from {} ms after the hold: {} not holding, joints moved up to {:.4} (at most {} allowed)",
                settled.states,
                options.hold_within.as_millis(),
                settled.not_holding,
                settled.moved,
                options.still_tolerance
            ),
        },
    });
    // R3: silence. The robot keeps sending states (the protocol says so
    // whether or not a command arrives); from 100 ms on they must say holding.
    let held = states
        .last()
        .map_or(before.positions.clone(), |(_, s)| s.positions.clone());
    let (tracked_ok, mut tracked_seen) = tracked(link, &held, options, "silent");
    if !options.track_in_place {
        tracked_seen = "the robot was holding already: its watchdog was not exercised (--track-in-place does); ".into();
    }
    let states = watch(link, options.silence, &mut |_| {});
    let settled = Settled::of(&states, &held, options.hold_within);
    let longest_gap = states
        .windows(2)
        .map(|w| w[1].0 - w[0].0)
        .max()
        .unwrap_or(options.silence);
    findings.push(Finding {
        requirement: Requirement::HoldOnSilence,
        passed: tracked_ok && settled.held(options.still_tolerance) && longest_gap <= Duration::from_millis(50),
        detail: format!(
            "{tracked_seen}{} states from {} ms to {} ms of silence: {} not holding, joints moved up to {:.4} (at most {} allowed), longest gap between states {} ms (at most 50)",
            settled.states,
            options.hold_within.as_millis(),
            options.silence.as_millis(),
            settled.not_holding,
            settled.moved,
            options.still_tolerance,
            longest_gap.as_millis()
        ),
    });
    // Leave the link alive and the robot holding.
    heartbeat(link);
    if let Err(e) = link.hold() {
        tracing::error!("link check: the final hold failed: {e}");
    }
    findings
}
