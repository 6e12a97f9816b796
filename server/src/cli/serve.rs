//! `ilc-console serve` and `ilc-console robot-sim`.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use super::anyhow_lite::Result;
use crate::access::{Principal, Role, TokenStore, generate_token, sha256_hex};
use crate::config::{
    ConfigSource, LinkConfig, LoadedRobot, MocapConfig, ServerConfig, load_robot_from, load_server_from,
    load_simulation_from,
};
use crate::console::{Console, ConsoleOptions, Hardware};
use crate::http::{AppState, app};
use crate::mocap::natnet::NatNetClient;
use crate::mocap::{MocapSource, Ros2Mocap};
use crate::mocap::{Offset, UpAxis};
use crate::robot::{
    LinkSecurity, RobotLink, Ros2Link, Ros2LinkConfig, SafeLink, SafetyLimits, UdpLink, UdpLinkOptions,
};
use crate::ros2::{Discovery, Participant, Ros2Config};
use crate::sim::remote::{NatNetStream, serve_robot};
use crate::sim::ros2::{Ros2Topics, serve_robot_ros2};
use crate::sim::{Scenario, simulate};
use crate::tls::Tls;
use crate::trial::{ExecOptions, Pacing};
use ilc_formats::link::LinkKey;
use ilc_formats::natnet::Version;

#[derive(Debug, Clone, clap::Args)]
pub struct ServeArgs {
    /// Robot config (TOML); the built-in default humanoid without it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Address to listen on (overrides `[server] bind`).
    #[arg(long)]
    pub bind: Option<String>,
    /// Where sessions are stored (overrides `[server] data_dir`).
    #[arg(long)]
    pub data_dir: Option<PathBuf>,
    /// `realtime` or `fast` (the in-process simulator only; overrides `[server] pacing`).
    #[arg(long)]
    pub pacing: Option<String>,
}

#[derive(Debug, Clone, clap::Args)]
pub struct RobotSimArgs {
    /// Robot config (TOML); the built-in default humanoid without it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// UDP address for the robot-link protocol.
    #[arg(long, default_value = "127.0.0.1:7400")]
    pub bind: String,
    /// Also stream the simulated mocap as NatNet from this command address.
    #[arg(long)]
    pub natnet: Option<String>,
    /// NatNet version to stream ("3.1", "4.0", "4.1") unless a unicast
    /// client asks for another one (connect bytes or `Bitstream,x.y`).
    #[arg(long, default_value = "4.1")]
    pub natnet_version: String,
    /// The tool's rigid-body name in the model definitions (streaming id 1).
    #[arg(long, default_value = "tool")]
    pub natnet_rigid_body: String,
    /// Stream in a mocap world other than the robot's base:
    /// `base_from_world` as "x,y,z,roll,pitch,yaw" (m, rad), for registration tests.
    #[arg(long)]
    pub natnet_base_from_world: Option<String>,
    /// The world's vertical axis ("y": Motive's default, turned as the console turns it).
    #[arg(long, default_value = "z")]
    pub natnet_up_axis: String,
    /// The streamed rigid body relative to the tool: `body_from_tool` as "x,y,z,roll,pitch,yaw".
    #[arg(long)]
    pub natnet_body_from_tool: Option<String>,
    /// Also send NatNet frames to this multicast group:port.
    #[arg(long)]
    pub natnet_multicast: Option<String>,
    #[arg(long, default_value = "identified")]
    pub scenario: String,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The task whose payload the simulated hand carries.
    #[arg(long, default_value = "glass")]
    pub payload_task: String,
    /// A file holding the shared HMAC-SHA256 key (hex, at least 16 bytes):
    /// only datagrams with its tag are accepted, and every datagram sent
    /// carries one. Or the environment's `ILC_LINK_KEY`.
    #[arg(long)]
    pub link_key_file: Option<PathBuf>,
    /// The key on the command line: readable by every local user in
    /// `/proc/<pid>/cmdline` (warned; use `--link-key-file` or `ILC_LINK_KEY`).
    #[arg(long)]
    pub link_key: Option<String>,
    /// Run without a key (an isolated test network only): replays are still
    /// refused, but anyone who can reach the socket can command the robot.
    #[arg(long)]
    pub insecure_no_key: bool,
    /// Be a ros2_control robot on ROS 2 (DDS) instead: both controllers'
    /// topics, `/joint_states` and a `PoseStamped` mocap topic (no UDP,
    /// no key: plain DDS, as ROS 2 without SROS2).
    #[arg(long)]
    pub ros2: bool,
    /// The DDS domain (default `ROS_DOMAIN_ID`, else 0).
    #[arg(long)]
    pub ros2_domain: Option<u16>,
    /// `localhost` (default: no packet leaves this machine) or `subnet`.
    #[arg(long, default_value = "localhost")]
    pub ros2_discovery: String,
    /// The mocap topic (`geometry_msgs/msg/PoseStamped`).
    #[arg(long, default_value = "/vrpn_mocap/tool/pose")]
    pub pose_topic: String,
}

