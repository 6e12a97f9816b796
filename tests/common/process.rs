//! `ilc-console serve` as a child process: started, its addresses read
//! from its first lines, killed when dropped.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::Duration;

pub struct Served {
    pub child: Child,
    /// `http://127.0.0.1:port` (or https).
    pub base: String,
    /// The e-stop listener's `…/api/estop` URL.
    pub estop: String,
    /// Every line it printed so far.
    pub lines: Arc<Mutex<Vec<String>>>,
}

impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The address in a line `serve` prints, if the line is one of them.
pub fn listening(line: &str) -> Option<(&'static str, String)> {
    if let Some(rest) = line.strip_prefix("ILC console listening on ") {
        return Some(("console", rest.trim_end_matches('/').to_string()));
    }
    line.strip_prefix("e-stop listener (its own thread) on ")
        .map(|rest| ("estop", rest.trim().to_string()))
}

/// `ilc-console serve` on an ephemeral loopback port with the humanoid's
/// config, `data` as its data folder and `operator_token` as the operator's
/// token (`ILC_OPERATOR_TOKEN`), logging errors only.
pub fn serve_command(data: &std::path::Path, operator_token: &str) -> Command {
    let mut c = super::console_cli();
    c.args(["serve", "--bind", "127.0.0.1:0", "--config"])
        .arg(super::repo().join("config/humanoid.toml"))
        .arg("--data-dir")
        .arg(data)
        .env("ILC_OPERATOR_TOKEN", operator_token)
        .env("RUST_LOG", "error");
    c
}

/// Starts `command` (an `ilc-console serve …`) and waits for both addresses.
pub fn serve(mut command: Command) -> Served {
    let mut child = command
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("the console starts");
    let stdout = child.stdout.take().unwrap();
    let lines = Arc::new(Mutex::new(Vec::new()));
    let (tx, rx) = std::sync::mpsc::channel();
    {
        let lines = lines.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if let Some(found) = listening(&line) {
                    let _ = tx.send(found);
                }
                lines.lock().unwrap_or_else(|e| e.into_inner()).push(line);
            }
        });
    }
    let (mut base, mut estop) = (None, None);
    while base.is_none() || estop.is_none() {
        match rx.recv_timeout(Duration::from_secs(60)) {
            Ok(("console", a)) => base = Some(a),
            Ok((_, a)) => estop = Some(a),
            Err(_) => {
                let _ = child.kill();
                let out = lines.lock().unwrap().join("\n");
                panic!("the console did not print its addresses within 60 s:\n{out}");
            }
        }
    }
    Served {
        child,
        base: base.unwrap(),
        estop: estop.unwrap(),
        lines,
    }
}

/// Limits the child's open files (soft and hard), as a service manager would.
#[cfg(unix)]
pub fn limit_open_files(command: &mut Command, limit: u64) {
    use std::os::unix::process::CommandExt;
    // SAFETY: only setrlimit, async-signal-safe, between fork and exec.
    unsafe {
        command.pre_exec(move || {
            let r = libc::rlimit {
                rlim_cur: limit as libc::rlim_t,
                rlim_max: limit as libc::rlim_t,
            };
            if libc::setrlimit(libc::RLIMIT_NOFILE, &r) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
}

/// Raises this process's soft open-file limit to its hard one (the test's
/// own sockets), returning the soft limit now.
#[allow(clippy::unnecessary_cast)] // rlim_t is u64 here, not everywhere
pub fn raise_own_open_files() -> u64 {
    let mut r = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit and setrlimit on structs of the right type.
    unsafe {
        libc::getrlimit(libc::RLIMIT_NOFILE, &mut r);
        r.rlim_cur = r.rlim_max;
        libc::setrlimit(libc::RLIMIT_NOFILE, &r);
        libc::getrlimit(libc::RLIMIT_NOFILE, &mut r);
    }
    r.rlim_cur as u64
}
