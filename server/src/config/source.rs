//! Where a config comes from: a file on disk (paths inside it relative to
//! that file), or the default robot compiled into the binary, so every
//! subcommand runs from any directory and after `cargo install`.

use std::path::{Path, PathBuf};

use super::error::ConfigError;

/// The default robot's files, as the repository holds them (a test checks
/// that they are byte for byte the files in `config/` and `assets/`).
pub const EMBEDDED_CONFIG: &str = include_str!("../../../config/humanoid.toml");
pub const EMBEDDED_URDF: &str = include_str!("../../../assets/humanoid/humanoid.urdf");
pub const EMBEDDED_CUSTOM_TASK: &str = include_str!("../../../assets/examples/custom_task.csv");
pub const EMBEDDED_IK_TARGETS: &str = include_str!("../../../assets/examples/lemniscate_targets.csv");

/// Paths of the embedded files, as the embedded config refers to them.
const EMBEDDED_URDF_PATH: &str = "../assets/humanoid/humanoid.urdf";

#[derive(Debug, Clone, PartialEq)]
pub enum ConfigSource {
    /// The default robot compiled into the binary.
    Embedded,
    File(PathBuf),
}

impl ConfigSource {
    /// `--config <file>`, or the embedded default robot without one.
    pub fn from_arg(arg: Option<&Path>) -> ConfigSource {
        match arg {
            Some(p) => ConfigSource::File(p.to_path_buf()),
            None => ConfigSource::Embedded,
        }
    }

    /// For messages and `doctor`.
    pub fn describe(&self) -> String {
        match self {
            ConfigSource::Embedded => {
                "the default humanoid built into this binary (`ilc-console init` writes an editable copy)".into()
            }
            ConfigSource::File(p) => p.display().to_string(),
        }
    }

    /// What the console records as the robot's config.
    pub fn path(&self) -> PathBuf {
        match self {
            ConfigSource::Embedded => PathBuf::from("<built-in>/config/humanoid.toml"),
            ConfigSource::File(p) => p.clone(),
        }
    }

    /// The config's folder, that relative paths inside it start from.
    pub fn base_dir(&self) -> Option<&Path> {
        match self {
            ConfigSource::Embedded => None,
            ConfigSource::File(p) => Some(p.parent().unwrap_or(Path::new("."))),
        }
    }

    /// The config's TOML text.
    pub fn text(&self) -> Result<String, ConfigError> {
        match self {
            ConfigSource::Embedded => Ok(EMBEDDED_CONFIG.to_string()),
            ConfigSource::File(p) => std::fs::read_to_string(p).map_err(|source| ConfigError::Read {
                path: p.clone(),
                source,
            }),
        }
    }

    /// A file the config names (relative to it), and the path to report it by.
    pub fn read_relative(&self, rel: &Path) -> Result<(String, PathBuf), ConfigError> {
        match self {
            ConfigSource::Embedded if rel == Path::new(EMBEDDED_URDF_PATH) => Ok((
                EMBEDDED_URDF.to_string(),
                PathBuf::from("<built-in>/assets/humanoid/humanoid.urdf"),
            )),
            ConfigSource::Embedded => Err(ConfigError::Read {
                path: rel.to_path_buf(),
                source: std::io::Error::new(std::io::ErrorKind::NotFound, "not part of the built-in robot"),
            }),
            ConfigSource::File(_) => {
                let path = self.base_dir().expect("files have a folder").join(rel);
                let text = std::fs::read_to_string(&path).map_err(|source| ConfigError::Read {
                    path: path.clone(),
                    source,
                })?;
                Ok((text, path))
            }
        }
    }
}

/// Where `serve` keeps sessions without `--data-dir` or a `data_dir` key:
/// `$XDG_DATA_HOME/ilc-console`, else `~/.local/share/ilc-console`.
pub fn default_data_dir() -> Option<PathBuf> {
    let xdg = std::env::var_os("XDG_DATA_HOME")
        .map(PathBuf::from)
        .filter(|p| p.is_absolute());
    let base = xdg.or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".local/share")))?;
    Some(base.join("ilc-console"))
}

/// Creates `dir` (and its parents) with mode 0700 where it is new.
pub fn create_private_dir(dir: &Path) -> std::io::Result<()> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::DirBuilderExt;
        std::fs::DirBuilder::new().recursive(true).mode(0o700).create(dir)
    }
    #[cfg(not(unix))]
    std::fs::create_dir_all(dir)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_embedded_defaults_are_the_repositorys_files() {
        let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
        for (embedded, file) in [
            (EMBEDDED_CONFIG, "config/humanoid.toml"),
            (EMBEDDED_URDF, "assets/humanoid/humanoid.urdf"),
            (EMBEDDED_CUSTOM_TASK, "assets/examples/custom_task.csv"),
            (EMBEDDED_IK_TARGETS, "assets/examples/lemniscate_targets.csv"),
        ] {
            assert_eq!(embedded, std::fs::read_to_string(repo.join(file)).unwrap(), "{file}");
        }
        // The embedded config names the embedded URDF.
        assert!(EMBEDDED_CONFIG.contains(&format!("urdf = \"{EMBEDDED_URDF_PATH}\"")));
    }
}
