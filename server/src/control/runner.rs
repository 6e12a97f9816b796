//! The control thread: it alone owns the robot link and the mocap source.
//! Between trials it sends heartbeats (so the status bar shows the link
//! alive or dead) and holds the robot whenever the interlock trips; during a
//! trial it streams the approved command at the control rate. It runs with
//! real-time priority where the OS permits, and a panic inside a trial is
//! caught here: the robot holds and the trial ends `failed`.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender};

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::hardware::{Hardware, HardwareStatus, jitter_summary};
use super::interlock::Interlock;
use crate::control::{
    ExecOptions, Fault, LiveSample, RealtimeRequest, StopCause, StopRequest, TrialPlan, TrialRecord, enter_realtime,
    run_trial_into,
};
use crate::registration::{CaptureError, CaptureSettings, capture_held_pose};
use crate::robot::RobotLink;
use crate::sync::lock as guard;

/// Heartbeats while idle: the protocol asks for at least 10 Hz.
const HEARTBEAT: Duration = Duration::from_millis(100);

/// One approved trial for the control thread.
pub struct TrialJob {
    pub commands: Vec<Vec<f64>>,
    /// The model for the pre-motion mocap check (`None`: no check).
    pub model: Option<Box<ilc_core::kinematics::RobotModel>>,
    /// Called on the control thread after every sample: must not block.
    pub observer: Box<dyn FnMut(LiveSample<'_>) + Send>,
    /// Why the live recording failed, if it did: the trial then stops.
    /// Checked every period.
    pub stop_check: Box<dyn Fn() -> Option<String> + Send>,
    /// Receives the record on its own thread (bookkeeping may be slow).
    pub done: Box<dyn FnOnce(TrialRecord) + Send>,
}

pub(super) enum Command {
    Run(Box<TrialJob>),
    /// Capture a held pose for registration (nothing is commanded).
    Capture {
        model: Box<ilc_core::kinematics::RobotModel>,
        reply: Sender<Result<ilc_core::registration::HeldPose, CaptureError>>,
    },
    Wake,
    Stop,
}

pub struct TrialRunner {
    tx: Sender<Command>,
    handle: Mutex<Option<std::thread::JoinHandle<()>>>,
    status: Arc<Mutex<HardwareStatus>>,
}

/// Sends hold and handles its failure once: logged as an error.
fn hold(link: &mut dyn RobotLink, why: &str) -> bool {
    match catch_unwind(AssertUnwindSafe(|| link.hold())) {
        Ok(Ok(())) => true,
        Ok(Err(e)) => {
            tracing::error!(error = %e, why, "hold failed");
            false
        }
        Err(_) => {
            tracing::error!(why, "hold panicked");
            false
        }
    }
}

fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}

/// The waker the interlock calls: a channel send, which never blocks.
pub fn waker(tx: &Sender<Command>) -> Box<dyn Fn() + Send + Sync> {
    let tx = Mutex::new(tx.clone());
    Box::new(move || {
        let _ = guard(&tx).send(Command::Wake);
    })
}

/// A channel pair for a runner and its interlock.
pub fn channel() -> (Sender<Command>, Receiver<Command>) {
    std::sync::mpsc::channel()
}

impl TrialRunner {
    pub fn start(
        hardware: Hardware,
        interlock: Arc<Interlock>,
        exec: ExecOptions,
        realtime: RealtimeRequest,
        status: HardwareStatus,
        channel: (Sender<Command>, Receiver<Command>),
    ) -> std::io::Result<TrialRunner> {
        let (tx, rx) = channel;
        let status = Arc::new(Mutex::new(status));
        // Bookkeeping (files, learner, journal) runs on one thread started
        // now: the control thread hands each record over a channel and is
        // back at its heartbeat and e-stop duty at once, and no trial's
        // record depends on a thread that could not be started later.
        let finisher = Finisher::start()?;
        let handle = {
            let status = status.clone();
            std::thread::Builder::new()
                .name("control".into())
                .spawn(move || control_loop(hardware, interlock, exec, realtime, status, rx, finisher))?
        };
        Ok(TrialRunner {
            tx,
            handle: Mutex::new(Some(handle)),
            status,
        })
    }

