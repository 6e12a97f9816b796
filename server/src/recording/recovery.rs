//! Crash recovery: a recording a crash left without its summary is read
//! back up to its torn end and rewritten whole (same channels, schemas,
//! metadata and attachments) through a temporary file and an atomic rename.
//! What it held comes back for the interrupted trial: the samples with
//! both halves, their times, and the raw mocap frames.

use std::collections::BTreeMap;
use std::io::{BufWriter, Write};
use std::path::Path;

use ilc_core::kinematics::Pose;
use serde_json::Value;

use super::RecordingError;
use super::live::MOCAP_TOPIC;

/// What [`recover`] found in an unfinished recording.
#[derive(Debug, Clone, PartialEq)]
pub struct Recovered {
    pub messages: usize,
    /// Per trial sample, in order: (log time ns, commanded, measured joints).
    pub samples: Vec<(u64, Vec<f64>, Vec<f64>)>,
    /// Each recovered sample's time (s) from the first one: the state's
    /// arrival on the console's clock where the recording has it, else the
    /// sample's nominal instant.
    pub times_s: Vec<f64>,
    /// The raw mocap frames kept, in capture order: (capture time on the
    /// same timeline as `times_s`, the tool pose or `None` when untracked).
    pub mocap_frames: Vec<(f64, Option<Pose>)>,
    /// The file already had its summary; nothing was rewritten.
    pub was_complete: bool,
}

/// A pose as [`pose_json`] writes it; `None` for null or anything non-finite.
fn read_pose(v: &Value) -> Option<Pose> {
    let n = |x: &Value| x.as_f64().filter(|x| x.is_finite());
    let (p, q) = (&v["position"], &v["orientation"]);
    let t = ilc_core::nalgebra::Translation3::new(n(&p["x"])?, n(&p["y"])?, n(&p["z"])?);
    let r = ilc_core::nalgebra::Quaternion::new(n(&q["w"])?, n(&q["x"])?, n(&q["y"])?, n(&q["z"])?);
    Some(Pose::from_parts(
        t,
        ilc_core::nalgebra::UnitQuaternion::from_quaternion(r),
    ))
}

