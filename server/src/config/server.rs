//! The `[server]` section: bind address, data folder, tokens and backends.

use crate::bad_setting::BadSetting;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::error::ConfigError;
use super::source::ConfigSource;
use crate::access::Role;
use crate::clock::Pacing;
use crate::control::RealtimeRequest;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TokenConfig {
    pub name: String,
    pub role: Role,
    /// SHA-256 of the token, hex (`printf %s TOKEN | sha256sum`).
    pub sha256: String,
}

/// `[server.tls]`: HTTPS for both listeners. Paths are relative to the
/// config file. `kill -HUP` reads them again (a renewed certificate) for
/// new connections.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TlsConfig {
    /// The certificate chain, PEM (leaf first).
    pub cert: PathBuf,
    /// Its private key, PEM (PKCS#8, PKCS#1 or SEC1).
    pub key: PathBuf,
}

/// `[server.auth]`: sign-ins and a sign-on proxy.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct AuthConfig {
    /// A sign-in ends after this many minutes without a request (1 to 1440)…
    pub session_idle_min: f64,
    /// …and this many hours after sign-in in any case (1 to 720).
    pub session_max_hours: f64,
    /// Addresses or ranges (`10.0.0.0/8`) of sign-on proxies whose
    /// `user_header` is believed. A loopback address trusts every local
    /// process: pair it with `proxy_secret_file`, or use `[server] unix_socket`.
    pub trusted_proxies: Vec<crate::access::Cidr>,
    /// A file holding a secret the proxy adds to every request in
    /// `proxy_secret_header` (at least 16 characters; relative to the
    /// config). Without it, the address alone is trusted.
    pub proxy_secret_file: Option<PathBuf>,
    /// The header the secret comes in.
    pub proxy_secret_header: String,
    /// The proxy's header naming the user (oauth2-proxy: `X-Forwarded-User`).
    pub user_header: String,
    /// The proxy's header listing the user's groups, comma-separated.
    pub groups_header: String,
    /// Proxy users' roles by name…
    pub users: std::collections::HashMap<String, Role>,
    /// …else by group (operator wins); anyone else is refused.
    pub groups: std::collections::HashMap<String, Role>,
}

impl Default for AuthConfig {
    fn default() -> Self {
        let proxy = crate::access::ProxyAuth::default();
        AuthConfig {
            session_idle_min: 30.0,
            session_max_hours: 12.0,
            trusted_proxies: proxy.trusted_proxies,
            proxy_secret_file: None,
            proxy_secret_header: proxy.secret_header,
            user_header: proxy.user_header,
            groups_header: proxy.groups_header,
            users: proxy.users,
            groups: proxy.groups,
        }
    }
}

impl AuthConfig {
    /// The proxy's trust, its secret read from `proxy_secret_file`;
    /// `unix_socket` when the console serves one.
    pub fn proxy(&self, unix_socket: bool) -> Result<crate::access::ProxyAuth, BadSetting> {
        let secret = match &self.proxy_secret_file {
            Some(path) => {
                let text = std::fs::read_to_string(path).map_err(|e| {
                    BadSetting::new("[server.auth] proxy_secret_file", format!("{}: {e}", path.display()))
                })?;
                let secret = text.trim().as_bytes().to_vec();
                if secret.len() < 16 {
                    return Err(BadSetting::new(
                        "[server.auth] proxy_secret_file",
                        format!("{}: the secret must be at least 16 characters", path.display()),
                    ));
                }
                Some(secret)
            }
            None => None,
        };
        Ok(crate::access::ProxyAuth {
            trusted_proxies: self.trusted_proxies.clone(),
            unix_socket,
            secret,
            secret_header: self.proxy_secret_header.clone(),
            user_header: self.user_header.clone(),
            groups_header: self.groups_header.clone(),
            users: self.users.clone(),
            groups: self.groups.clone(),
        })
    }

    /// Why this proxy trust is weak, to warn of at start.
    pub fn weakness(&self, unix_socket: bool) -> Option<String> {
        let loopback = self.trusted_proxies.iter().any(|c| c.has_loopback());
        (loopback && self.proxy_secret_file.is_none()).then(|| {
            format!(
                "[server.auth] trusted_proxies includes a loopback address without proxy_secret_file: any local process can claim to be any user{}",
                if unix_socket { " (the Unix socket alone would be safe)" } else { "; use [server] unix_socket or a proxy secret" }
            )
        })
    }

    pub fn lifetime(&self) -> crate::access::LoginLifetime {
        crate::access::LoginLifetime {
            idle: std::time::Duration::from_secs_f64(self.session_idle_min * 60.0),
            absolute: std::time::Duration::from_secs_f64(self.session_max_hours * 3600.0),
        }
    }