    /// Hands a trial to the control thread; refused once it stopped.
    pub fn run(&self, job: TrialJob) -> Result<(), TrialJob> {
        self.tx.send(Command::Run(Box::new(job))).map_err(|e| match e.0 {
            Command::Run(job) => *job,
            _ => unreachable!("sent a Run"),
        })
    }

    /// Captures a held pose on the control thread (between trials), waiting
    /// for it: call off the async runtime.
    pub fn capture(
        &self,
        model: &ilc_core::kinematics::RobotModel,
    ) -> Result<ilc_core::registration::HeldPose, CaptureError> {
        let (reply, rx) = std::sync::mpsc::channel();
        let stopped = || CaptureError::Link("the control thread has stopped".into());
        self.tx
            .send(Command::Capture {
                model: Box::new(model.clone()),
                reply,
            })
            .map_err(|_| stopped())?;
        rx.recv().map_err(|_| stopped())?
    }

    /// A copy of the hardware status (short lock).
    pub fn status(&self) -> HardwareStatus {
        guard(&self.status).clone()
    }

    /// Holds the robot and ends the control thread (after any trial).
    pub fn stop(&self) {
        let _ = self.tx.send(Command::Stop);
        let Some(h) = guard(&self.handle).take() else { return };
        // Joining itself would never return; the Stop already went out.
        if h.thread().id() == std::thread::current().id() {
            return;
        }
        if h.join().is_err() {
            tracing::error!("the control thread panicked");
        }
    }
}

impl Drop for TrialRunner {
    fn drop(&mut self) {
        self.stop();
    }
}

struct Held {
    positions: Option<Vec<f64>>,
    since: Instant,
}

fn control_loop(
    mut hw: Hardware,
    interlock: Arc<Interlock>,
    exec: ExecOptions,
    realtime: RealtimeRequest,
    status: Arc<Mutex<HardwareStatus>>,
    rx: Receiver<Command>,
    finisher: Finisher,
) {
    let rt = enter_realtime(&realtime);
    match &rt.fallback_reason {
        Some(why) => tracing::warn!(reason = %why, "control thread without real-time scheduling"),
        None => tracing::info!(priority = ?rt.priority, "control thread on SCHED_FIFO"),
    }
    guard(&status).realtime = rt;
    let mut handled_trips = 0u64;
    let mut held = Held {
        positions: None,
        since: Instant::now(),
    };
    loop {
        // A trip (e-stop, shutdown) holds the robot at once, trial or not.
        let trips = interlock.trips();
        if trips != handled_trips {
            handled_trips = trips;
            if interlock.latched() {
                hold(hw.link.as_mut(), "emergency stop");
                interlock.note_hold();
                held.since = Instant::now();
            }
        }
        match rx.recv_timeout(HEARTBEAT) {
            Ok(Command::Run(job)) => {
                run_job(&mut hw, &interlock, &exec, &status, &mut held, &finisher, *job);
                // Trips seen during the trial were held by the trial itself.
                handled_trips = interlock.trips();
            }
            Ok(Command::Capture { model, reply }) => {
                let captured = capture(&mut hw, &interlock, &model);
                // The asker may have gone (request cancelled): nothing to tell.
                let _ = reply.send(captured);
                // A trip during the capture is held at the top of the loop,
                // within the period in which the capture noticed it.
            }
            Ok(Command::Wake) => {}
            Ok(Command::Stop) | Err(RecvTimeoutError::Disconnected) => {
                hold(hw.link.as_mut(), "shutdown");
                interlock.note_hold();
                return;
            }
            Err(RecvTimeoutError::Timeout) => {
                // A panic in a backend's heartbeat must not end the thread
                // that carries the e-stop: the robot holds and the loop goes on.
                let ticked = catch_unwind(AssertUnwindSafe(|| {
                    idle_tick(&mut hw, &status, &mut held, exec.held_settle_s)
                }));
                if let Err(p) = ticked {
                    tracing::error!(panic = %panic_text(&*p), "the idle heartbeat panicked; holding");
                    hold(hw.link.as_mut(), "a panic in the idle heartbeat");
                    held.since = Instant::now();
                }
            }
        }
    }
}

