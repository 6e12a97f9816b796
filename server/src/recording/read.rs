//! Reading a trial's MCAP back: what calibration and the floor measurement
//! take from recordings written by the console, by `learn --out`, or by a
//! real robot's session.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use ilc_core::kinematics::{Pose, pose_from_xyz_quat};
use serde_json::Value;

/// The largest recording read (bytes): a 10-minute trial at 120 Hz is
/// about 30 MB uncompressed, so this leaves room for long trials and
/// refuses files that are not trial recordings at all.
pub const MAX_RECORDING_BYTES: u64 = 512 * 1024 * 1024;
/// The most samples per trial read (one hour at 120 Hz).
pub const MAX_RECORDED_SAMPLES: usize = 432_000;

/// One recorded trial.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedTrial {
    pub path: PathBuf,
    /// The `trial` metadata record (session, trial, approver, plan, settings).
    pub metadata: BTreeMap<String, String>,
    pub joint_names: Vec<String>,
    /// Per sample: the joints the robot reported.
    pub measured_joints: Vec<Vec<f64>>,
    pub commanded_joints: Vec<Vec<f64>>,
    /// Per sample: the tool pose motion capture saw (`None` in a gap).
    pub tool: Vec<Option<Pose>>,
    /// `/trial/metrics`: outcome and e_norm, when the trial ended normally.
    pub outcome: Option<String>,
    pub e_norm: Option<f64>,
}

fn pose_of(v: &Value) -> Option<Pose> {
    let p = &v["pose"]["position"];
    let o = &v["pose"]["orientation"];
    let f = |x: &Value| x.as_f64();
    pose_from_xyz_quat(
        [f(&p["x"])?, f(&p["y"])?, f(&p["z"])?],
        [f(&o["x"])?, f(&o["y"])?, f(&o["z"])?, f(&o["w"])?],
    )
    .ok()
}

/// Why recordings could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: {bytes} bytes; recordings of at most {MAX_RECORDING_BYTES} bytes are read")]
    TooLarge { path: PathBuf, bytes: u64 },
    #[error("{path}: not an MCAP file: {source}")]
    NotMcap { path: PathBuf, source: mcap::McapError },
    #[error("{path}: sample {sample}; at most {MAX_RECORDED_SAMPLES} samples per trial are read")]
    TooManySamples { path: PathBuf, sample: usize },
    #[error("{0}: no such file or folder")]
    NotFound(PathBuf),
    #[error("more than {MAX_RECORDINGS} recordings named; pick fewer")]
    TooMany,
    #[error("no recordings (*.mcap) found in the paths given")]
    None,
}

/// Reads one trial recording. Only complete samples (both joint channels)
/// from the first on are kept, as the learner would have seen them.
pub fn read_trial(path: &Path) -> Result<RecordedTrial, ReadError> {
    let io = |source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    };
    let size = std::fs::metadata(path).map_err(io)?.len();
    if size > MAX_RECORDING_BYTES {
        return Err(ReadError::TooLarge {
            path: path.to_path_buf(),
            bytes: size,
        });
    }
    let bytes = std::fs::read(path).map_err(io)?;
    let not_mcap = |source| ReadError::NotMcap {
        path: path.to_path_buf(),
        source,
    };
    let stream = mcap::MessageStream::new(&bytes).map_err(not_mcap)?;
    let metadata = super::recovery::read_metadata(&bytes)
        .into_iter()
        .find(|m| m.name == "trial")
        .map(|m| m.metadata)
        .unwrap_or_default();
    let mut names: Vec<String> = Vec::new();
    let mut measured: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
    let mut commanded: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
    let mut sample_at: HashMap<u64, usize> = HashMap::new();
    let mut tool_at: HashMap<u64, Pose> = HashMap::new();
    let (mut outcome, mut e_norm) = (None, None);
    for message in stream {
        let m = message.map_err(not_mcap)?;
        let topic = m.channel.topic.as_str();
        let Ok(v) = serde_json::from_slice::<Value>(&m.data) else {
            continue;
        };
        match topic {
            "/joints/measured" | "/joints/commanded" => {
                let (Some(j), Some(positions)) = (v["sample"].as_u64(), v["positions"].as_array()) else {
                    continue;
                };
                let j = j as usize;
                if j >= MAX_RECORDED_SAMPLES {
                    return Err(ReadError::TooManySamples {
                        path: path.to_path_buf(),
                        sample: j,
                    });
                }
                if names.is_empty()
                    && let Some(n) = v["names"].as_array()
                {
                    names = n.iter().filter_map(|s| s.as_str().map(String::from)).collect();
                }
                let q: Vec<f64> = positions.iter().filter_map(Value::as_f64).collect();
                if topic == "/joints/measured" {
                    measured.insert(j, q);
                } else {
                    commanded.insert(j, q);
                }
            }
            // Errors carry the sample index of the pose written at the same stamp.
            "/error/raw" => {
                if let Some(j) = v["sample"].as_u64() {
                    sample_at.insert(m.log_time, j as usize);
                }
            }
            "/tool/measured" => {
                if let Some(p) = pose_of(&v) {
                    tool_at.insert(m.log_time, p);
                }
            }
            "/trial/metrics" => {
                outcome = v["outcome"].as_str().map(String::from);
                e_norm = v["e_norm"].as_f64();
            }
            _ => {}
        }
    }
    let mut measured_joints = Vec::new();
    let mut commanded_joints = Vec::new();
    for (j, q) in measured {
        let Some(c) = commanded.remove(&j) else { break };
        if j != measured_joints.len() || q.len() != names.len() || c.len() != names.len() {
            break;
        }
        measured_joints.push(q);
        commanded_joints.push(c);
    }
    let mut tool = vec![None; measured_joints.len()];
    for (ns, pose) in tool_at {
        if let Some(&j) = sample_at.get(&ns)
            && j < tool.len()
        {
            tool[j] = Some(pose);
        }
    }
    Ok(RecordedTrial {
        path: path.to_path_buf(),
        metadata,
        joint_names: names,
        measured_joints,
        commanded_joints,
        tool,
        outcome,
        e_norm,
    })
}

/// The most recordings one command reads.
pub const MAX_RECORDINGS: usize = 1000;

/// The trial recordings named: files as given, folders searched (not
/// recursively, plus their `trials/` folder) for `*.mcap`, in name order.
pub fn find_recordings(paths: &[PathBuf]) -> Result<Vec<PathBuf>, ReadError> {
    let mut found = Vec::new();
    for p in paths {
        if p.is_dir() {
            for dir in [p.clone(), p.join("trials")] {
                let Ok(entries) = std::fs::read_dir(&dir) else { continue };
                let mut files: Vec<PathBuf> = entries
                    .filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|f| f.extension().is_some_and(|x| x == "mcap"))
                    .collect();
                files.sort();
                found.extend(files);
            }
        } else if p.is_file() {
            found.push(p.clone());
        } else {
            return Err(ReadError::NotFound(p.clone()));
        }
        if found.len() > MAX_RECORDINGS {
            return Err(ReadError::TooMany);
        }
    }
    if found.is_empty() {
        return Err(ReadError::None);
    }
    Ok(found)
}