    fn validate(&self) -> Result<(), BadSetting> {
        if !(self.session_idle_min.is_finite() && (1.0..=1440.0).contains(&self.session_idle_min)) {
            return Err(BadSetting::new(
                "[server.auth] session_idle_min",
                format!("must be between 1 and 1440, got {}", self.session_idle_min),
            ));
        }
        if !(self.session_max_hours.is_finite() && (1.0..=720.0).contains(&self.session_max_hours)) {
            return Err(BadSetting::new(
                "[server.auth] session_max_hours",
                format!("must be between 1 and 720, got {}", self.session_max_hours),
            ));
        }
        for (key, h) in [
            ("user_header", &self.user_header),
            ("groups_header", &self.groups_header),
            ("proxy_secret_header", &self.proxy_secret_header),
        ] {
            if axum::http::HeaderName::from_bytes(h.as_bytes()).is_err() {
                return Err(BadSetting::new(
                    format!("[server.auth] {key}"),
                    format!("`{h}` is not a header name"),
                ));
            }
        }
        if let Some(bad) = self.users.keys().find(|u| !crate::access::valid_name(u)) {
            return Err(BadSetting::new(
                "[server.auth.users]",
                format!("`{bad}` is not a valid user name"),
            ));
        }
        Ok(())
    }
}

/// Which robot the console drives.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum LinkConfig {
    /// The embedded simulator (default).
    Sim,
    /// A controller speaking the UDP protocol of `docs/robot-link-protocol.md`.
    Udp {
        /// The controller's address.
        address: String,
        /// Local address to bind (default an ephemeral port on all interfaces).
        #[serde(default = "default_local")]
        local: String,
        /// No state datagram for this long aborts a trial (ms).
        #[serde(default = "default_silence_ms")]
        silence_timeout_ms: f64,
        /// A command not acknowledged (`ack_seq`) within this many control
        /// periods aborts the trial.
        #[serde(default = "default_ack_periods")]
        ack_periods: usize,
        /// Shared HMAC-SHA256 key, hex (at least 16 bytes; `openssl rand
        /// -hex 32`). Both ends must agree. Required unless `insecure_no_key`.
        #[serde(default)]
        key_hex: Option<String>,
        /// Run without a key: replays are still refused, but anyone on the
        /// robot network can command or impersonate the robot. `serve` and
        /// `/api/status` (`hardware.link_security`) say so.
        #[serde(default)]
        insecure_no_key: bool,
    },
    /// A ros2_control robot over ROS 2 (DDS settings in `[server.ros2]`).
    Ros2(Box<crate::robot::Ros2LinkConfig>),
}

fn default_local() -> String {
    "0.0.0.0:0".into()
}
fn default_silence_ms() -> f64 {
    50.0
}
fn default_ack_periods() -> usize {
    6
}

/// Which motion capture the console reads.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum MocapConfig {
    /// The embedded simulator's cameras (default; needs the simulated link).
    Sim,
    /// OptiTrack Motive over NatNet (boxed: far larger than `Sim`).
    Natnet(Box<crate::mocap::natnet::NatNetConfig>),
    /// A ROS 2 `geometry_msgs/PoseStamped` topic (`vrpn_mocap`, `natnet_ros2`).
    Ros2(Box<crate::mocap::Ros2MocapConfig>),
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServerConfig {
    pub bind: String,
    /// The e-stop's own listener (its own thread and runtime; same routes):
    /// by default the main listener's address with port 0 (an ephemeral
    /// port, printed at start and shown in `/api/status` as `estop_port`).
    /// Set a fixed port where a firewall must know it.
    pub estop_bind: Option<String>,
    /// A Unix-domain socket the console also serves (mode 0660) for a
    /// sign-on proxy on this host: requests on it are the proxy's, and who
    /// may connect is decided by the file's owner and group. Relative to
    /// the config file.
    pub unix_socket: Option<PathBuf>,
    /// Where sessions are stored, relative to the config file; without it,
    /// the platform's data directory (`config::default_data_dir`).
    pub data_dir: Option<PathBuf>,
    pub pacing: Pacing,
    /// The simulated robot's scenario and seed.
    pub scenario: crate::sim::Scenario,
    pub seed: u64,
    pub control_rate_hz: f64,
    pub tokens: Vec<TokenConfig>,
    pub robot_link: LinkConfig,
    pub mocap: MocapConfig,
    /// The DDS domain and discovery of a ROS 2 link or mocap.
    pub ros2: crate::ros2::Ros2Config,
    /// Real-time scheduling of the control thread.
    pub realtime: RealtimeRequest,
    /// Largest difference between the measured start and the last held
    /// position before a trial moves (rad or m).
    pub start_tolerance: f64,
    /// The pre-motion check of mocap against the joints' forward
    /// kinematics: largest distance (m) and angle (degrees).
    pub tool_check_m: f64,
    pub tool_check_deg: f64,
    /// Seconds SIGTERM/SIGINT waits for HTTP requests to finish after the
    /// robot is holding and the records are flushed.
    pub shutdown_grace_s: f64,
    /// Bounds on requests.
    pub limits: super::InputLimits,
    /// Another operator may take control from a holder idle this long (s).
    pub control_idle_takeover_s: f64,
    /// Pages that may open the console's WebSocket, as `scheme://host[:port]`
    /// (the console's URL as browsers see it, behind a proxy too). Empty
    /// (the default): the console's own host, as the request names it.
    pub allowed_origins: Vec<String>,
    /// Audit rows older than this many days are deleted (at start and then
    /// hourly); 0 keeps them forever. Other journal entries are never deleted.
    pub audit_retention_days: f64,
    /// HTTPS (absent: plain HTTP, for loopback).
    pub tls: Option<TlsConfig>,
    /// Sign-ins and a sign-on proxy.
    pub auth: AuthConfig,
    /// Connection caps and timeouts of the HTTP listeners.
    pub connections: crate::listeners::ConnectionLimits,
}