/// A registration capture on the control thread: it stops within a period
/// of an e-stop or shutdown, and a panic in it holds the robot instead of
/// ending the thread that carries the e-stop.
fn capture(
    hw: &mut Hardware,
    interlock: &Interlock,
    model: &ilc_core::kinematics::RobotModel,
) -> Result<ilc_core::registration::HeldPose, CaptureError> {
    if interlock.latched() {
        return Err(CaptureError::Stopped);
    }
    let mut pacer = hw.pacing.pacer();
    let Hardware { link, mocap, .. } = hw;
    let stop = || interlock.stop_requested().is_some();
    let result = catch_unwind(AssertUnwindSafe(|| {
        capture_held_pose(
            link.as_mut(),
            mocap.as_mut(),
            pacer.as_mut(),
            model,
            &CaptureSettings::default(),
            &stop,
        )
    }));
    result.unwrap_or_else(|p| {
        let text = panic_text(p.as_ref());
        tracing::error!(panic = %text, "the registration capture panicked; holding");
        hold(link.as_mut(), "registration capture panicked");
        Err(CaptureError::Link(format!("the capture failed: {text}")))
    })
}

fn idle_tick(hw: &mut Hardware, status: &Mutex<HardwareStatus>, held: &mut Held, settle_s: f64) {
    if let Err(e) = hw.link.heartbeat() {
        tracing::debug!(error = %e, "heartbeat not sent");
    }
    let state = hw.link.state();
    let mocap = hw.mocap.health();
    let not_ready = hw.link.readiness().err().map(|e| e.to_string());
    let topics = hw.link.topics();
    let mut st = guard(status);
    st.link_stats = hw.link.stats();
    st.link_not_ready = not_ready;
    st.link_topics = topics;
    st.mocap_health = mocap;
    st.idle_ticks += 1;
    match state {
        Ok(s) => {
            st.link_alive = true;
            st.robot_status = Some(s.status);
            if held.since.elapsed().as_secs_f64() < settle_s || held.positions.is_none() {
                held.positions = Some(s.positions);
            }
        }
        Err(e) => {
            st.link_alive = false;
            st.last_link_error = Some(e.to_string());
        }
    }
}

