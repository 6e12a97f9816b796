//! The session bundle: a ZIP written as a stream with the `zip` crate, so a
//! session with gigabytes of recordings is never held in memory. Entries are
//! stored (MCAP is already compressed); any entry of 4 GiB or more is
//! written as ZIP64, and the archive switches to ZIP64 records by itself
//! once offsets pass 4 GiB.

use std::io::{self, Read, Write};
use std::path::PathBuf;

use zip::write::SimpleFileOptions;
use zip::{CompressionMethod, ZipWriter};

/// Sizes from here on need ZIP64 fields.
const ZIP64_FROM: u64 = u32::MAX as u64;
/// Read size when copying a file into the archive.
const CHUNK: usize = 64 * 1024;

/// What one bundle entry holds.
#[derive(Debug, Clone)]
pub enum EntrySource {
    Bytes(Vec<u8>),
    /// Read in chunks while the archive is written.
    File(PathBuf),
}

#[derive(Debug, Clone)]
pub struct BundleEntry {
    pub name: String,
    pub source: EntrySource,
}

impl BundleEntry {
    pub fn bytes(name: impl Into<String>, bytes: Vec<u8>) -> BundleEntry {
        BundleEntry {
            name: name.into(),
            source: EntrySource::Bytes(bytes),
        }
    }
    pub fn file(name: impl Into<String>, path: PathBuf) -> BundleEntry {
        BundleEntry {
            name: name.into(),
            source: EntrySource::File(path),
        }
    }
}

/// Writes `entries` as a ZIP archive to `out`, which needs no `Seek`: sizes
/// and CRCs follow each entry in a data descriptor. Returns `out`.
pub fn write_zip<W: Write>(entries: &[BundleEntry], out: W) -> io::Result<W> {
    let mut zip = ZipWriter::new_stream(out);
    let stored = SimpleFileOptions::default().compression_method(CompressionMethod::Stored);
    for entry in entries {
        match &entry.source {
            EntrySource::Bytes(b) => {
                zip.start_file(entry.name.as_str(), stored.large_file(b.len() as u64 >= ZIP64_FROM))
                    .map_err(io::Error::other)?;
                zip.write_all(b)?;
            }
            EntrySource::File(path) => {
                let mut file = std::fs::File::open(path)?;
                let size = file.metadata()?.len();
                zip.start_file(entry.name.as_str(), stored.large_file(size >= ZIP64_FROM))
                    .map_err(io::Error::other)?;
                let mut buf = vec![0u8; CHUNK];
                loop {
                    let n = file.read(&mut buf)?;
                    if n == 0 {
                        break;
                    }
                    zip.write_all(&buf[..n])?;
                }
            }
        }
    }
    Ok(zip.finish().map_err(io::Error::other)?.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Keeps the byte count and only the archive's tail.
    struct Tail {
        written: u64,
        tail: Vec<u8>,
    }

    impl Write for Tail {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            self.written += buf.len() as u64;
            self.tail.extend_from_slice(buf);
            if self.tail.len() > 1 << 20 {
                self.tail.drain(..self.tail.len() - (1 << 16));
            }
            Ok(buf.len())
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn small_archives_read_back_entry_by_entry() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("trial.mcap");
        std::fs::write(&file, vec![7u8; 300_000]).unwrap();
        let entries = [
            BundleEntry::bytes("report.html", b"<html></html>".to_vec()),
            BundleEntry::file("trials/trial-001.mcap", file),
        ];
        let bytes = write_zip(&entries, Vec::new()).unwrap();
        let mut archive = zip::ZipArchive::new(io::Cursor::new(bytes)).unwrap();
        assert_eq!(archive.len(), 2);
        let mut html = String::new();
        archive
            .by_name("report.html")
            .unwrap()
            .read_to_string(&mut html)
            .unwrap();
        assert_eq!(html, "<html></html>");
        let mut mcap = Vec::new();
        archive
            .by_name("trials/trial-001.mcap")
            .unwrap()
            .read_to_end(&mut mcap)
            .unwrap();
        assert_eq!(mcap, vec![7u8; 300_000]);
    }

    #[test]
    fn an_entry_past_4_gib_makes_a_zip64_archive() {
        // A sparse 4.1 GiB file: no disk used, and the sink keeps only the tail.
        let dir = tempfile::tempdir().unwrap();
        let big = dir.path().join("big.mcap");
        let size = (1u64 << 32) + (100 << 20);
        std::fs::File::create(&big).unwrap().set_len(size).unwrap();
        let entries = [
            BundleEntry::bytes("report.html", b"<html></html>".to_vec()),
            BundleEntry::file("trials/trial-001.mcap", big),
            BundleEntry::bytes("summary.json", b"{}".to_vec()),
        ];
        let out = write_zip(
            &entries,
            Tail {
                written: 0,
                tail: Vec::new(),
            },
        )
        .unwrap();
        assert!(out.written > size, "the whole file went through: {}", out.written);
        let find = |sig: u32| out.tail.windows(4).rposition(|w| w == sig.to_le_bytes());
        // ZIP64 end-of-central-directory record and locator, then the classic end record.
        let eocd64 = find(0x0606_4b50).expect("a ZIP64 end of central directory");
        let locator = find(0x0706_4b50).expect("a ZIP64 locator");
        let eocd = find(0x0605_4b50).expect("an end of central directory");
        assert!(eocd64 < locator && locator < eocd);
        // The ZIP64 record says where the central directory starts: past 4 GiB.
        let cd_offset = u64::from_le_bytes(out.tail[eocd64 + 48..eocd64 + 56].try_into().unwrap());
        assert!(cd_offset > size, "central directory at {cd_offset}");
    }
}
