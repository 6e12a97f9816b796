//! A trial's live samples, from the control thread's queue to the live
//! recording, the WebSocket viewers and Foxglove clients, on a thread of normal priority: the
//! control thread only pushes into the queue (see `control/samples.rs`), so
//! its work per period is the same whatever the number of viewers, and a
//! viewer that falls behind skips messages (`lagged`) without slowing
//! anyone.

use std::sync::Arc;
use std::time::Duration;

use ilc_core::tasks::Trajectory;

use crate::control::SampleConsumer;
use crate::foxglove::LiveTrial;
use crate::ids::SessionId;
use crate::recording::LiveRecording;
use crate::session::{Announcer, SessionEvent};

/// How often the fan-out looks for samples when the queue is empty: well
/// inside a 120 Hz period's worth of live-view latency, and no wake-up from
/// the control thread.
const POLL: Duration = Duration::from_millis(2);

/// Where one trial's samples go.
pub struct Sinks {
    pub recording: Arc<LiveRecording>,
    /// Foxglove clients get every sample.
    pub live: LiveTrial,
    pub events: Arc<dyn Announcer>,
    pub reference: Arc<Trajectory>,
    /// Every `decimate`-th sample goes to viewers (all to the recording).
    pub decimate: usize,
    pub session: SessionId,
    pub trial: usize,
}

/// Starts the fan-out of `queue`; it ends once the trial's producer is
/// dropped and every sample is delivered (join it before closing the
/// recording).
pub fn spawn(mut queue: SampleConsumer, sinks: Sinks) -> std::io::Result<std::thread::JoinHandle<()>> {
    std::thread::Builder::new()
        .name(format!("fanout-{}-{}", sinks.session, sinks.trial))
        .spawn(move || {
            while !queue.finished() {
                let mut any = false;
                while queue.pop(|s| deliver(&sinks, &s)) {
                    any = true;
                }
                if !any {
                    std::thread::sleep(POLL);
                }
            }
            let dropped = queue.dropped();
            if dropped > 0 {
                tracing::error!(
                    dropped,
                    session = %sinks.session,
                    trial = sinks.trial,
                    "live samples dropped: the fan-out fell behind"
                );
            }
        })
}

fn deliver(sinks: &Sinks, s: &crate::control::QueuedSample<'_>) {
    sinks.recording.sample(s);
    sinks.live.sample(s);
    if s.index.is_multiple_of(sinks.decimate) && sinks.events.listening() {
        let reference = &sinks.reference;
        let r = &reference.poses[s.index.min(reference.len() - 1)];
        sinks.events.announce(SessionEvent::Sample {
            session: sinks.session,
            trial: sinks.trial,
            index: s.index,
            time_s: s.time_s,
            tool: s
                .latest_pose
                .map(|p| [p.translation.x, p.translation.y, p.translation.z]),
            reference: [r.translation.x, r.translation.y, r.translation.z],
            error: s.latest_pose.map(|p| ilc_core::kinematics::pose_error(r, &p).into()),
            joints: s.measured.to_vec(),
        });
    }
}
