//! `ilc-console serve`: the config read, the data folder locked, the
//! hardware and the console built, both listeners (and the Unix socket)
//! served, signals and certificate reloads handled.

use super::anyhow_lite::Result;
use super::hardware::{DDS_NOTICE, INSECURE_NOTICE, build_hardware};
use super::tokens::tokens;
use crate::clock::Pacing;
use crate::config::{ConfigSource, MocapConfig, ServerConfig, load_robot_from, load_server_from};
use crate::console::{Console, ConsoleOptions};
use crate::control::ExecOptions;
use crate::http::{AppState, app};
use crate::robot::LinkSecurity;
use crate::tls::Tls;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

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
    #[arg(long, value_enum)]
    pub pacing: Option<Pacing>,
}

/// Said once at start-up on a real robot link (docs/safety.md).
pub const STOP_NOTICE: &str = "The console's stop is a software stop: the robot is told to hold, with power on (a category 2 stop). \
It never replaces the robot's hardware emergency stop, which must be wired and within reach (docs/safety.md).";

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
    if let Some(pacing) = args.pacing {
        server.pacing = pacing;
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
        access: crate::access::AccessOptions {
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
    for f in console.sessions.restore_failures() {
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
