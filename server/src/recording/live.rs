//! A trial's MCAP written while the trial runs.
//!
//! The control thread hands each sample to a recorder thread without ever
//! waiting on it: it appends to a shared buffer only when its lock is free
//! (`try_lock`), keeping samples in a buffer of its own meanwhile, and it
//! wakes nobody (a wake-up could wait on a lock a preempted, lower-priority
//! thread holds). The recorder drains the buffer every few milliseconds.
//! Past [`QUEUE`] samples in waiting, samples are dropped from the recording
//! and counted. The recorder writes zstd chunks and closes one
//! at least every [`FLUSH_INTERVAL`], flushing and fsyncing the file, so a
//! kill -9 loses at most the last second. Each sample brings the raw mocap
//! frames of its period (`/mocap/raw`, capture and receive times), so the
//! tool's poses survive a crash too: recovery reads them back and the
//! interrupted trial is aligned from them. When the trial ends the learner's
//! results (aligned poses, errors, metrics) are appended and the file gets
//! its summary. A file left without a summary is repaired by
//! [`super::recover`] (`recovery.rs`).

use std::collections::BTreeMap;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use ilc_core::ilc::TrialMetrics;
use ilc_core::kinematics::{LinkTree, Pose};
use ilc_core::nalgebra::Vector6;
use mcap::records::MessageHeader;
use serde_json::{Value, json};

use super::RecordingError;
use super::schemas::{self, error_json, frame, joints_json, link_transforms, pose_json, stamp};
use crate::control::{QueuedFrame, TrialRecord};
use crate::ids::SessionId;

/// The longest a written sample waits in memory before it is on disk.
pub const FLUSH_INTERVAL: Duration = Duration::from_secs(1);
/// Samples in waiting between the control thread and the recorder (10 s at 120 Hz).
pub const QUEUE: usize = 1200;
/// How often the recorder takes the samples waiting.
const DRAIN: Duration = Duration::from_millis(20);

/// A file a recording can be written to: [`std::fs::File`], or a test double
/// that fails.
pub trait RecordingFile: Write + Seek + Send {
    /// Makes written bytes durable (fsync).
    fn sync(&mut self) -> std::io::Result<()>;
}

impl RecordingFile for std::fs::File {
    fn sync(&mut self) -> std::io::Result<()> {
        self.sync_data()
    }
}

/// Opens the file a recording goes to.
pub type OpenRecording = Arc<dyn Fn(&Path) -> std::io::Result<Box<dyn RecordingFile>> + Send + Sync>;

/// Creates plain files.
pub fn open_file() -> OpenRecording {
    Arc::new(|path: &Path| Ok(Box::new(std::fs::File::create(path)?) as Box<dyn RecordingFile>))
}

/// Flushing this writer also makes the bytes durable.
struct Durable(BufWriter<Box<dyn RecordingFile>>);

impl Write for Durable {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.0.flush()?;
        self.0.get_mut().sync()
    }
}

impl Seek for Durable {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.0.seek(pos)
    }
}

/// What is known before the trial moves.
pub struct RecordingHeader {
    pub session_id: SessionId,
    pub trial: usize,
    pub joint_names: Vec<String>,
    pub reference: Arc<Vec<Pose>>,
    pub desired: Arc<Vec<Pose>>,
    /// Written as the MCAP metadata record `trial`: who approved, the plan id, settings.
    pub metadata: BTreeMap<String, String>,
    /// Written as the metadata record `settings`: one key per session
    /// setting (law, gamma, cutoff_hz, ...), each value as JSON text.
    pub settings: BTreeMap<String, String>,
    /// The robot Foxglove draws: the URDF as an attachment, as metadata and
    /// on `/robot_description`, and every link on `/tf` from the measured joints.
    pub robot: Option<RecordedRobot>,
}

/// The robot a recording describes.
#[derive(Clone)]
pub struct RecordedRobot {
    pub urdf: Arc<str>,
    /// The URDF with stick-figure visuals, on `/robot_description`.
    pub display_urdf: Arc<str>,
    pub tree: Arc<LinkTree>,
}

