//! The robot link and mocap source the console drives, and their status.

use serde::Serialize;

use crate::clock::Pacing;
use crate::control::RealtimeStatus;
use crate::mocap::MocapSource;
use crate::robot::{LinkSecurity, LinkStats, RobotLink, RobotStatus};

pub struct Hardware {
    pub link: Box<dyn RobotLink>,
    pub mocap: Box<dyn MocapSource>,
    pub pacing: Pacing,
}

/// What `/api/status` reports about the hardware.
#[derive(Debug, Clone, Default, Serialize, utoipa::ToSchema)]
pub struct HardwareStatus {
    pub link: String,
    /// How the robot link's datagrams are protected (`insecure_no_key`
    /// says that anyone on the robot network can command the robot).
    pub link_security: LinkSecurity,
    pub mocap: String,
    pub control_rate_hz: f64,
    pub mocap_rate_hz: f64,
    pub pacing: String,
    /// The control thread's scheduling (SCHED_FIFO or the fallback and why).
    pub realtime: RealtimeStatus,
    /// The robot answered the last idle heartbeat.
    pub link_alive: bool,
    /// Heartbeats the control thread sent between trials.
    pub idle_ticks: u64,
    /// What the robot said last (between trials).
    pub robot_status: Option<RobotStatus>,
    /// Command-period jitter of the last trial (ms): median and 99th percentile.
    pub jitter_p50_ms: Option<f64>,
    pub jitter_p99_ms: Option<f64>,
    /// The largest |jitter| of the last trial (ms).
    pub jitter_max_ms: Option<f64>,
    /// Periods more than one period late, over every trial since start.
    pub missed_periods: u64,
    /// The same for the last trial.
    pub trial_missed_periods: Option<u64>,
    pub link_stats: LinkStats,
    /// Why motion cannot start now (no controller listens, say): approval
    /// is refused while this is set. Refreshed every idle heartbeat.
    pub link_not_ready: Option<String>,
    /// The link's ROS 2 topics as discovery sees them (ROS 2 links only):
    /// matched endpoints, QoS mismatches, the last message's age and rate.
    pub link_topics: Vec<crate::ros2::TopicHealth>,
    /// The mocap stream now (refreshed every idle heartbeat and after each trial).
    pub mocap_health: crate::mocap::MocapHealth,
    pub last_mocap_frames: usize,
    pub last_mocap_invalid: usize,
    /// Of those, frames whose pose jumped farther than the joints' speeds allow.
    pub last_mocap_jumps: usize,
    pub last_mocap_gap_fraction: Option<f64>,
    pub last_link_error: Option<String>,
}

/// p50, p99 and max of |jitter| in milliseconds, and periods more than one period late.
impl HardwareStatus {
    /// What is known of `hardware` before the control thread starts.
    pub fn of(hardware: &Hardware, control_rate_hz: f64) -> HardwareStatus {
        HardwareStatus {
            link: hardware.link.describe(),
            link_security: hardware.link.security(),
            link_not_ready: hardware.link.readiness().err().map(|e| e.to_string()),
            link_topics: hardware.link.topics(),
            mocap: hardware.mocap.describe(),
            control_rate_hz,
            mocap_rate_hz: hardware.mocap.rate_hz(),
            pacing: format!("{:?}", hardware.pacing).to_lowercase(),
            ..HardwareStatus::default()
        }
    }
}

pub fn jitter_summary(jitter_s: &[f64], period_s: f64) -> (Option<f64>, Option<f64>, Option<f64>, u64) {
    if jitter_s.is_empty() {
        return (None, None, None, 0);
    }
    let mut abs: Vec<f64> = jitter_s.iter().map(|j| j.abs() * 1e3).collect();
    abs.sort_by(f64::total_cmp);
    let pick = |q: f64| abs[((abs.len() - 1) as f64 * q).round() as usize];
    let missed = jitter_s.iter().filter(|&&j| j > period_s).count() as u64;
    (Some(pick(0.5)), Some(pick(0.99)), Some(pick(1.0)), missed)
}