/// Safety limits around any link: joint limits, twice the URDF speeds, and
/// at most 0.25 rad between a command and the measured position.
pub fn safety_limits(robot: &LoadedRobot) -> SafetyLimits {
    let j = robot.model.joints();
    SafetyLimits {
        lower: j.iter().map(|j| j.lower).collect(),
        upper: j.iter().map(|j| j.upper).collect(),
        max_velocity: j.iter().map(|j| j.velocity_limit.map_or(3.0, |v| 2.0 * v)).collect(),
        max_step_from_measured: 0.25,
    }
}

fn payload_for(robot: &LoadedRobot, task: &str) -> f64 {
    match task {
        "lemniscate" => robot.config.tasks.lemniscate.as_ref().map_or(0.0, |t| t.payload_kg),
        "glass" => robot.config.tasks.glass.as_ref().map_or(0.0, |t| t.payload_kg),
        _ => 0.0,
    }
}

/// Builds the hardware the config names.
pub fn build_hardware(config: &ConfigSource, robot: &LoadedRobot, server: &ServerConfig) -> Result<Hardware> {
    let period = 1.0 / server.control_rate_hz;
    match (&server.robot_link, &server.mocap) {
        (LinkConfig::Sim, MocapConfig::Sim) => {
            let mut sim = load_simulation_from(config)?;
            sim.payload_kg = payload_for(robot, "glass");
            let scenario = Scenario::parse(&server.scenario).ok_or_else(|| {
                format!(
                    "[server] scenario `{}` is not `identified` or `pot-miscalibration`",
                    server.scenario
                )
            })?;
            let (link, mocap) = simulate(&robot.model, &sim, scenario, server.seed, period);
            Ok(Hardware {
                link: Box::new(SafeLink::new(link, safety_limits(robot))),
                mocap: Box::new(mocap),
                pacing: server.pacing,
            })
        }
        (LinkConfig::Sim, _) | (_, MocapConfig::Sim) => Err(
            "the simulated robot and simulated mocap go together; a UDP or ROS 2 robot needs NatNet or ROS 2 mocap"
                .into(),
        ),
        (link, mocap) => {
            // One DDS participant for everything ROS 2, joined only if needed.
            let mut participant = None;
            let mut dds = || -> Result<Participant> {
                if participant.is_none() {
                    participant = Some(Participant::join(&server.ros2)?);
                }
                Ok(participant.clone().expect("joined above"))
            };
            let link: Box<dyn RobotLink> = match link {
                LinkConfig::Ros2(config) => Box::new(SafeLink::new(
                    ros2_link(robot, server, config, &dds()?)?,
                    safety_limits(robot),
                )),
                _ => Box::new(SafeLink::new(udp_link(robot, server)?, safety_limits(robot))),
            };
            let mocap: Box<dyn MocapSource> = match mocap {
                MocapConfig::Ros2(config) => Box::new(Ros2Mocap::open(&dds()?, config)?),
                MocapConfig::Natnet(natnet) => Box::new(NatNetClient::connect(natnet)?),
                MocapConfig::Sim => unreachable!("matched above"),
            };
            Ok(Hardware {
                link,
                mocap,
                pacing: Pacing::Realtime,
            })
        }
    }
}