impl RecordedRobot {
    pub fn of(robot: &crate::config::LoadedRobot) -> RecordedRobot {
        RecordedRobot {
            urdf: robot.urdf.clone(),
            display_urdf: robot.display_urdf.clone(),
            tree: robot.tree.clone(),
        }
    }
}

/// `key → JSON text` for each top-level field of a settings object, so a
/// metadata viewer lists law, gamma, cutoff_hz and the rest one per row.
pub fn settings_metadata(settings: &Value) -> BTreeMap<String, String> {
    match settings {
        Value::Object(fields) => fields
            .iter()
            .map(|(k, v)| {
                let text = match v {
                    Value::String(s) => s.clone(),
                    other => other.to_string(),
                };
                (k.clone(), text)
            })
            .collect(),
        _ => BTreeMap::new(),
    }
}

/// What the trial's end adds.
pub struct RecordingTail {
    pub times_unix_ns: Vec<u64>,
    pub measured: Option<Vec<Pose>>,
    pub gap: Option<Vec<bool>>,
    pub errors: Option<Vec<Vector6<f64>>>,
    pub filtered_errors: Option<Vec<Vector6<f64>>>,
    pub metrics: Option<TrialMetrics>,
    pub outcome: String,
    /// Approvals, notes and stops, as `foxglove.Log` on `/log`.
    pub logs: Vec<LogLine>,
}