fn run_job(
    hw: &mut Hardware,
    interlock: &Interlock,
    exec: &ExecOptions,
    status: &Mutex<HardwareStatus>,
    held: &mut Held,
    finisher: &Finisher,
    job: TrialJob,
) {
    let TrialJob {
        commands,
        model,
        mut observer,
        stop_check,
        done,
    } = job;
    // The start-state check never skips: a position not known yet is read now.
    if held.positions.is_none()
        && let Ok(s) = hw.link.state()
    {
        held.positions = Some(s.positions);
    }
    let refused = |cause| {
        let mut r = TrialRecord::empty(0);
        r.outcome = crate::control::TrialOutcome::Aborted { cause, samples: 0 };
        r
    };
    let record = if interlock.latched() {
        // Latched between approval and start: nothing moves.
        refused(StopCause::Requested(
            interlock.stop_requested().unwrap_or(StopRequest::EmergencyStop),
        ))
    } else if held.positions.is_none() {
        refused(StopCause::HeldUnknown)
    } else {
        let mut pacer = hw.pacing.pacer();
        let Hardware { link, mocap, .. } = hw;
        let plan = TrialPlan {
            commands: &commands,
            held: held.positions.as_deref(),
            model: model.as_deref(),
        };
        let abort = || {
            let requested = interlock.stop_requested();
            if requested.is_some() {
                // The executor sends the hold as soon as this returns.
                interlock.note_hold();
            }
            requested
                .map(StopCause::Requested)
                .or_else(|| stop_check().map(StopCause::Recording))
        };
        let mut record = TrialRecord::empty(commands.len());
        let result = catch_unwind(AssertUnwindSafe(|| {
            run_trial_into(
                &mut record,
                link.as_mut(),
                mocap.as_mut(),
                &plan,
                exec,
                pacer.as_mut(),
                &abort,
                &mut *observer,
            )
        }));
        if let Err(p) = result {
            let text = panic_text(p.as_ref());
            tracing::error!(panic = %text, "the trial panicked; holding");
            hold(link.as_mut(), "trial panicked");
            // Keep what was executed; a half-pushed sample is cut off.
            let n = record
                .times_s
                .len()
                .min(record.commanded.len())
                .min(record.measured_joints.len());
            record.times_s.truncate(n);
            record.commanded.truncate(n);
            record.measured_joints.truncate(n);
            record.poses = None;
            record.outcome = crate::control::TrialOutcome::Failed {
                fault: Fault::Panic(text),
                samples: n,
            };
        }
        let (p50, p99, max, missed) = jitter_summary(pacer.jitter_s(), link.period_s());
        // Read before the status lock: the mocap source has a lock of its own.
        let mocap_health = mocap.health();
        let mut st = guard(status);
        st.jitter_p50_ms = p50;
        st.jitter_p99_ms = p99;
        st.jitter_max_ms = max;
        st.missed_periods += missed;
        st.trial_missed_periods = Some(missed);
        st.link_stats = link.stats();
        st.last_mocap_frames = record.mocap_frames;
        st.mocap_health = mocap_health;
        st.last_mocap_invalid = record.invalid_mocap_frames;
        st.last_mocap_jumps = record.rejected_mocap_jumps;
        if record.rejected_mocap_jumps > 0 {
            tracing::warn!(
                frames = record.rejected_mocap_jumps,
                "mocap poses that jumped beyond the joints' speeds were marked invalid"
            );
        }
        st.last_mocap_gap_fraction = record.poses.as_ref().map(|p| p.gap_fraction());
        if let crate::control::TrialOutcome::Aborted {
            cause: crate::control::StopCause::Link(e),
            ..
        } = &record.outcome
        {
            st.last_link_error = Some(e.to_string());
        }
        record
    };
    // The recording's last handle must be the bookkeeping's.
    drop(observer);
    drop(stop_check);
    // Held where the trial left it; heartbeats in the settle window follow it
    // while it settles.
    held.positions = record.measured_joints.last().cloned();
    held.since = Instant::now();
    finisher.finish(done, record);
}

type Finish = (Box<dyn FnOnce(TrialRecord) + Send>, TrialRecord);

/// The thread that finishes trials, in the order they ended.
struct Finisher(Sender<Finish>);

impl Finisher {
    fn start() -> std::io::Result<Finisher> {
        let (tx, rx) = std::sync::mpsc::channel::<Finish>();
        std::thread::Builder::new().name("trial-finish".into()).spawn(move || {
            for (done, record) in rx {
                // A panic in one trial's bookkeeping leaves the next ones theirs.
                if catch_unwind(AssertUnwindSafe(|| done(record))).is_err() {
                    tracing::error!("a trial's bookkeeping panicked");
                }
            }
        })?;
        Ok(Finisher(tx))
    }

    /// Hands `record` to `done` on the finishing thread (never blocks).
    fn finish(&self, done: Box<dyn FnOnce(TrialRecord) + Send>, record: TrialRecord) {
        if self.0.send((done, record)).is_err() {
            tracing::error!("the trial bookkeeping thread has ended: this trial's record is lost");
        }
    }
}
