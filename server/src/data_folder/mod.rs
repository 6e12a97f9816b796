//! The data folder: private, and one console's at a time.
//!
//! `serve` holds an exclusive `flock` on `<data>/console.lock` from before
//! crash recovery until the process ends (the kernel drops it on any exit,
//! `kill -9` included), so a second console on the same folder exits
//! naming the first instead of "recovering" a trial that is still running.
//! The folder is made 0700 and everything in it 0600/0700 even when it
//! existed before with other modes (it holds password hashes, token hashes
//! and the journal); the process's umask is 077 from then on, so nothing
//! it creates later is readable by other local users either.

use std::fs::File;
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

/// The lock file's name inside the data folder.
pub const LOCK_FILE: &str = "console.lock";

#[derive(Debug, thiserror::Error)]
pub enum DataFolderError {
    #[error("cannot create the data folder {path}: {source}")]
    Create { path: PathBuf, source: std::io::Error },
    #[error("cannot make {path} private (owner only): {source}; fix its owner or mode, or choose another --data-dir")]
    NotPrivate { path: PathBuf, source: std::io::Error },
    #[error(
        "the data folder {folder} is in use by another console ({holder}); stop it first, or choose another --data-dir"
    )]
    Locked { folder: PathBuf, holder: String },
    #[error("cannot lock {path}: {source}")]
    Lock { path: PathBuf, source: std::io::Error },
}

/// A data folder this process holds: the lock lasts while this lives.
pub struct DataFolder {
    _lock: File,
}

impl DataFolder {
    /// Creates `path` if need be, makes it and its contents private, and
    /// takes its lock; fails at once, naming the holder, when another
    /// process has it.
    pub fn lock(path: &Path) -> Result<DataFolder, DataFolderError> {
        make_private(path)?;
        let lock_path = path.join(LOCK_FILE);
        let mut file = open_lock_file(&lock_path)?;
        if !try_lock(&file).map_err(|source| DataFolderError::Lock {
            path: lock_path.clone(),
            source,
        })? {
            return Err(DataFolderError::Locked {
                folder: path.to_path_buf(),
                holder: describe_holder(&mut file),
            });
        }
        // Who holds it, for the next one to name.
        let _ = file.set_len(0);
        let _ = file.rewind();
        let _ = write!(file, "{}", std::process::id());
        let _ = file.sync_all();
        Ok(DataFolder { _lock: file })
    }
}

/// The process that holds `path`'s lock now (`Some("pid 123")`), if any:
/// for commands that must not run beside a console.
pub fn holder(path: &Path) -> Option<String> {
    let mut file = File::options().read(true).write(true).open(path.join(LOCK_FILE)).ok()?;
    match try_lock(&file) {
        Ok(true) => None,
        Ok(false) => Some(describe_holder(&mut file)),
        Err(_) => None,
    }
}

fn describe_holder(file: &mut File) -> String {
    let mut text = String::new();
    let _ = file.rewind();
    let _ = file.take(32).read_to_string(&mut text);
    match text.trim().parse::<u32>() {
        Ok(pid) => format!("pid {pid}"),
        Err(_) => "a process that has not written its pid yet".into(),
    }
}

fn open_lock_file(path: &Path) -> Result<File, DataFolderError> {
    let mut options = File::options();
    options.read(true).write(true).create(true).truncate(false);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.mode(0o600);
    }
    options.open(path).map_err(|source| DataFolderError::Lock {
        path: path.to_path_buf(),
        source,
    })
}

/// `flock(LOCK_EX | LOCK_NB)`: `Ok(false)` when another process holds it.
fn try_lock(file: &File) -> std::io::Result<bool> {
    #[cfg(unix)]
    {
        use std::os::fd::AsRawFd;
        // SAFETY: flock on a descriptor this File owns.
        if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } == 0 {
            return Ok(true);
        }
        let e = std::io::Error::last_os_error();
        if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
            Ok(false)
        } else {
            Err(e)
        }
    }
    #[cfg(not(unix))]
    {
        let _ = file;
        Ok(true)
    }
}

/// Creates `dir` (0700) if need be; then the folder 0700 and everything in
/// it without group or other permissions, and the umask 077 for what
/// comes later. A file this process may not change is an error.
pub fn make_private(dir: &Path) -> Result<(), DataFolderError> {
    crate::config::create_private_dir(dir).map_err(|source| DataFolderError::Create {
        path: dir.to_path_buf(),
        source,
    })?;
    #[cfg(unix)]
    {
        // SAFETY: umask only sets the process's file-creation mask.
        unsafe { libc::umask(0o077) };
        restrict(dir)?;
    }
    Ok(())
}

/// Clears group and other bits below `path` (symlinks are not followed).
#[cfg(unix)]
fn restrict(path: &Path) -> Result<(), DataFolderError> {
    use std::os::unix::fs::PermissionsExt;
    let not_private = |source| DataFolderError::NotPrivate {
        path: path.to_path_buf(),
        source,
    };
    let meta = std::fs::symlink_metadata(path).map_err(not_private)?;
    if meta.file_type().is_symlink() {
        return Ok(());
    }
    let mode = meta.permissions().mode();
    if mode & 0o077 != 0 {
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode & 0o700)).map_err(not_private)?;
    }
    if meta.is_dir() {
        for e in std::fs::read_dir(path).map_err(not_private)?.flatten() {
            restrict(&e.path())?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_on_the_folder_fails_naming_the_holder_and_the_first_frees_it() {
        let dir = tempfile::tempdir().unwrap();
        let first = DataFolder::lock(dir.path()).unwrap();
        // flock locks belong to open file descriptions: a second open in
        // this process conflicts as another process would.
        match DataFolder::lock(dir.path()) {
            Err(DataFolderError::Locked { holder, .. }) => {
                assert_eq!(holder, format!("pid {}", std::process::id()))
            }
            other => panic!("expected Locked, got {:?}", other.err()),
        }
        assert!(holder(dir.path()).is_some());
        drop(first);
        assert!(holder(dir.path()).is_none());
        DataFolder::lock(dir.path()).unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn an_old_open_folder_and_its_files_become_private() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let data = dir.path().join("data");
        std::fs::create_dir_all(data.join("sessions/1")).unwrap();
        std::fs::write(data.join("journal.db"), b"x").unwrap();
        std::fs::write(data.join("sessions/1/trial-001.mcap"), b"x").unwrap();
        for p in ["", "sessions", "sessions/1"] {
            std::fs::set_permissions(data.join(p), std::fs::Permissions::from_mode(0o755)).unwrap();
        }
        for p in ["journal.db", "sessions/1/trial-001.mcap"] {
            std::fs::set_permissions(data.join(p), std::fs::Permissions::from_mode(0o644)).unwrap();
        }
        make_private(&data).unwrap();
        for p in ["", "sessions", "sessions/1", "journal.db", "sessions/1/trial-001.mcap"] {
            let mode = std::fs::metadata(data.join(p)).unwrap().permissions().mode();
            assert_eq!(mode & 0o077, 0, "{p}: {mode:o}");
        }
    }
}