/// One `foxglove.Log` message.
#[derive(Debug, Clone, PartialEq)]
pub struct LogLine {
    pub unix_ns: u64,
    pub level: LogLevel,
    /// Who or what: `approval`, `note`, `stop`.
    pub name: String,
    pub message: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogLevel {
    Info = 2,
    Warning = 3,
    Error = 4,
}

impl RecordingTail {
    /// The end of an executed trial: sample times from its start at the
    /// control period, the aligned tool poses and their errors against
    /// `reference`, and what the learner made of them.
    pub fn of_trial(
        record: &TrialRecord,
        reference: &[Pose],
        period_s: f64,
        filtered_errors: Option<Vec<Vector6<f64>>>,
        metrics: Option<TrialMetrics>,
        outcome: &str,
    ) -> RecordingTail {
        let n = record.times_s.len().min(reference.len());
        RecordingTail {
            times_unix_ns: (0..record.times_s.len())
                .map(|j| sample_unix_ns(record.started_unix_ns, j, period_s))
                .collect(),
            measured: record.poses.as_ref().map(|p| p.poses.clone()),
            gap: record.poses.as_ref().map(|p| p.gap.clone()),
            errors: record
                .poses
                .as_ref()
                .map(|p| ilc_core::ilc::tracking_errors(&reference[..n], &p.poses[..n.min(p.poses.len())])),
            filtered_errors,
            metrics,
            outcome: outcome.into(),
            logs: Vec::new(),
        }
    }
}

/// The wall-clock stamp of sample `j` of a trial that started at `started_unix_ns`.
pub fn sample_unix_ns(started_unix_ns: u64, j: usize, period_s: f64) -> u64 {
    started_unix_ns + (j as f64 * period_s * 1e9) as u64
}

/// Writes a trial that has already run (a headless session) through the
/// same recorder the console uses while a trial runs, so both files read
/// alike.
pub fn write_finished_trial(
    path: &Path,
    header: RecordingHeader,
    record: &TrialRecord,
    period_s: f64,
    tail: RecordingTail,
) -> Result<(), RecordingError> {
    let recording = LiveRecording::start(path, header, open_file()).map_err(|e| RecordingError::io(path, e))?;
    for (j, (commanded, measured)) in record.commanded.iter().zip(&record.measured_joints).enumerate() {
        recording.sample(&crate::control::QueuedSample {
            index: j,
            time_s: record.times_s.get(j).copied().unwrap_or(j as f64 * period_s),
            unix_ns: sample_unix_ns(record.started_unix_ns, j, period_s),
            commanded,
            measured,
            latest_pose: None,
            // A headless trial keeps no raw frames; its aligned poses are in the tail.
            frames: &[],
            frames_cut: 0,
        });
    }
    recording.finish(tail)
}

struct Sample {
    index: usize,
    unix_ns: u64,
    /// The sample's instant on the console's clock (s): the frames' receipt.
    time_s: f64,
    commanded: Vec<f64>,
    measured: Vec<f64>,
    frames: Vec<QueuedFrame>,
}

/// The hand-off between the control thread and the recorder.
#[derive(Default)]
struct Handoff {
    /// Taken by the recorder; appended to by the control thread when free.
    shared: Mutex<Vec<Sample>>,
    /// The control thread's own: only it locks this, so it never waits.
    spill: Mutex<Vec<Sample>>,
}

impl Handoff {
    /// Once the control thread is done: what it still holds goes to the recorder.
    fn hand_over(&self) {
        let spilled = std::mem::take(&mut *self.spill.lock().unwrap_or_else(|e| e.into_inner()));
        self.shared.lock().unwrap_or_else(|e| e.into_inner()).extend(spilled);
    }
}

/// The recorder's side that the trial holds.
pub struct LiveRecording {
    header: Arc<RecordingHeader>,
    handoff: Arc<Handoff>,
    /// Carries the end of the trial (from the bookkeeping thread, not the control thread).
    tx: Option<Sender<Box<RecordingTail>>>,
    handle: Option<std::thread::JoinHandle<Result<(), RecordingError>>>,
    dropped: Arc<AtomicU64>,
    /// Mocap frames beyond the ring's per-sample bound, missing from `/mocap/raw`.
    frames_cut: AtomicU64,
    error: Arc<Mutex<Option<String>>>,
    path: PathBuf,
}

impl LiveRecording {
    /// Starts the recorder thread; the file is created there.
    pub fn start(path: &Path, header: RecordingHeader, open: OpenRecording) -> std::io::Result<LiveRecording> {
        let header = Arc::new(header);
        let (tx, rx) = std::sync::mpsc::channel();
        let handoff = Arc::new(Handoff::default());
        let error = Arc::new(Mutex::new(None));
        let dropped = Arc::new(AtomicU64::new(0));
        let handle = {
            let path = path.to_path_buf();
            let error = error.clone();
            let handoff = handoff.clone();
            let header = header.clone();
            std::thread::Builder::new()
                .name(format!("record-{}-{}", header.session_id, header.trial))
                .spawn(move || {
                    let r = record(&path, &header, open, &handoff, rx).map_err(|e| RecordingError::mcap(&path, e));
                    if let Err(e) = &r {
                        *error.lock().unwrap_or_else(|p| p.into_inner()) = Some(e.to_string());
                    }
                    r
                })?
        };
        Ok(LiveRecording {
            header,
            handoff,
            tx: Some(tx),
            handle: Some(handle),
            dropped,
            frames_cut: AtomicU64::new(0),
            error,
            path: path.to_path_buf(),
        })
    }

    /// What the recording describes (the trial, its paths, the robot).
    pub fn header(&self) -> Arc<RecordingHeader> {
        self.header.clone()
    }

    /// Never waits on the recorder (called by the fan-out thread).
    pub fn sample(&self, s: &crate::control::QueuedSample<'_>) {
        let sample = Sample {
            index: s.index,
            unix_ns: s.unix_ns,
            time_s: s.time_s,
            commanded: s.commanded.to_vec(),
            measured: s.measured.to_vec(),
            frames: s.frames.to_vec(),
        };
        if s.frames_cut > 0 {
            self.frames_cut.fetch_add(s.frames_cut as u64, Ordering::Relaxed);
        }
        // Only this thread locks `spill`: uncontended, it never waits.
        let mut spill = self.handoff.spill.lock().unwrap_or_else(|e| e.into_inner());
        if spill.len() >= QUEUE {
            self.dropped.fetch_add(1, Ordering::Relaxed);
            return;
        }
        spill.push(sample);
        if let Ok(mut shared) = self.handoff.shared.try_lock()
            && shared.len() + spill.len() <= QUEUE
        {
            shared.append(&mut spill);
        }
    }

