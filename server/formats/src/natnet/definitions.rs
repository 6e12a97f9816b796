//! NAT_MODELDEF: the model definitions a server sends on NAT_REQUEST_MODELDEF,
//! through which a client finds a rigid body by its name in Motive. Decoded
//! in the 3.x and 4.0/4.1 layouts of the SDK's Python client (4.x adds the
//! markers' names to a rigid body's description). A data set of a type the
//! decoder does not know (assets, type 6) ends decoding, as in the SDK: what
//! came before it is kept and `stopped_at_type` says so.

use super::reader::{Reader, put_f32, put_i32};
use super::{NAT_MODELDEF, PacketError, Version};

#[derive(Debug, Clone, PartialEq, Default)]
pub struct ModelDefinitions {
    pub marker_sets: Vec<MarkerSetDescription>,
    /// Rigid bodies, with those that are bones of skeletons.
    pub rigid_bodies: Vec<RigidBodyDescription>,
    /// The data-set type at which decoding stopped, if it did.
    pub stopped_at_type: Option<i32>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct MarkerSetDescription {
    pub name: String,
    pub markers: Vec<String>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct RigidBodyDescription {
    pub name: String,
    pub id: i32,
    pub parent_id: i32,
    /// Offset from the parent (m).
    pub offset: [f32; 3],
    pub markers: Vec<RigidBodyMarker>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct RigidBodyMarker {
    /// Position in the rigid body's frame (m).
    pub offset: [f32; 3],
    /// Active-marker label (0 for passive markers).
    pub label: i32,
    /// 4.0+; empty before.
    pub name: String,
}

impl ModelDefinitions {
    /// The id of the rigid body called `name`.
    pub fn rigid_body_id(&self, name: &str) -> Option<i32> {
        self.rigid_bodies.iter().find(|b| b.name == name).map(|b| b.id)
    }
}

const MARKER_SET: i32 = 0;
const RIGID_BODY: i32 = 1;
const SKELETON: i32 = 2;
const FORCE_PLATE: i32 = 3;
const DEVICE: i32 = 4;
const CAMERA: i32 = 5;

fn vec3(r: &mut Reader<'_>) -> Result<[f32; 3], PacketError> {
    Ok([r.f32()?, r.f32()?, r.f32()?])
}

fn rigid_body(r: &mut Reader<'_>, v: Version) -> Result<RigidBodyDescription, PacketError> {
    let name = r.cstr()?;
    let id = r.i32()?;
    let parent_id = r.i32()?;
    let offset = vec3(r)?;
    // 3.0+: marker offsets, then their labels, then (4.0+) their names.
    let n = r.count(16)?;
    let mut markers = Vec::with_capacity(n);
    for _ in 0..n {
        markers.push(RigidBodyMarker {
            offset: vec3(r)?,
            label: 0,
            name: String::new(),
        });
    }
    for m in &mut markers {
        m.label = r.i32()?;
    }
    if v >= Version(4, 0) {
        for m in &mut markers {
            m.name = r.cstr()?;
        }
    }
    Ok(RigidBodyDescription {
        name,
        id,
        parent_id,
        offset,
        markers,
    })
}

fn names(r: &mut Reader<'_>) -> Result<Vec<String>, PacketError> {
    let n = r.count(1)?;
    (0..n).map(|_| r.cstr()).collect()
}

/// Decodes a NAT_MODELDEF datagram in stream version `v`.
pub fn decode_model_definitions(datagram: &[u8], v: Version) -> Result<ModelDefinitions, PacketError> {
    if v < Version(3, 0) {
        return Err(PacketError::UnsupportedVersion(v.0, v.1));
    }
    let mut r = Reader::new(datagram);
    let id = r.u16()?;
    if id != NAT_MODELDEF {
        return Err(PacketError::UnexpectedMessage(id));
    }
    // The 16-bit size wraps for large scenes; the SDK ignores it, and so do we.
    let _size = r.u16()?;
    let mut out = ModelDefinitions::default();
    let n = r.count(4)?;
    for _ in 0..n {
        let kind = r.i32()?;
        match kind {
            MARKER_SET => {
                let name = r.cstr()?;
                let markers = names(&mut r)?;
                out.marker_sets.push(MarkerSetDescription { name, markers });
            }
            RIGID_BODY => out.rigid_bodies.push(rigid_body(&mut r, v)?),
            SKELETON => {
                let _name = r.cstr()?;
                let _id = r.i32()?;
                let bones = r.count(21)?;
                for _ in 0..bones {
                    out.rigid_bodies.push(rigid_body(&mut r, v)?);
                }
            }
            FORCE_PLATE => {
                let _id = r.i32()?;
                let _serial = r.cstr()?;
                // Width, length, origin, 12×12 calibration, 4 corners, plate and channel types.
                r.take(4 * (2 + 3 + 144 + 12 + 2))?;
                names(&mut r)?;
            }
            DEVICE => {
                let _id = r.i32()?;
                let _name = r.cstr()?;
                let _serial = r.cstr()?;
                r.take(8)?; // device and channel-data types
                names(&mut r)?;
            }
            CAMERA => {
                let _name = r.cstr()?;
                r.take(12 + 16)?; // position, orientation
            }
            other => {
                out.stopped_at_type = Some(other);
                break;
            }
        }
    }
    Ok(out)
}

fn put_cstr(o: &mut Vec<u8>, s: &str) {
    o.extend_from_slice(s.as_bytes());
    o.push(0);
}

/// Encodes model definitions as a server sends them: each marker set, then
/// each rigid body (bones of skeletons are not encoded).
pub fn encode_model_definitions(defs: &ModelDefinitions, v: Version) -> Vec<u8> {
    let mut o = vec![0u8; 4];
    put_i32(&mut o, (defs.marker_sets.len() + defs.rigid_bodies.len()) as i32);
    for m in &defs.marker_sets {
        put_i32(&mut o, MARKER_SET);
        put_cstr(&mut o, &m.name);
        put_i32(&mut o, m.markers.len() as i32);
        for name in &m.markers {
            put_cstr(&mut o, name);
        }
    }
    for b in &defs.rigid_bodies {
        put_i32(&mut o, RIGID_BODY);
        put_cstr(&mut o, &b.name);
        put_i32(&mut o, b.id);
        put_i32(&mut o, b.parent_id);
        for x in b.offset {
            put_f32(&mut o, x);
        }
        put_i32(&mut o, b.markers.len() as i32);
        for m in &b.markers {
            for x in m.offset {
                put_f32(&mut o, x);
            }
        }
        for m in &b.markers {
            put_i32(&mut o, m.label);
        }
        if v >= Version(4, 0) {
            for m in &b.markers {
                put_cstr(&mut o, &m.name);
            }
        }
    }
    let n = (o.len() - 4).min(usize::from(u16::MAX)) as u16;
    o[0..2].copy_from_slice(&NAT_MODELDEF.to_le_bytes());
    o[2..4].copy_from_slice(&n.to_le_bytes());
    o
}
