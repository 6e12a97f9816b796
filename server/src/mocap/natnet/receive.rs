//! The data channel: frames and model definitions as they arrive, turned
//! into tool poses on the console's clock.

use std::net::UdpSocket;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use ilc_core::kinematics::{Pose, pose_from_xyz_quat};
use ilc_core::markers::fit_rigid;
use ilc_core::nalgebra::Vector3;

use ilc_formats::natnet::{
    Frame, NAT_FRAMEOFDATA, NAT_MODELDEF, PARAMS_MODELS_CHANGED, Version, decode_frame, decode_model_definitions,
    message_id,
};

use super::commands::Requests;
use super::{Shared, Source};
use crate::mocap::source::MocapFrame;

pub(super) struct Converter {
    pub(super) source: Source,
    pub(super) body_from_tool: Pose,
    pub(super) base_from_world: Pose,
    pub(super) clock_hz: u64,
    pub(super) version: Version,
}

/// The world pose of rigid body `id` in frame `f`, if it is there, tracked and finite.
pub(super) fn rigid_body_pose(f: &Frame, id: i32) -> Option<Pose> {
    let rb = f.rigid_bodies.iter().find(|b| b.id == id)?;
    if !rb.tracking_valid {
        return None;
    }
    let p = rb.position.map(f64::from);
    let q = rb.orientation.map(f64::from);
    if !p.iter().chain(&q).all(|v| v.is_finite()) {
        return None;
    }
    let norm = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if norm.is_nan() || norm <= 0.5 {
        return None;
    }
    pose_from_xyz_quat(p, [q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm]).ok()
}

impl Converter {
    pub(super) fn pose(&self, f: &Frame) -> Option<Pose> {
        let world_from_body = match &self.source {
            Source::RigidBody(id) => rigid_body_pose(f, *id)?,
            Source::Named { id, .. } => rigid_body_pose(f, (*id)?)?,
            Source::Markers { ids, body } => {
                let measured: Option<Vec<Vector3<f64>>> = ids
                    .iter()
                    .map(|id| {
                        f.labeled_markers
                            .iter()
                            .find(|m| m.id == *id && !m.occluded)
                            .map(|m| Vector3::from(m.position.map(f64::from)))
                            // A NaN marker is no marker: the frame is invalid.
                            .filter(|v| v.iter().all(|c| c.is_finite()))
                    })
                    .collect();
                fit_rigid(body, &measured?).ok()?.world_from_body
            }
        };
        let pose = self.base_from_world * world_from_body * self.body_from_tool;
        let finite = pose
            .translation
            .vector
            .iter()
            .chain(pose.rotation.coords.iter())
            .all(|v| v.is_finite());
        finite.then_some(pose)
    }

    pub(super) fn latency_s(&self, f: &Frame) -> f64 {
        if self.clock_hz == 0 || f.transmit < f.camera_mid_exposure {
            return 0.0;
        }
        (f.transmit - f.camera_mid_exposure) as f64 / self.clock_hz as f64
    }
}

pub(super) fn receive(
    socket: UdpSocket,
    server: std::net::IpAddr,
    mut requests: Requests,
    mut convert: Converter,
    shared: Arc<Mutex<Shared>>,
    stop: Arc<AtomicBool>,
) {
    let mut buf = vec![0u8; 65536];
    let mut foreign = 0u64;
    while !stop.load(Ordering::Relaxed) {
        if requests.replies_apart {
            while let Ok((n, from)) = requests.socket.recv_from(&mut buf) {
                if from.ip() != server {
                    shared.lock().expect("natnet lock").counters.foreign += 1;
                    continue;
                }
                if message_id(&buf[..n]) == Some(NAT_MODELDEF) {
                    model_definitions(&buf[..n], &mut convert, &shared);
                }
            }
        }
        let Ok((n, from)) = socket.recv_from(&mut buf) else {
            continue;
        };
        let arrival = Instant::now();
        // Frames only from the server the config names: a forged frame would
        // move the measured tool, and so the learned command. Junk is
        // counted without the lock the control thread reads frames under.
        if from.ip() != server {
            foreign += 1;
            if foreign >= 1024 {
                shared.lock().expect("natnet lock").counters.foreign += std::mem::take(&mut foreign);
            }
            continue;
        }
        match message_id(&buf[..n]) {
            Some(NAT_FRAMEOFDATA) => {}
            Some(NAT_MODELDEF) => {
                model_definitions(&buf[..n], &mut convert, &shared);
                continue;
            }
            _ => continue,
        }
        let mut s = shared.lock().expect("natnet lock");
        s.counters.foreign += std::mem::take(&mut foreign);
        match decode_frame(&buf[..n], convert.version) {
            Ok(f) => {
                if f.params & PARAMS_MODELS_CHANGED != 0 && matches!(convert.source, Source::Named { .. }) {
                    requests.model_definitions();
                }
                let latency_s = convert.latency_s(&f);
                let capture_time_s = crate::clock::seconds_at(arrival) - latency_s;
                // Between trials nobody polls: keep the last few seconds only.
                if s.frames.len() > 8192 {
                    s.frames.drain(..4096);
                }
                let pose = convert.pose(&f);
                if pose.is_some() {
                    s.untracked_since = None;
                } else {
                    s.untracked += 1;
                    s.untracked_since.get_or_insert(arrival);
                }
                s.frames.push(MocapFrame { capture_time_s, pose });
                s.counters.frames += 1;
                s.counters.missing_end_tag += u64::from(f.tolerated.missing_end_tag);
                s.counters.longer_records += u64::from(f.tolerated.longer_records);
                s.last_arrival = Some(arrival);
                s.latency_s = Some(latency_s);
                s.recent.push_back(arrival);
                while s
                    .recent
                    .front()
                    .is_some_and(|t| arrival.duration_since(*t) > Duration::from_secs(1))
                {
                    s.recent.pop_front();
                }
            }
            Err(e) => {
                s.counters.malformed += 1;
                s.counters.last_error = Some(e.to_string());
                s.last_malformed = Some(arrival);
            }
        }
    }
}

/// New model definitions: the named rigid body's id follows them.
pub(super) fn model_definitions(datagram: &[u8], convert: &mut Converter, shared: &Mutex<Shared>) {
    let mut s = shared.lock().expect("natnet lock");
    match decode_model_definitions(datagram, convert.version) {
        Ok(defs) => {
            s.counters.model_definitions += 1;
            if let Source::Named { name, id } = &mut convert.source {
                let now = defs.rigid_body_id(name);
                if now != *id {
                    match now {
                        Some(n) => tracing::info!(rigid_body = %name, id = n, "the rigid body's streaming id changed"),
                        None => tracing::warn!(rigid_body = %name, "the rigid body is no longer in Motive's models"),
                    }
                }
                *id = now;
            }
        }
        Err(e) => {
            s.counters.malformed += 1;
            s.counters.last_error = Some(format!("model definitions: {e}"));
        }
    }
}