impl Default for ServerConfig {
    fn default() -> Self {
        ServerConfig {
            bind: "127.0.0.1:8080".into(),
            estop_bind: None,
            unix_socket: None,
            audit_retention_days: 90.0,
            data_dir: None,
            pacing: Pacing::Realtime,
            scenario: crate::sim::Scenario::Identified,
            seed: 1,
            control_rate_hz: 120.0,
            tokens: Vec::new(),
            robot_link: LinkConfig::Sim,
            mocap: MocapConfig::Sim,
            ros2: crate::ros2::Ros2Config::default(),
            realtime: RealtimeRequest::default(),
            start_tolerance: 0.05,
            tool_check_m: 0.3,
            tool_check_deg: 45.0,
            shutdown_grace_s: 5.0,
            limits: super::InputLimits::default(),
            control_idle_takeover_s: 300.0,
            allowed_origins: Vec::new(),
            tls: None,
            auth: AuthConfig::default(),
            connections: crate::listeners::ConnectionLimits::default(),
        }
    }
}

#[derive(Deserialize)]
struct WithServer {
    #[serde(default)]
    server: ServerConfig,
}

/// Reads `[server]`; `data_dir` comes back resolved against the config's folder.
pub fn load_server(path: &Path) -> Result<ServerConfig, ConfigError> {
    load_server_from(&ConfigSource::File(path.to_path_buf()))
}

/// As [`load_server`], from a file or the built-in default robot.
pub fn load_server_from(source: &ConfigSource) -> Result<ServerConfig, ConfigError> {
    let text = source.text()?;
    let parsed: WithServer = toml::from_str(&text).map_err(|e| ConfigError::Parse {
        path: source.path(),
        message: e.to_string(),
    })?;
    let mut s = parsed.server;
    if let (Some(d), Some(base)) = (&s.data_dir, source.base_dir()) {
        s.data_dir = Some(base.join(d));
    }
    if let Some(base) = source.base_dir() {
        if let Some(u) = &mut s.unix_socket {
            *u = base.join(&*u);
        }
        if let Some(f) = &mut s.auth.proxy_secret_file {
            *f = base.join(&*f);
        }
    }
    if let (Some(tls), Some(base)) = (&mut s.tls, source.base_dir()) {
        tls.cert = base.join(&tls.cert);
        tls.key = base.join(&tls.key);
    }
    let setting = |source_error: BadSetting| ConfigError::Setting {
        path: source.path(),
        source: source_error,
    };
    s.auth.validate().map_err(setting)?;
    s.connections.validate().map_err(setting)?;
    if let LinkConfig::Udp {
        key_hex,
        insecure_no_key,
        ..
    } = &s.robot_link
    {
        let message = match (key_hex, insecure_no_key) {
            (None, false) => Some(
                "[server.robot_link] key_hex is required for kind = \"udp\" (or set insecure_no_key = true on an isolated network)",
            ),
            (Some(_), true) => Some("[server.robot_link] key_hex and insecure_no_key = true contradict each other"),
            _ => None,
        };
        if let Some(message) = message {
            return Err(ConfigError::Parse {
                path: source.path(),
                message: message.into(),
            });
        }
    }
    if let LinkConfig::Ros2(link) = &s.robot_link {
        link.validate().map_err(setting)?;
    }
    if let MocapConfig::Ros2(mocap) = &s.mocap {
        mocap.validate().map_err(setting)?;
    }
    if matches!(s.robot_link, LinkConfig::Ros2(_)) || matches!(s.mocap, MocapConfig::Ros2(_)) {
        s.ros2.validate().map_err(|e| ConfigError::Parse {
            path: source.path(),
            message: e.to_string(),
        })?;
    }
    if !(s.audit_retention_days.is_finite() && (0.0..=36_500.0).contains(&s.audit_retention_days)) {
        return Err(ConfigError::Parse {
            path: source.path(),
            message: format!(
                "[server] audit_retention_days must be between 0 (keep forever) and 36500, got {}",
                s.audit_retention_days
            ),
        });
    }
    for (key, v) in [("tool_check_m", s.tool_check_m), ("tool_check_deg", s.tool_check_deg)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(ConfigError::Parse {
                path: source.path(),
                message: format!("[server] {key} must be > 0, got {v}"),
            });
        }
    }
    Ok(s)
}
