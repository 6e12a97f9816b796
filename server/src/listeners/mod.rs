//! Listeners no connection flood can starve (`[server.connections]`).
//!
//! Both HTTP listeners (the console's and the e-stop's) live in one process
//! file table. Left alone, idle sockets that never send a byte fill it and
//! the stop cannot get in. So:
//!
//! - at start the soft `RLIMIT_NOFILE` is raised to the hard limit
//!   ([`budget::raise_open_files`]) and the descriptors are split: a share
//!   for files, the robot and the journal, a share the e-stop listener
//!   keeps for itself, the rest for the console's listener ([`budget::split`]);
//! - each listener counts its connections ([`Connections`]); at its cap a
//!   new connection sheds the oldest one that has not authenticated, and is
//!   refused only when every open connection has;
//! - a connection that has not sent a complete request head within
//!   `request_head_timeout_s`, a TLS handshake not done within
//!   `tls_handshake_timeout_s`, and a keep-alive connection idle for
//!   `keep_alive_idle_s` are closed (WebSockets are exempt: they
//!   authenticated by ticket and have their own liveness).
//!
//! Every shed, refused and timed-out connection is counted
//! (`/api/status` → `connections`) and logged at most once a second per
//! listener.

pub mod budget;
mod guarded;
mod registry;

pub use budget::{OpenFiles, Split};
#[cfg(unix)]
pub use guarded::serve_unix;
pub use guarded::{Guarded, serve};
pub use registry::{Conn, Connections, ListenerStats};

use crate::bad_setting::BadSetting;
use std::time::Duration;

use serde::Deserialize;

/// `[server.connections]`: bounds on the HTTP listeners' connections.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ConnectionLimits {
    /// Connections the console's listener holds at most; 0 (the default):
    /// what the open-file limit leaves after the reserve and the e-stop's
    /// share. Never more than that.
    pub max: usize,
    /// Connections kept for the e-stop's own listener (default 128, at most
    /// an eighth of the open-file limit), which no other listener can take.
    pub estop: usize,
    /// Descriptors kept for everything but the listeners: the journal,
    /// recordings, the robot link, mocap, DDS, threads (default 192).
    pub reserve: usize,
    /// A connection must send a complete first request head within this
    /// (s, default 5, 1 to 60).
    pub request_head_timeout_s: f64,
    /// A TLS handshake must be done within this (s, default 5, 1 to 60).
    pub tls_handshake_timeout_s: f64,
    /// A keep-alive connection with no request for this long is closed, and
    /// a later request head must be complete within it (s, default 15,
    /// 1 to 600).
    pub keep_alive_idle_s: f64,
}

impl Default for ConnectionLimits {
    fn default() -> Self {
        ConnectionLimits {
            max: 0,
            estop: 128,
            reserve: 192,
            request_head_timeout_s: 5.0,
            tls_handshake_timeout_s: 5.0,
            keep_alive_idle_s: 15.0,
        }
    }
}

impl ConnectionLimits {
    /// The first bound broken, named as in the config.
    pub fn validate(&self) -> Result<(), BadSetting> {
        for (key, v, hi) in [
            ("request_head_timeout_s", self.request_head_timeout_s, 60.0),
            ("tls_handshake_timeout_s", self.tls_handshake_timeout_s, 60.0),
            ("keep_alive_idle_s", self.keep_alive_idle_s, 600.0),
        ] {
            if !(v.is_finite() && (1.0..=hi).contains(&v)) {
                return Err(BadSetting::new(
                    format!("[server.connections] {key}"),
                    format!("must be between 1 and {hi}, got {v}"),
                ));
            }
        }
        if !(8..=65_536).contains(&self.estop) {
            return Err(BadSetting::new(
                "[server.connections] estop",
                format!("must be between 8 and 65536, got {}", self.estop),
            ));
        }
        if !(32..=65_536).contains(&self.reserve) {
            return Err(BadSetting::new(
                "[server.connections] reserve",
                format!("must be between 32 and 65536, got {}", self.reserve),
            ));
        }
        Ok(())
    }

    pub fn request_head_timeout(&self) -> Duration {
        Duration::from_secs_f64(self.request_head_timeout_s)
    }
    pub fn tls_handshake_timeout(&self) -> Duration {
        Duration::from_secs_f64(self.tls_handshake_timeout_s)
    }
    pub fn keep_alive_idle(&self) -> Duration {
        Duration::from_secs_f64(self.keep_alive_idle_s)
    }
}