/// The configured ROS 2 link, with the robot's first joint state in.
pub fn ros2_link(
    robot: &LoadedRobot,
    server: &ServerConfig,
    config: &Ros2LinkConfig,
    participant: &Participant,
) -> Result<Ros2Link> {
    let joints = robot.model.joints().iter().map(|j| j.name.clone()).collect();
    let mut link = Ros2Link::open(participant, config, joints, 1.0 / server.control_rate_hz)?;
    link.wait_connected(Duration::from_secs_f64(config.connect_timeout_s))?;
    if let Err(e) = link.readiness() {
        tracing::warn!("{e}: approval is refused until one is");
    }
    Ok(link)
}

/// Said once at start-up on a real robot link (docs/safety.md).
pub const STOP_NOTICE: &str = "The console's stop is a software stop: the robot is told to hold, with power on (a category 2 stop). \
It never replaces the robot's hardware emergency stop, which must be wired and within reach (docs/safety.md).";

/// Said when a ROS 2 link is opened.
pub const DDS_NOTICE: &str = "the ROS 2 link runs on plain DDS, as ROS 2 does without SROS2: anyone on the DDS domain can command or impersonate the robot; keep the robot network isolated (docs/ros2.md)";

/// Said wherever a link without a key is opened.
pub const INSECURE_NOTICE: &str = "the robot link has no key (insecure_no_key = true): anyone on the robot network can command or impersonate the robot";

/// The configured UDP link, connected (the robot answered within 5 s).
pub fn udp_link(robot: &LoadedRobot, server: &ServerConfig) -> Result<UdpLink> {
    let LinkConfig::Udp {
        address,
        local,
        silence_timeout_ms,
        ack_periods,
        key_hex,
        ..
    } = &server.robot_link
    else {
        return Err("[server.robot_link] is not kind = \"udp\"".into());
    };
    let key = match key_hex {
        Some(hex) => {
            Some(LinkKey::from_hex(hex).ok_or("[server.robot_link] key_hex must be hex of at least 16 bytes")?)
        }
        None => {
            tracing::warn!("{INSECURE_NOTICE}");
            None
        }
    };
    let options = UdpLinkOptions {
        joints: robot.model.dof(),
        period_s: 1.0 / server.control_rate_hz,
        silence: Duration::from_secs_f64(silence_timeout_ms / 1e3),
        ack_periods: *ack_periods,
        key,
    };
    let mut link = UdpLink::connect(address, local, options)?;
    link.wait_connected(Duration::from_secs(5))
        .map_err(|e| format!("robot at {address}: {e}"))?;
    Ok(link)
}

/// Configured or environment tokens shorter than this are refused: 16
/// random characters are the least that resists guessing over a network.
pub const MIN_TOKEN_CHARS: usize = 16;

/// Writes `bytes` to `path` readable by its owner only (0600).
pub fn write_private(path: &Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write as _;
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create(true).truncate(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.mode(0o600);
    }
    let mut f = options
        .open(path)
        .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        f.set_permissions(std::fs::Permissions::from_mode(0o600))?;
    }
    f.write_all(bytes)?;
    f.sync_all()?;
    Ok(())
}

