//! The frame of mocap data (`NAT_FRAMEOFDATA`): rigid bodies and labeled
//! markers, decoded at the layout of each NatNet version, and encoded for
//! the simulated server.

use super::reader::{Reader, put_f32, put_i32};
use super::{NAT_FRAMEOFDATA, PacketError, Version};

#[derive(Debug, Clone, PartialEq)]
pub struct RigidBody {
    pub id: i32,
    pub position: [f32; 3],
    /// (qx, qy, qz, qw)
    pub orientation: [f32; 4],
    pub mean_error: f32,
    /// Params bit 0: tracked in this frame.
    pub tracking_valid: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub struct LabeledMarker {
    /// Asset id in the high 16 bits, member id in the low 16 (or point-cloud id).
    pub id: i32,
    pub position: [f32; 3],
    pub size: f32,
    /// Params bit 0: occluded in this frame.
    pub occluded: bool,
    pub residual: f32,
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct Frame {
    pub frame_number: i32,
    pub rigid_bodies: Vec<RigidBody>,
    pub labeled_markers: Vec<LabeledMarker>,
    pub timestamp_s: f64,
    /// High-resolution clock ticks (see the server's clock frequency).
    pub camera_mid_exposure: u64,
    pub camera_data_received: u64,
    pub transmit: u64,
    pub params: u16,
    /// Departures from the published layout that were accepted.
    pub tolerated: Tolerated,
}

/// What the decoder accepted although the layout says otherwise, as
/// OptiTrack's own clients do, so that a Motive build that differs a little
/// still streams. The client counts each case.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Tolerated {
    /// The frame ended without its end-of-data tag.
    pub missing_end_tag: bool,
    /// A sized section (4.1+) declared records longer than the layout's
    /// (fields added by a newer Motive): each was read at the declared
    /// stride, its known fields first.
    pub longer_records: bool,
}

fn rigid_body(r: &mut Reader<'_>) -> Result<RigidBody, PacketError> {
    let id = r.i32()?;
    let position = [r.f32()?, r.f32()?, r.f32()?];
    let orientation = [r.f32()?, r.f32()?, r.f32()?, r.f32()?];
    let mean_error = r.f32()?;
    let params = r.u16()?;
    Ok(RigidBody {
        id,
        position,
        orientation,
        mean_error,
        tracking_valid: params & 1 != 0,
    })
}

const RIGID_BODY_BYTES: usize = 4 + 28 + 4 + 2;
const LABELED_MARKER_BYTES: usize = 4 + 12 + 4 + 2 + 4;

fn channels(r: &mut Reader<'_>) -> Result<(), PacketError> {
    let _id = r.i32()?;
    let n_channels = r.count(4)?;
    for _ in 0..n_channels {
        let n_frames = r.count(4)?;
        r.take(4 * n_frames)?;
    }
    Ok(())
}

/// Decodes a whole datagram holding a frame of data.
pub fn decode_frame(datagram: &[u8], v: Version) -> Result<Frame, PacketError> {
    if v < Version(3, 0) {
        return Err(PacketError::UnsupportedVersion(v.0, v.1));
    }
    let mut r = Reader::new(datagram);
    let id = r.u16()?;
    let declared = r.u16()? as usize;
    if id != NAT_FRAMEOFDATA {
        return Err(PacketError::UnexpectedMessage(id));
    }
    if declared != datagram.len() - 4 {
        return Err(PacketError::LengthMismatch {
            declared,
            actual: datagram.len() - 4,
        });
    }
    let mut f = Frame {
        frame_number: r.i32()?,
        ..Frame::default()
    };

    // Marker sets: name, then markers.
    let n = r.count(5)?;
    let size = r.section_size(v)?;
    if !r.skip_sized(size)? {
        for _ in 0..n {
            r.cstr()?;
            let m = r.count(12)?;
            r.take(12 * m)?;
        }
    }
    // Legacy unlabeled markers.
    let n = r.count(12)?;
    let size = r.section_size(v)?;
    if !r.skip_sized(size)? {
        r.take(12 * n)?;
    }
    // Rigid bodies: always parsed, and checked against the declared size.
    let n = r.count(RIGID_BODY_BYTES)?;
    let size = r.section_size(v)?;
    let stride = record_stride(size, n, RIGID_BODY_BYTES, &mut f.tolerated)?;
    for _ in 0..n {
        let start = r.at;
        f.rigid_bodies.push(rigid_body(&mut r)?);
        r.take(stride - (r.at - start))?;
    }
    // Skeletons.
    let n = r.count(8)?;
    let size = r.section_size(v)?;
    if !r.skip_sized(size)? {
        for _ in 0..n {
            let _id = r.i32()?;
            let m = r.count(RIGID_BODY_BYTES)?;
            for _ in 0..m {
                rigid_body(&mut r)?;
            }
        }
    }
    // Assets (4.1+), always sized.
    if v.has_sizes() {
        let _n = r.count(0)?;
        let size = r.section_size(v)?;
        r.skip_sized(size)?;
    }
    // Labeled markers.
    let n = r.count(LABELED_MARKER_BYTES)?;
    let size = r.section_size(v)?;
    let stride = record_stride(size, n, LABELED_MARKER_BYTES, &mut f.tolerated)?;
    for _ in 0..n {
        let start = r.at;
        let id = r.i32()?;
        let position = [r.f32()?, r.f32()?, r.f32()?];
        let size = r.f32()?;
        let params = r.u16()?;
        let residual = r.f32()?;
        f.labeled_markers.push(LabeledMarker {
            id,
            position,
            size,
            occluded: params & 1 != 0,
            residual,
        });
        r.take(stride - (r.at - start))?;
    }
    // Force plates and devices share a layout.
    for _ in 0..2 {
        let n = r.count(8)?;
        let size = r.section_size(v)?;
        if !r.skip_sized(size)? {
            for _ in 0..n {
                channels(&mut r)?;
            }
        }
    }
    // Suffix.
    let _timecode = r.u32()?;
    let _subframe = r.u32()?;
    f.timestamp_s = r.f64()?;
    f.camera_mid_exposure = r.u64()?;
    f.camera_data_received = r.u64()?;
    f.transmit = r.u64()?;
    if v.has_sizes() {
        let _precision_s = r.u32()?;
        let _precision_frac = r.u32()?;
    }
    f.params = r.u16()?;
    if r.at == r.b.len() {
        f.tolerated.missing_end_tag = true;
    } else {
        let _eod = r.i32()?;
    }
    Ok(f)
}

/// The bytes per record of a section: the layout's, or (4.1+) the declared
/// size divided evenly among the records when that is longer. A declared
/// size shorter than the layout, or one that does not divide, is an error:
/// the fields needed are not intact.
fn record_stride(
    size: Option<usize>,
    n: usize,
    layout: usize,
    tolerated: &mut Tolerated,
) -> Result<usize, PacketError> {
    let Some(declared) = size else {
        return Ok(layout);
    };
    if n == 0 || declared == n * layout {
        return if declared == 0 || n > 0 {
            Ok(layout)
        } else {
            Err(PacketError::SectionSize { declared, actual: 0 })
        };
    }
    if declared % n == 0 && declared / n > layout {
        tolerated.longer_records = true;
        Ok(declared / n)
    } else {
        Err(PacketError::SectionSize {
            declared,
            actual: n * layout,
        })
    }
}

/// Encodes a frame as Motive streams it (empty marker sets, skeletons,
/// assets, force plates and devices).
pub fn encode_frame(f: &Frame, v: Version) -> Vec<u8> {
    let mut o = vec![0u8; 4];
    put_i32(&mut o, f.frame_number);
    let empty = |o: &mut Vec<u8>| {
        put_i32(o, 0);
        if v.has_sizes() {
            put_i32(o, 0);
        }
    };
    empty(&mut o); // marker sets
    empty(&mut o); // legacy markers
    let mut rb = Vec::new();
    for b in &f.rigid_bodies {
        put_i32(&mut rb, b.id);
        for x in b.position.iter().chain(&b.orientation) {
            put_f32(&mut rb, *x);
        }
        put_f32(&mut rb, b.mean_error);
        rb.extend_from_slice(&u16::from(b.tracking_valid).to_le_bytes());
    }
    put_i32(&mut o, f.rigid_bodies.len() as i32);
    if v.has_sizes() {
        put_i32(&mut o, rb.len() as i32);
    }
    o.extend_from_slice(&rb);
    empty(&mut o); // skeletons
    if v.has_sizes() {
        empty(&mut o); // assets
    }
    let mut lm = Vec::new();
    for m in &f.labeled_markers {
        put_i32(&mut lm, m.id);
        for x in &m.position {
            put_f32(&mut lm, *x);
        }
        put_f32(&mut lm, m.size);
        lm.extend_from_slice(&u16::from(m.occluded).to_le_bytes());
        put_f32(&mut lm, m.residual);
    }
    put_i32(&mut o, f.labeled_markers.len() as i32);
    if v.has_sizes() {
        put_i32(&mut o, lm.len() as i32);
    }
    o.extend_from_slice(&lm);
    empty(&mut o); // force plates
    empty(&mut o); // devices
    o.extend_from_slice(&0u32.to_le_bytes());
    o.extend_from_slice(&0u32.to_le_bytes());
    o.extend_from_slice(&f.timestamp_s.to_le_bytes());
    o.extend_from_slice(&f.camera_mid_exposure.to_le_bytes());
    o.extend_from_slice(&f.camera_data_received.to_le_bytes());
    o.extend_from_slice(&f.transmit.to_le_bytes());
    if v.has_sizes() {
        o.extend_from_slice(&0u32.to_le_bytes());
        o.extend_from_slice(&0u32.to_le_bytes());
    }
    o.extend_from_slice(&f.params.to_le_bytes());
    put_i32(&mut o, 0);
    let n = (o.len() - 4) as u16;
    o[0..2].copy_from_slice(&NAT_FRAMEOFDATA.to_le_bytes());
    o[2..4].copy_from_slice(&n.to_le_bytes());
    o
}
