//! The `Control` component: the robot side of the console. It owns the
//! control thread (`runner`, which alone owns the link and the mocap), the
//! e-stop latch and stop requests (`interlock`, atomics only) and the
//! one-trial-at-a-time token (`activity`).
//!
//! Locks: `activity` (a flag and a condvar, held for a flip) and the
//! runner's status mutex (a copy). The e-stop path takes neither: `trip`
//! touches atomics and a channel.

use std::sync::Arc;
use std::time::Duration;

use ilc_core::kinematics::RobotModel;
use ilc_core::registration::HeldPose;

use super::activity::{Activity, ActivityToken};
use super::error::ControlError;
use super::hardware::{Hardware, HardwareStatus};
use super::interlock::Interlock;
use super::runner::{self, TrialJob, TrialRunner};
use super::{ExecOptions, RealtimeRequest, StopRequest};
use crate::registration::CaptureError;

type Result<T> = std::result::Result<T, ControlError>;

pub struct Control {
    runner: TrialRunner,
    interlock: Arc<Interlock>,
    activity: Arc<Activity>,
}

impl Control {
    /// Starts the control thread on `hardware`.
    pub fn start(
        hardware: Hardware,
        exec: ExecOptions,
        realtime: RealtimeRequest,
        status: HardwareStatus,
    ) -> std::io::Result<Control> {
        let channel = runner::channel();
        let interlock = Arc::new(Interlock::new(runner::waker(&channel.0)));
        let runner = TrialRunner::start(hardware, interlock.clone(), exec, realtime, status, channel)?;
        Ok(Control {
            runner,
            interlock,
            activity: Arc::new(Activity::default()),
        })
    }

    /// Whether a new trial may be approved at all.
    pub fn check_accepting(&self) -> Result<()> {
        if self.interlock.shutting_down() {
            return Err(ControlError::ShuttingDown);
        }
        if self.interlock.latched() {
            return Err(ControlError::EstopLatched);
        }
        if let Some(reason) = self.runner.status().link_not_ready {
            return Err(ControlError::LinkNotReady(reason));
        }
        Ok(())
    }

    /// Reserves the robot for one trial. Any stop request left from before
    /// is cleared here, before the caller marks the session executing: a
    /// stop sent once the session shows the trial stops that trial.
    pub fn begin(&self) -> Result<ActivityToken> {
        let token = self.activity.begin().ok_or(ControlError::RobotBusy)?;
        self.interlock.clear_request();
        // An e-stop between the caller's check and here still latches.
        self.check_accepting()?;
        Ok(token)
    }

    /// Hands an approved trial to the control thread; with the control
    /// thread gone, the job comes back (so its caller undoes the start
    /// before the robot's token, inside the job, is released).
    pub fn run(&self, job: TrialJob) -> std::result::Result<(), Box<(ControlError, TrialJob)>> {
        self.runner
            .run(job)
            .map_err(|job| Box::new((ControlError::ThreadGone, job)))
    }

    /// Stops any trial at once (the control thread holds within a period).
    /// True when this stop latched the e-stop (it was not latched).
    pub fn trip(&self, request: StopRequest) -> bool {
        self.interlock.trip(request)
    }

    /// Whether the latch may be cleared now: not while shutting down or
    /// while a trial is still stopping.
    pub fn can_reset(&self) -> Result<()> {
        if self.interlock.shutting_down() {
            return Err(ControlError::ShuttingDown);
        }
        if self.activity.busy() {
            return Err(ControlError::TrialStopping);
        }
        Ok(())
    }

    /// Stops requested since start (a snapshot for [`Control::reset_unless_tripped_since`]).
    pub fn trips(&self) -> u64 {
        self.interlock.trips()
    }

    /// Clears the e-stop latch unless another stop came after `trips` was
    /// read (then it stays latched: 409); refused while a trial is still stopping.
    pub fn reset_unless_tripped_since(&self, trips: u64) -> Result<()> {
        self.can_reset()?;
        if !self.interlock.reset_if_trips(trips) {
            return Err(ControlError::EstopLatched);
        }
        Ok(())
    }

    pub fn latched(&self) -> bool {
        self.interlock.latched()
    }

    /// From the newest e-stop to the hold the control thread sent for it (ms).
    pub fn last_estop_to_hold_ms(&self) -> Option<f64> {
        self.interlock.last_trip_to_hold_ms()
    }

    pub fn busy(&self) -> bool {
        self.activity.busy()
    }

    /// Waits until no trial runs or is booked; false on timeout.
    pub fn wait_idle(&self, deadline: Duration) -> bool {
        self.activity.wait_idle(deadline)
    }

    pub fn status(&self) -> HardwareStatus {
        self.runner.status()
    }

    /// Captures the held pose between trials (blocks for the capture).
    pub fn capture(&self, model: &RobotModel) -> std::result::Result<HeldPose, CaptureError> {
        self.runner.capture(model)
    }

    /// Holds the robot and ends the control thread.
    pub fn stop(&self) {
        self.runner.stop();
    }
}