/// Tokens, in this order: `[[server.tokens]]` from the config; else
/// `ILC_OPERATOR_TOKEN` / `ILC_VIEWER_TOKEN`; else generated on first start
/// (hashes kept in `<data>/tokens.json`, mode 0600). Generated tokens are
/// shown once: on the terminal when stdout is one, otherwise in
/// `<data>/initial-tokens.txt` (0600) whose path is printed. They never go
/// to the log.
pub fn tokens(server: &ServerConfig, data_dir: &Path) -> Result<(TokenStore, Vec<String>)> {
    let mut store = TokenStore::default();
    let mut notes = Vec::new();
    for t in &server.tokens {
        let hex = t.sha256.trim();
        if hex.len() != 64 || !hex.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(format!("[[server.tokens]] `{}`: sha256 must be 64 hex digits", t.name).into());
        }
        store.add_hash(
            hex,
            Principal {
                name: t.name.clone(),
                role: t.role,
            },
        );
    }
    if !store.is_empty() {
        notes.push(format!("{} token(s) from the config", server.tokens.len()));
        return Ok((store, notes));
    }
    for (var, name, role) in [
        ("ILC_OPERATOR_TOKEN", "operator", Role::Operator),
        ("ILC_VIEWER_TOKEN", "viewer", Role::Viewer),
    ] {
        if let Ok(token) = std::env::var(var)
            && !token.is_empty()
        {
            if token.chars().count() < MIN_TOKEN_CHARS {
                return Err(format!("{var} is shorter than {MIN_TOKEN_CHARS} characters").into());
            }
            store.add_token(
                &token,
                Principal {
                    name: name.into(),
                    role,
                },
            );
            notes.push(format!("{name} token from {var}"));
        }
    }
    if !store.is_empty() {
        return Ok((store, notes));
    }
    let path = data_dir.join("tokens.json");
    if let Ok(text) = std::fs::read_to_string(&path) {
        let saved: Vec<(String, Role, String)> =
            serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        for (name, role, hash) in saved {
            store.add_hash(&hash, Principal { name, role });
        }
        notes.push(format!(
            "tokens generated on first start; their hashes are in {}",
            path.display()
        ));
        return Ok((store, notes));
    }
    crate::config::create_private_dir(data_dir)?;
    let operator = generate_token();
    let viewer = generate_token();
    let saved = vec![
        ("operator".to_string(), Role::Operator, sha256_hex(&operator)),
        ("viewer".to_string(), Role::Viewer, sha256_hex(&viewer)),
    ];
    write_private(&path, serde_json::to_string_pretty(&saved)?.as_bytes())?;
    store.add_token(
        &operator,
        Principal {
            name: "operator".into(),
            role: Role::Operator,
        },
    );
    store.add_token(
        &viewer,
        Principal {
            name: "viewer".into(),
            role: Role::Viewer,
        },
    );
    let shown = format!("operator token: {operator}\nviewer token:   {viewer}\n");
    if std::io::IsTerminal::is_terminal(&std::io::stdout()) {
        notes.extend(shown.lines().map(String::from));
        notes.push(format!(
            "(shown once; only their hashes are kept, in {})",
            path.display()
        ));
    } else {
        let file = data_dir.join("initial-tokens.txt");
        write_private(&file, shown.as_bytes())?;
        notes.push(format!(
            "tokens generated: read them once from {} (mode 0600), then delete it",
            file.display()
        ));
    }
    Ok((store, notes))
}

/// The data folder: `--data-dir`, the config's `data_dir`, or the platform's.
pub fn data_dir(arg: Option<&Path>, server: &ServerConfig) -> Result<PathBuf> {
    match arg.map(Path::to_path_buf).or_else(|| server.data_dir.clone()) {
        Some(d) => Ok(d),
        None => crate::config::default_data_dir()
            .ok_or_else(|| "no data folder: set --data-dir, `data_dir` in [server], or HOME".into()),
    }
}

