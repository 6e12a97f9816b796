//! The control thread's part of a trial's live view: one push into a queue
//! per sample, whatever the number of viewers; the fan-out thread does the
//! rest (recording, every viewer).

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::common;

use ilc_console::control::{LiveSample, sample_queue};
use ilc_console::events::EventBus;
use ilc_console::ids::SessionId;
use ilc_console::recording::{LiveRecording, RecordingHeader, open_file};
use ilc_console::session::fanout::{Sinks, spawn};
use ilc_core::tasks::Trajectory;

/// The median time of the control thread's push per sample (ns), with
/// `viewers` WebSocket-like receivers on the bus, over one 10 s trial.
fn median_push_ns(viewers: usize, dir: &std::path::Path) -> f64 {
    let robot = common::humanoid();
    let dof = robot.model.dof();
    let pose = robot.model.forward(robot.model.reference());
    let samples = 1201;
    let reference = Arc::new(Trajectory {
        poses: vec![pose; samples],
        sample_period_s: 1.0 / 120.0,
    });
    let header = RecordingHeader {
        session_id: SessionId(1),
        trial: viewers,
        joint_names: robot.model.joint_names().map(String::from).collect(),
        reference: Arc::new(reference.poses.clone()),
        desired: Arc::new(reference.poses.clone()),
        metadata: BTreeMap::new(),
        settings: BTreeMap::new(),
        robot: None,
    };
    let path = dir.join(format!("trial-{viewers}.mcap"));
    let recording = Arc::new(LiveRecording::start(&path, header, open_file()).unwrap());
    let events = EventBus::new(4096);
    // Receivers that never read: the slowest viewers there are.
    let receivers: Vec<_> = (0..viewers).map(|_| events.subscribe()).collect();
    let (mut queue, consumer) = sample_queue(dof, 8192);
    let fanout = spawn(
        consumer,
        Sinks {
            live: ilc_console::foxglove::LiveTrial {
                feed: ilc_console::foxglove::LiveFeed::new(16, None),
                header: recording.header(),
            },
            recording: recording.clone(),
            events: Arc::new(events.clone()),
            reference,
            decimate: 1,
            session: SessionId(1),
            trial: viewers,
        },
    )
    .unwrap();
    let q = robot.model.reference().to_vec();
    let mut times = Vec::with_capacity(samples);
    for i in 0..samples {
        let s = LiveSample {
            index: i,
            time_s: i as f64 / 120.0,
            unix_ns: 1_000_000 + i as u64,
            commanded: &q,
            measured: &q,
            latest_pose: Some(pose),
            frames: &[],
        };
        let t = Instant::now();
        let queued = queue.push(&s);
        times.push(t.elapsed().as_nanos() as f64);
        assert!(queued, "sample {i} was dropped");
        // A period's worth of room for the fan-out, scaled down.
        std::thread::sleep(Duration::from_micros(200));
    }
    drop(queue);
    fanout.join().unwrap();
    drop(receivers);
    times.sort_by(f64::total_cmp);
    times[times.len() / 2]
}

#[test]
fn the_per_sample_push_does_not_grow_with_the_viewers() {
    let dir = tempfile::tempdir().unwrap();
    let one = median_push_ns(1, dir.path());
    let many = median_push_ns(300, dir.path());
    eprintln!("control-thread push per sample, median: {one:.0} ns with 1 viewer, {many:.0} ns with 300");
    // The same two loads and a copy either way; timer noise aside.
    assert!(
        many < 3.0 * one + 500.0,
        "1 viewer: {one} ns, 300 viewers: {many} ns per sample"
    );
}
