//! Bounds-checked little-endian reading, and the writers' helpers.

use super::{PacketError, Version};

pub(super) struct Reader<'a> {
    pub(super) b: &'a [u8],
    pub(super) at: usize,
}

impl<'a> Reader<'a> {
    pub(super) fn new(b: &'a [u8]) -> Reader<'a> {
        Reader { b, at: 0 }
    }
}

impl<'a> Reader<'a> {
    pub(super) fn take(&mut self, n: usize) -> Result<&'a [u8], PacketError> {
        if self.b.len() - self.at < n {
            return Err(PacketError::Truncated {
                at: self.at,
                needed: n,
                len: self.b.len(),
            });
        }
        let s = &self.b[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }
    pub(super) fn i32(&mut self) -> Result<i32, PacketError> {
        Ok(i32::from_le_bytes(self.take(4)?.try_into().expect("4")))
    }
    pub(super) fn u32(&mut self) -> Result<u32, PacketError> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().expect("4")))
    }
    pub(super) fn u16(&mut self) -> Result<u16, PacketError> {
        Ok(u16::from_le_bytes(self.take(2)?.try_into().expect("2")))
    }
    pub(super) fn u64(&mut self) -> Result<u64, PacketError> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().expect("8")))
    }
    pub(super) fn f32(&mut self) -> Result<f32, PacketError> {
        Ok(f32::from_le_bytes(self.take(4)?.try_into().expect("4")))
    }
    pub(super) fn f64(&mut self) -> Result<f64, PacketError> {
        Ok(f64::from_le_bytes(self.take(8)?.try_into().expect("8")))
    }
    /// A count of records of at least `min_record` bytes: refuses counts the
    /// remaining bytes cannot hold, before anything is allocated.
    pub(super) fn count(&mut self, min_record: usize) -> Result<usize, PacketError> {
        let at = self.at;
        let n = self.i32()?;
        let n = usize::try_from(n).map_err(|_| PacketError::Truncated {
            at,
            needed: usize::MAX,
            len: self.b.len(),
        })?;
        let needed = n.saturating_mul(min_record.max(1));
        if needed > self.b.len() - self.at {
            return Err(PacketError::Truncated {
                at: self.at,
                needed,
                len: self.b.len(),
            });
        }
        Ok(n)
    }
    pub(super) fn cstr(&mut self) -> Result<String, PacketError> {
        let rest = &self.b[self.at..];
        let end = rest.iter().position(|&c| c == 0).ok_or(PacketError::Truncated {
            at: self.at,
            needed: rest.len() + 1,
            len: self.b.len(),
        })?;
        let s = String::from_utf8_lossy(&rest[..end]).into_owned();
        self.at += end + 1;
        Ok(s)
    }
    /// 4.1+: the byte count that follows a section's count.
    pub(super) fn section_size(&mut self, v: Version) -> Result<Option<usize>, PacketError> {
        if v.has_sizes() {
            Ok(Some(self.u32()? as usize))
        } else {
            Ok(None)
        }
    }
    pub(super) fn skip_sized(&mut self, size: Option<usize>) -> Result<bool, PacketError> {
        match size {
            Some(n) => {
                self.take(n)?;
                Ok(true)
            }
            None => Ok(false),
        }
    }
}

pub(super) fn put_i32(o: &mut Vec<u8>, v: i32) {
    o.extend_from_slice(&v.to_le_bytes());
}
pub(super) fn put_f32(o: &mut Vec<u8>, v: f32) {
    o.extend_from_slice(&v.to_le_bytes());
}