pub fn serve(args: &ServeArgs) -> Result<()> {
    // First: every descriptor opened later counts against this limit.
    let open_files = crate::listeners::budget::raise_open_files();
    if open_files.soft > open_files.soft_at_start {
        tracing::info!(
            from = open_files.soft_at_start,
            to = open_files.soft,
            hard = open_files.hard,
            "raised the open-file limit"
        );
    } else {
        tracing::info!(
            soft = open_files.soft,
            hard = open_files.hard,
            "open-file limit (already at the hard limit)"
        );
    }
    let source = ConfigSource::from_arg(args.config.as_deref());
    let robot = load_robot_from(&source)?;
    let mut server = load_server_from(&source)?;
    if let Some(b) = &args.bind {
        server.bind = b.clone();
    }
    let data_dir = data_dir(args.data_dir.as_deref(), &server)?;
    // Before recovery reads it, and held until the process ends.
    let folder = crate::data_folder::DataFolder::lock(&data_dir)?;
    match args.pacing.as_deref() {
        None => {}
        Some("realtime") => server.pacing = Pacing::Realtime,
        Some("fast") => server.pacing = Pacing::Fast,
        Some(other) => return Err(format!("--pacing must be `realtime` or `fast`, not `{other}`").into()),
    }
    let (tokens, notes) = tokens(&server, &data_dir)?;
    let hardware = build_hardware(&source, &robot, &server)?;
    let link_security = hardware.link.security();
    let options = ConsoleOptions {
        control_rate_hz: server.control_rate_hz,
        exec: ExecOptions {
            start_tolerance: server.start_tolerance,
            tool_check_m: server.tool_check_m,
            tool_check_rad: server.tool_check_deg.to_radians(),
            ..ExecOptions::default()
        },
        realtime: server.realtime,
        limits: server.limits,
        control_idle_takeover: Duration::from_secs_f64(server.control_idle_takeover_s.max(0.0)),
        allowed_origins: server.allowed_origins.clone(),
        audit_retention: (server.audit_retention_days > 0.0)
            .then(|| Duration::from_secs_f64(server.audit_retention_days * 86_400.0)),
        access: crate::console::AccessOptions {
            lifetime: server.auth.lifetime(),
            proxy: server.auth.proxy(server.unix_socket.is_some())?,
        },
        mocap_up_axis: match &server.mocap {
            MocapConfig::Natnet(n) => n.up_axis,
            MocapConfig::Ros2(r) => r.up_axis,
            MocapConfig::Sim => Default::default(),
        },
        ..ConsoleOptions::new(robot, data_dir.clone(), tokens)
    };
    let console = Console::new(options, hardware)?;
    for f in console.restore_failures() {
        eprintln!("warning: session {} not restored: {}", f.session, f.reason);
    }
    let grace = Duration::from_secs_f64(server.shutdown_grace_s.max(0.0));
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    runtime.block_on(async move {
        let tls = match &server.tls {
            Some(files) => Some(Tls::load(&files.cert, &files.key).await?),
            None => None,
        };
        // Before anything is served: SIGHUP's default action would end the process.
        reload_on_hangup(tls.clone())?;
        let listener = std::net::TcpListener::bind(&server.bind)
            .map_err(|e| format!("cannot listen on {}: {e}", server.bind))?;
        let addr = listener.local_addr()?;
        let estop_bind = server.estop_bind.clone().unwrap_or_else(|| format!("{}:0", addr.ip()));
        let estop_listener = std::net::TcpListener::bind(&estop_bind)
            .map_err(|e| format!("cannot listen for the e-stop on {estop_bind}: {e}"))?;
        let estop_addr = estop_listener.local_addr()?;
        let split = crate::listeners::budget::split(open_files.soft, &server.connections);
        let console_conns = crate::listeners::Connections::new("console", split.console);
        let estop_conns = crate::listeners::Connections::new("estop", split.estop);
        let state = AppState {
            estop_port: Some(estop_addr.port()),
            tls: tls.is_some(),
            listeners: Some(Arc::new(crate::http::Listeners {
                open_files,
                each: vec![console_conns.clone(), estop_conns.clone()],
            })),
            ..AppState::new(console.clone())
        };
        crate::http::estop::spawn(
            estop_listener,
            state.clone(),
            tls.as_ref().map(Tls::rustls),
            estop_conns,
            server.connections,
        )?;
        let scheme = if tls.is_some() { "https" } else { "http" };
        println!("ILC console listening on {scheme}://{addr}/");
        println!("e-stop listener (its own thread) on {scheme}://{estop_addr}/api/estop");
        match &tls {
            Some(t) => {
                println!("certificate SHA-256 fingerprint: {}", t.fingerprint()?);
                println!("  (compare it with the one the browser shows; `kill -HUP {}` reloads the files)", std::process::id());
            }
            None if !addr.ip().is_loopback() => {
                tracing::warn!("{PLAIN_HTTP_NOTICE}");
                println!("WARNING: {PLAIN_HTTP_NOTICE}");
            }
            None => {}
        }
        println!("sign in with a name and password (`ilc-console user add`), or send `Authorization: Bearer <token>`");
        for n in &notes {
            println!("  {n}");
        }
        println!("config: {}", source.describe());
        println!("sessions are stored in {}", data_dir.display());
        match link_security {
            LinkSecurity::InProcess => {}
            LinkSecurity::Authenticated => println!("{STOP_NOTICE}"),
            LinkSecurity::InsecureNoKey => {
                println!("{STOP_NOTICE}");
                println!("WARNING: {INSECURE_NOTICE}");
            }
            LinkSecurity::UnsecuredDds => {
                println!("{STOP_NOTICE}");
                println!("WARNING: {DDS_NOTICE}");
            }
        }
        println!(
            "connections: at most {} on the console's listener, {} kept for the e-stop's (open-file limit {})",
            split.console, split.estop, open_files.soft
        );
        let handle = axum_server::Handle::new();
        let (unix_state, unix_conns) = (state.clone(), console_conns.clone());
        let http = tokio::spawn(crate::listeners::serve(
            listener,
            tls.as_ref().map(Tls::rustls),
            console_conns,
            server.connections,
            handle.clone(),
            app(state),
        ));
        if let Some(weak) = server.auth.weakness(server.unix_socket.is_some()) {
            tracing::warn!("{weak}");
            println!("WARNING: {weak}");
        }
        #[cfg(unix)]
        if let Some(path) = &server.unix_socket {
            let listener = bind_unix_socket(path)?;
            println!("sign-on proxy socket (mode 0660) on {}", path.display());
            // Shares the console listener's connections: its cap holds for both.
            let router = app(unix_state).layer(axum::Extension(crate::http::FromUnixSocket));
            let conns = unix_conns.clone();
            let limits = server.connections;
            tokio::spawn(async move {
                if let Err(e) =
                    crate::listeners::serve_unix(listener, conns, limits, axum_server::Handle::new(), router).await
                {
                    tracing::error!("the sign-on proxy's socket stopped: {e}");
                }
            });
        }
        let mut signals = Signals::new()?;
        let first = signals.next().await;
        // The robot first: hold, flush the recording and the journal. HTTP
        // stays up meanwhile, so the e-stop keeps answering.
        tracing::warn!(signal = first, "stopping: robot holding, records flushing");
        let c = console.clone();
        let stopped = tokio::task::spawn_blocking(move || c.shutdown(grace.max(Duration::from_secs(10))));
        tokio::select! {
            r = stopped => r?,
            s = signals.next() => exit_now(s),
        }
        handle.graceful_shutdown(Some(grace));
        tokio::select! {
            r = tokio::time::timeout(grace + Duration::from_secs(1), http) => match r {
                Ok(served) => served??,
                Err(_) => tracing::warn!(grace_s = grace.as_secs_f64(), "HTTP requests still open at the deadline; closing"),
            },
            s = signals.next() => exit_now(s),
        }
        drop(folder);
        Ok::<(), Box<dyn std::error::Error + Send + Sync>>(())
    })
}