    /// The recorder's failure, if it failed (the trial then stops).
    pub fn failure(&self) -> Option<String> {
        self.error.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }

    /// Samples the recorder could not keep up with.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Appends the trial's results and writes the summary; blocks until done.
    pub fn finish(mut self, tail: RecordingTail) -> Result<(), RecordingError> {
        self.handoff.hand_over();
        let dropped = self.dropped();
        if dropped > 0 {
            tracing::warn!(dropped, path = %self.path.display(), "the recorder fell behind; samples missing from the recording");
        }
        let cut = self.frames_cut.load(Ordering::Relaxed);
        if cut > 0 {
            tracing::warn!(cut, path = %self.path.display(), "mocap frames beyond the per-sample bound are missing from /mocap/raw (the trial's own alignment had them)");
        }
        if let Some(tx) = self.tx.take() {
            // A send failure means the recorder already stopped; join tells why.
            let _ = tx.send(Box::new(tail));
        }
        self.join()
    }

    fn join(&mut self) -> Result<(), RecordingError> {
        match self.handle.take() {
            Some(h) => h
                .join()
                .unwrap_or_else(|_| Err(RecordingError::Panicked(self.path.clone()))),
            None => Ok(()),
        }
    }
}

impl Drop for LiveRecording {
    /// Without `finish` the file is left flushed but without a summary:
    /// exactly what a crash leaves, and what [`super::recover`] repairs.
    fn drop(&mut self) {
        self.handoff.hand_over();
        self.tx.take();
        let _ = self.join();
    }
}

struct Channels {
    reference: u16,
    desired: u16,
    measured: u16,
    tf: u16,
    commanded: u16,
    measured_joints: u16,
    raw: u16,
    filtered: u16,
    metrics: u16,
    log: u16,
    /// `foxglove.FrameTransforms`: every link, from the measured joints.
    links: u16,
    robot_description: u16,
    mocap: u16,
}

fn add_channels<W: Write + Seek>(w: &mut mcap::Writer<W>) -> mcap::McapResult<Channels> {
    let meta = BTreeMap::new();
    let pose = w.add_schema(
        "foxglove.PoseInFrame",
        "jsonschema",
        schemas::pose_in_frame().as_bytes(),
    )?;
    let tf = w.add_schema(
        "foxglove.FrameTransform",
        "jsonschema",
        schemas::frame_transform().as_bytes(),
    )?;
    let joints = w.add_schema("ilc.JointPositions", "jsonschema", schemas::joints().as_bytes())?;
    let error = w.add_schema("ilc.PoseError", "jsonschema", schemas::pose_error().as_bytes())?;
    let metrics = w.add_schema("ilc.TrialMetrics", "jsonschema", schemas::metrics().as_bytes())?;
    let log = w.add_schema("foxglove.Log", "jsonschema", schemas::log().as_bytes())?;
    let tfs = w.add_schema(
        "foxglove.FrameTransforms",
        "jsonschema",
        schemas::frame_transforms().as_bytes(),
    )?;
    let text = w.add_schema("std_msgs/String", "jsonschema", schemas::string().as_bytes())?;
    let mocap = w.add_schema("ilc.MocapFrame", "jsonschema", schemas::mocap_frame().as_bytes())?;
    Ok(Channels {
        reference: w.add_channel(pose, "/tool/reference", "json", &meta)?,
        desired: w.add_channel(pose, "/tool/desired", "json", &meta)?,
        measured: w.add_channel(pose, "/tool/measured", "json", &meta)?,
        tf: w.add_channel(tf, "/tool/tf", "json", &meta)?,
        commanded: w.add_channel(joints, "/joints/commanded", "json", &meta)?,
        measured_joints: w.add_channel(joints, "/joints/measured", "json", &meta)?,
        raw: w.add_channel(error, "/error/raw", "json", &meta)?,
        filtered: w.add_channel(error, "/error/filtered", "json", &meta)?,
        metrics: w.add_channel(metrics, "/trial/metrics", "json", &meta)?,
        log: w.add_channel(log, "/log", "json", &meta)?,
        links: w.add_channel(tfs, "/tf", "json", &meta)?,
        robot_description: w.add_channel(text, "/robot_description", "json", &meta)?,
        mocap: w.add_channel(mocap, MOCAP_TOPIC, "json", &meta)?,
    })
}

struct Out<W: Write + Seek> {
    w: mcap::Writer<W>,
    seq: u32,
}

impl<W: Write + Seek> Out<W> {
    fn put(&mut self, channel: u16, log_ns: u64, v: &Value) -> mcap::McapResult<()> {
        self.seq += 1;
        let header = MessageHeader {
            channel_id: channel,
            sequence: self.seq,
            log_time: log_ns,
            // When the console wrote it down.
            publish_time: crate::clock::unix_ns_now(),
        };
        self.w.write_to_known_channel(&header, v.to_string().as_bytes())
    }
}

fn close(mut out: Out<Durable>) -> mcap::McapResult<()> {
    out.w.finish()?;
    out.w.into_inner().flush()?;
    Ok(())
}

fn write_sample<W: Write + Seek>(
    out: &mut Out<W>,
    ch: &Channels,
    h: &RecordingHeader,
    s: &Sample,
) -> mcap::McapResult<()> {
    let names = &h.joint_names;
    let ns = s.unix_ns;
    if let Some(r) = h.reference.get(s.index) {
        out.put(ch.reference, ns, &frame(ns, r))?;
    }
    if let Some(d) = h.desired.get(s.index) {
        out.put(ch.desired, ns, &frame(ns, d))?;
    }
    out.put(ch.commanded, ns, &joints_json(ns, s.index, None, names, &s.commanded))?;
    // The state's arrival on the console's clock: the timeline the mocap
    // frames' capture times are on.
    out.put(
        ch.measured_joints,
        ns,
        &joints_json(ns, s.index, Some(s.time_s), names, &s.measured),
    )?;
    if let Some(robot) = &h.robot {
        out.put(ch.links, ns, &link_transforms(&robot.tree, ns, &s.measured))?;
    }
    for f in &s.frames {
        // The capture instant on the trial's Unix timeline.
        let capture_ns = (ns as f64 - (s.time_s - f.capture_time_s) * 1e9).max(0.0) as u64;
        out.put(
            ch.mocap,
            capture_ns,
            &json!({"timestamp": stamp(capture_ns), "sample": s.index, "capture_time_s": f.capture_time_s, "received_time_s": s.time_s, "tracked": f.pose.is_some(), "pose": f.pose.as_ref().map(pose_json)}),
        )?;
    }
    Ok(())
}

/// The raw mocap frames of a trial, as they arrived.
pub const MOCAP_TOPIC: &str = "/mocap/raw";

fn record(
    path: &Path,
    h: &RecordingHeader,
    open: OpenRecording,
    handoff: &Handoff,
    rx: Receiver<Box<RecordingTail>>,
) -> mcap::McapResult<()> {
    let file = Durable(BufWriter::new(open(path)?));
    let w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("")
        .library("ilc-console")
        .create(file)?;
    let mut out = Out { w, seq: 0 };
    let ch = add_channels(&mut out.w)?;
    out.w.write_metadata(&mcap::records::Metadata {
        name: "trial".into(),
        metadata: h.metadata.clone(),
    })?;
    out.w.write_metadata(&mcap::records::Metadata {
        name: "settings".into(),
        metadata: h.settings.clone(),
    })?;
    if let Some(robot) = &h.robot {
        write_robot(&mut out, &ch, robot)?;
    }
    out.w.flush()?;
    let mut last_flush = Instant::now();
    let mut dirty = false;
    let take = || std::mem::take(&mut *handoff.shared.lock().unwrap_or_else(|e| e.into_inner()));
    loop {
        let end = rx.recv_timeout(DRAIN);
        for sample in take() {
            write_sample(&mut out, &ch, h, &sample)?;
            dirty = true;
        }
        match end {
            Ok(tail) => {
                write_tail(&mut out, &ch, h, &tail)?;
                return close(out);
            }
            Err(RecvTimeoutError::Timeout) => {}
            // Abandoned (the console is going away): close what was written.
            Err(RecvTimeoutError::Disconnected) => return close(out),
        }
        if last_flush.elapsed() >= FLUSH_INTERVAL {
            if dirty {
                out.w.flush()?;
                dirty = false;
            }
            last_flush = Instant::now();
        }
    }
}

/// The URDF three ways, since Foxglove's panels and other readers look in
/// different places: as loaded in an attachment and a metadata record, and
/// with stick-figure visuals for links that have none on `/robot_description`
/// (what the bundle's layout draws).
fn write_robot<W: Write + Seek>(out: &mut Out<W>, ch: &Channels, robot: &RecordedRobot) -> mcap::McapResult<()> {
    let now = crate::clock::unix_ns_now();
    out.w.attach(&mcap::Attachment {
        log_time: now,
        create_time: now,
        name: "robot.urdf".into(),
        media_type: "application/xml".into(),
        data: std::borrow::Cow::Borrowed(robot.urdf.as_bytes()),
    })?;
    let mut description = BTreeMap::new();
    description.insert("urdf".to_string(), robot.urdf.to_string());
    description.insert("root_link".to_string(), robot.tree.root.clone());
    out.w.write_metadata(&mcap::records::Metadata {
        name: "robot_description".into(),
        metadata: description,
    })?;
    out.put(ch.robot_description, now, &json!({ "data": &*robot.display_urdf }))
}

fn write_tail<W: Write + Seek>(
    out: &mut Out<W>,
    ch: &Channels,
    h: &RecordingHeader,
    t: &RecordingTail,
) -> mcap::McapResult<()> {
    for (j, &ns) in t.times_unix_ns.iter().enumerate() {
        let gap = t.gap.as_ref().and_then(|g| g.get(j).copied()).unwrap_or(true);
        if let Some(m) = t.measured.as_ref().and_then(|m| m.get(j))
            && !gap
        {
            out.put(ch.measured, ns, &frame(ns, m))?;
            let p = pose_json(m);
            out.put(
                ch.tf,
                ns,
                &json!({"timestamp": stamp(ns), "parent_frame_id": "base", "child_frame_id": "tool_measured", "translation": p["position"], "rotation": p["orientation"]}),
            )?;
        }
        if let Some(e) = t.errors.as_ref().and_then(|e| e.get(j)) {
            out.put(ch.raw, ns, &error_json(ns, j, e, gap))?;
        }
        if let Some(e) = t.filtered_errors.as_ref().and_then(|e| e.get(j)) {
            out.put(ch.filtered, ns, &error_json(ns, j, e, gap))?;
        }
    }
    for l in &t.logs {
        out.put(
            ch.log,
            l.unix_ns,
            &json!({"timestamp": stamp(l.unix_ns), "level": l.level as u8, "message": l.message, "name": l.name, "file": "", "line": 0}),
        )?;
    }
    let end = t
        .times_unix_ns
        .last()
        .copied()
        .unwrap_or_else(crate::clock::unix_ns_now);
    out.put(
        ch.metrics,
        end,
        &json!({
            "session_id": h.session_id, "trial": h.trial, "outcome": t.outcome,
            "e_norm": t.metrics.map(|m| m.e_norm),
            "max_position_error_m": t.metrics.map(|m| m.max_position_error_m),
            "max_orientation_error_rad": t.metrics.map(|m| m.max_orientation_error_rad),
            "samples": t.times_unix_ns.len(),
        }),
    )
}