/// Reads back every message of a recording that a crash left without a
/// summary, and rewrites it as a complete file (same channels, schemas and
/// metadata) through a temporary file and an atomic rename.
pub fn recover(path: &Path) -> Result<Recovered, RecordingError> {
    let bytes = std::fs::read(path).map_err(|e| RecordingError::io(path, e))?;
    let complete = mcap::Summary::read(&bytes).ok().flatten().is_some();
    let options = mcap::read::Options::IgnoreEndMagic.into();
    let stream = mcap::MessageStream::new_with_options(&bytes, options).map_err(|e| RecordingError::mcap(path, e))?;
    let mut messages = Vec::new();
    for m in stream {
        match m {
            Ok(m) => messages.push(m),
            // The torn end of the file: everything before it is kept.
            Err(_) => break,
        }
    }
    let metadata = read_metadata(&bytes);
    let mut commanded = BTreeMap::new();
    let mut measured = BTreeMap::new();
    let mut mocap_frames = Vec::new();
    for m in &messages {
        let topic = m.channel.topic.as_str();
        if topic == MOCAP_TOPIC {
            if let Ok(v) = serde_json::from_slice::<Value>(&m.data) {
                mocap_frames.push((m.log_time, v["capture_time_s"].as_f64(), read_pose(&v["pose"])));
            }
            continue;
        }
        if topic != "/joints/commanded" && topic != "/joints/measured" {
            continue;
        }
        let Ok(v) = serde_json::from_slice::<Value>(&m.data) else {
            continue;
        };
        let (Some(index), Some(positions)) = (v["sample"].as_u64(), v["positions"].as_array()) else {
            continue;
        };
        let q: Vec<f64> = positions.iter().filter_map(Value::as_f64).collect();
        if topic == "/joints/commanded" {
            commanded.insert(index as usize, (m.log_time, q));
        } else {
            measured.insert(index as usize, (v["time_s"].as_f64(), q));
        }
    }
    // Only samples with both halves, contiguous from 0: what the learner could replay.
    let mut samples = Vec::new();
    let mut clock_s = Vec::new();
    for (i, (ns, c)) in &commanded {
        if *i != samples.len() {
            break;
        }
        let Some((t, m)) = measured.get(i) else { break };
        samples.push((*ns, c.clone(), m.clone()));
        clock_s.push(*t);
    }
    // The console's clock where every sample and frame has it (recordings
    // since it was written), else the nominal instants.
    let on_clock = clock_s.iter().all(Option::is_some) && mocap_frames.iter().all(|f| f.1.is_some());
    let (times_s, frames) = match (on_clock, clock_s.first().copied().flatten(), samples.first()) {
        (true, Some(t0), _) => (
            clock_s.iter().map(|t| t.unwrap_or(t0) - t0).collect(),
            mocap_frames
                .iter()
                .map(|f| (f.1.unwrap_or(t0) - t0, f.2))
                .collect::<Vec<_>>(),
        ),
        (_, _, first) => {
            let ns0 = first.map_or(0, |s| s.0) as f64;
            (
                samples.iter().map(|s| (s.0 as f64 - ns0) / 1e9).collect(),
                mocap_frames.iter().map(|f| ((f.0 as f64 - ns0) / 1e9, f.2)).collect(),
            )
        }
    };
    let mut mocap_frames: Vec<(f64, Option<Pose>)> = frames;
    mocap_frames.sort_by(|a, b| a.0.total_cmp(&b.0));
    let found = Recovered {
        messages: messages.len(),
        samples,
        times_s,
        mocap_frames,
        was_complete: complete,
    };
    if complete {
        return Ok(found);
    }
    let tmp = path.with_extension("mcap.recovering");
    {
        let file = BufWriter::new(std::fs::File::create(&tmp).map_err(|e| RecordingError::io(&tmp, e))?);
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("")
            .library("ilc-console (recovered)")
            .create(file)
            .map_err(|e| RecordingError::mcap(&tmp, e))?;
        for md in metadata {
            w.write_metadata(&md).map_err(|e| RecordingError::mcap(&tmp, e))?;
        }
        for a in read_attachments(&bytes) {
            w.attach(&a).map_err(|e| RecordingError::mcap(&tmp, e))?;
        }
        let mut recovered = BTreeMap::new();
        recovered.insert("recovered".to_string(), "true".to_string());
        recovered.insert("messages".to_string(), messages.len().to_string());
        w.write_metadata(&mcap::records::Metadata {
            name: "recovery".into(),
            metadata: recovered,
        })
        .map_err(|e| RecordingError::mcap(&tmp, e))?;
        for m in &messages {
            w.write(m).map_err(|e| RecordingError::mcap(&tmp, e))?;
        }
        w.finish().map_err(|e| RecordingError::mcap(&tmp, e))?;
        let mut file = w.into_inner();
        file.flush().map_err(|e| RecordingError::io(&tmp, e))?;
        file.get_ref().sync_all().map_err(|e| RecordingError::io(&tmp, e))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| RecordingError::io(path, e))?;
    Ok(found)
}

/// Walks a (possibly torn) file's records in order, up to the tear.
fn each_record(bytes: &[u8], mut f: impl FnMut(mcap::records::Record<'_>)) {
    let Ok(reader) = mcap::read::LinearReader::new_with_options(bytes, mcap::read::Options::IgnoreEndMagic.into())
    else {
        return;
    };
    for record in reader {
        match record {
            Ok(r) => f(r),
            Err(_) => break,
        }
    }
}

/// Attachments (the URDF) of a (possibly torn) file.
fn read_attachments(bytes: &[u8]) -> Vec<mcap::Attachment<'static>> {
    let mut out = Vec::new();
    each_record(bytes, |r| {
        if let mcap::records::Record::Attachment { header, data, .. } = r {
            out.push(mcap::Attachment {
                log_time: header.log_time,
                create_time: header.create_time,
                name: header.name,
                media_type: header.media_type,
                data: std::borrow::Cow::Owned(data.into_owned()),
            });
        }
    });
    out
}

/// Metadata records of a (possibly torn) file.
pub(super) fn read_metadata(bytes: &[u8]) -> Vec<mcap::records::Metadata> {
    let mut out = Vec::new();
    each_record(bytes, |r| {
        if let mcap::records::Record::Metadata(m) = r {
            out.push(m);
        }
    });
    out
}