/// Binds the sign-on proxy's Unix socket, mode 0660: a stale socket file
/// from an earlier run is replaced, anything else at the path is an error.
#[cfg(unix)]
fn bind_unix_socket(path: &Path) -> Result<std::os::unix::net::UnixListener> {
    use std::os::unix::fs::{FileTypeExt, PermissionsExt};
    if let Ok(meta) = std::fs::symlink_metadata(path) {
        if !meta.file_type().is_socket() {
            return Err(format!(
                "[server] unix_socket {}: something other than a socket is there",
                path.display()
            )
            .into());
        }
        std::fs::remove_file(path)?;
    }
    let listener = std::os::unix::net::UnixListener::bind(path)
        .map_err(|e| format!("cannot listen on the Unix socket {}: {e}", path.display()))?;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o660))?;
    Ok(listener)
}

/// Said at start when plain HTTP is served beyond loopback.
pub const PLAIN_HTTP_NOTICE: &str = "serving plain HTTP on a non-loopback address: passwords, tokens and poses cross the network in clear text; set [server.tls] (`ilc-console cert` makes a self-signed certificate)";

/// SIGHUP reads the certificate files again (a renewed certificate) for new
/// connections; open connections, the control thread and a running trial
/// are untouched. A failed reload keeps the old certificate.
fn reload_on_hangup(tls: Option<Tls>) -> Result<()> {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        let mut hup = signal(SignalKind::hangup())?;
        tokio::spawn(async move {
            while hup.recv().await.is_some() {
                match &tls {
                    Some(t) => match t.reload().await {
                        Ok(fingerprint) => {
                            tracing::info!(%fingerprint, "SIGHUP: certificate reloaded for new connections");
                            println!("SIGHUP: certificate reloaded; SHA-256 fingerprint: {fingerprint}");
                        }
                        Err(e) => tracing::error!("SIGHUP: the certificate was not reloaded (the old one stays): {e}"),
                    },
                    None => tracing::info!("SIGHUP: no [server.tls] to reload"),
                }
            }
        });
    }
    #[cfg(not(unix))]
    let _ = tls;
    Ok(())
}

