//! A config setting outside its documented bounds: the key as the config
//! writes it (`[server.auth] session_idle_min`) and what is wrong. The
//! parts that own a setting check it (listeners, links, pose sources); the
//! config names the file (`ConfigError::Setting`).

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key} {problem}")]
pub struct BadSetting {
    pub key: String,
    pub problem: String,
}

impl BadSetting {
    pub fn new(key: impl Into<String>, problem: impl Into<String>) -> BadSetting {
        BadSetting {
            key: key.into(),
            problem: problem.into(),
        }
    }
}