/// A second signal: the robot already had its hold request; exit at once.
fn exit_now(signal: &'static str) -> ! {
    eprintln!("{signal} again: exiting at once");
    std::process::exit(130)
}

/// SIGINT and SIGTERM (systemd, `docker stop`) as one stream.
struct Signals {
    #[cfg(unix)]
    term: tokio::signal::unix::Signal,
    #[cfg(unix)]
    int: tokio::signal::unix::Signal,
}

impl Signals {
    fn new() -> std::io::Result<Signals> {
        #[cfg(unix)]
        {
            use tokio::signal::unix::{SignalKind, signal};
            Ok(Signals {
                term: signal(SignalKind::terminate())?,
                int: signal(SignalKind::interrupt())?,
            })
        }
        #[cfg(not(unix))]
        Ok(Signals {})
    }

    async fn next(&mut self) -> &'static str {
        #[cfg(unix)]
        {
            tokio::select! {
                _ = self.term.recv() => "SIGTERM",
                _ = self.int.recv() => "SIGINT",
            }
        }
        #[cfg(not(unix))]
        {
            let _ = tokio::signal::ctrl_c().await;
            "Ctrl-C"
        }
    }
}

/// "x,y,z,roll,pitch,yaw" as an offset (identity when absent).
fn six(flag: &str, text: Option<&str>) -> Result<Offset> {
    let Some(text) = text else {
        return Ok(Offset::default());
    };
    let v: Vec<f64> = text
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| format!("{flag} must be six numbers \"x,y,z,roll,pitch,yaw\""))?;
    if v.len() != 6 || !v.iter().all(|x| x.is_finite()) {
        return Err(format!("{flag} must be six finite numbers \"x,y,z,roll,pitch,yaw\"").into());
    }
    Ok(Offset {
        xyz: [v[0], v[1], v[2]],
        rpy: [v[3], v[4], v[5]],
    })
}

/// The link key's hex: `--link-key-file`, else `ILC_LINK_KEY`, else
/// `--link-key` (with a warning: the command line is public on the host).
fn link_key_hex(args: &RobotSimArgs) -> Result<Option<String>> {
    if let Some(path) = &args.link_key_file {
        let text = std::fs::read_to_string(path).map_err(|e| format!("--link-key-file {}: {e}", path.display()))?;
        return Ok(Some(text.trim().to_string()));
    }
    if let Ok(hex) = std::env::var("ILC_LINK_KEY")
        && !hex.trim().is_empty()
    {
        return Ok(Some(hex.trim().to_string()));
    }
    if let Some(hex) = &args.link_key {
        eprintln!(
            "warning: --link-key is readable by every local user (/proc/{}/cmdline); use --link-key-file or ILC_LINK_KEY",
            std::process::id()
        );
        return Ok(Some(hex.clone()));
    }
    Ok(None)
}

pub fn robot_sim(args: &RobotSimArgs) -> Result<()> {
    let source = ConfigSource::from_arg(args.config.as_deref());
    let robot = load_robot_from(&source)?;
    let mut sim = load_simulation_from(&source)?;
    sim.payload_kg = payload_for(&robot, &args.payload_task);
    let scenario = Scenario::parse(&args.scenario).ok_or_else(|| {
        format!(
            "--scenario `{}` is not `identified` or `pot-miscalibration`",
            args.scenario
        )
    })?;
    let (link, mocap) = simulate(&robot.model, &sim, scenario, args.seed, 1.0 / 120.0);
    if args.ros2 {
        let discovery = match args.ros2_discovery.as_str() {
            "localhost" => Discovery::Localhost,
            "subnet" => Discovery::Subnet,
            other => return Err(format!("--ros2-discovery must be `localhost` or `subnet`, not `{other}`").into()),
        };
        let participant = Participant::join(&Ros2Config {
            domain_id: args.ros2_domain,
            discovery,
            peers: Vec::new(),
        })?;
        let topics = Ros2Topics {
            pose: args.pose_topic.clone(),
            ..Ros2Topics::default()
        };
        println!(
            "robot-sim: ros2_control robot on DDS {}: {} (forward_command_controller), {} (joint_trajectory_controller), {}, mocap on {}",
            participant.describe(),
            topics.command,
            topics.trajectory,
            topics.state,
            topics.pose
        );
        let joints = robot.model.joints().iter().map(|j| j.name.clone()).collect();
        let stop = Arc::new(AtomicBool::new(false));
        serve_robot_ros2(link, mocap, &participant, joints, &topics, &|| {
            stop.load(Ordering::Relaxed)
        })?;
        return Ok(());
    }
    let natnet = match &args.natnet {
        Some(bind) => Some(NatNetStream {
            bind: bind.clone(),
            version: Version::parse(&args.natnet_version)
                .ok_or_else(|| format!("bad --natnet-version `{}`", args.natnet_version))?,
            rigid_body_id: 1,
            rigid_body_name: args.natnet_rigid_body.clone(),
            multicast: args
                .natnet_multicast
                .as_ref()
                .map(|m| m.parse())
                .transpose()
                .map_err(|_| "bad --natnet-multicast address")?,
            markers_in_tool_m: sim.mocap.markers_in_tool_m.clone(),
            base_from_world: {
                let offset = six("--natnet-base-from-world", args.natnet_base_from_world.as_deref())?;
                let up_axis = match args.natnet_up_axis.as_str() {
                    "y" => UpAxis::Y,
                    "z" => UpAxis::Z,
                    other => return Err(format!("--natnet-up-axis must be `y` or `z`, not `{other}`").into()),
                };
                up_axis.registration(&offset)
            },
            body_from_tool: six("--natnet-body-from-tool", args.natnet_body_from_tool.as_deref())?.pose(),
        }),
        None => None,
    };
    println!(
        "robot-sim: robot link on udp://{}{}",
        args.bind,
        args.natnet
            .as_ref()
            .map(|n| format!(", NatNet {} on udp://{n}", args.natnet_version))
            .unwrap_or_default()
    );
    let key = match (link_key_hex(args)?, args.insecure_no_key) {
        (Some(hex), false) => Some(LinkKey::from_hex(&hex).ok_or("the link key must be hex of at least 16 bytes")?),
        (None, true) => {
            println!("robot-sim: no link key (--insecure-no-key): anyone on this network can command it");
            None
        }
        (None, false) => {
            return Err(
                "robot-sim needs a link key (--link-key-file, or ILC_LINK_KEY; hex, at least 16 bytes) or --insecure-no-key"
                    .into(),
            );
        }
        (Some(_), true) => return Err("a link key and --insecure-no-key contradict each other".into()),
    };
    let stop = Arc::new(AtomicBool::new(false));
    serve_robot(link, mocap, &args.bind, natnet, key, &|| stop.load(Ordering::Relaxed))?;
    Ok(())
}
