//! The built binary run the way an installed one is: from a temporary
//! directory outside the repository, with no config, its home and data
//! directories pointed at temporary folders.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

struct Place {
    cwd: tempfile::TempDir,
    home: tempfile::TempDir,
}

impl Place {
    fn new() -> Place {
        Place {
            cwd: tempfile::tempdir().unwrap(),
            home: tempfile::tempdir().unwrap(),
        }
    }
    fn command(&self) -> Command {
        let mut c = Command::new(env!("CARGO_BIN_EXE_ilc-console"));
        c.current_dir(self.cwd.path())
            .env("HOME", self.home.path())
            .env_remove("XDG_DATA_HOME")
            .env("RUST_LOG", "warn");
        c
    }
    fn run(&self, args: &[&str]) -> Output {
        crate::common::succeeded(args, self.command().args(args).output().unwrap())
    }
    fn data_dir(&self) -> PathBuf {
        self.home.path().join(".local/share/ilc-console")
    }
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn version_prints_the_version() {
    let p = Place::new();
    let out = p.run(&["--version"]);
    assert_eq!(
        stdout(&out).trim(),
        format!("ilc-console {}", env!("CARGO_PKG_VERSION"))
    );
}

#[test]
fn learn_and_ik_run_outside_the_repository_without_a_config() {
    let p = Place::new();
    p.run(&["learn", "--task", "glass", "--max-trials", "2", "--out", "runs/x"]);
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(p.cwd.path().join("runs/x/summary.json")).unwrap()).unwrap();
    assert_eq!(summary["trials"].as_array().unwrap().len(), 2, "{summary}");
    // The example IK targets, as `init` writes them.
    p.run(&["init", "mine"]);
    p.run(&["ik", "--targets", "mine/ik_targets.csv", "--out", "joints.csv"]);
    let joints = std::fs::read_to_string(p.cwd.path().join("joints.csv")).unwrap();
    assert_eq!(joints.lines().count(), 1202, "a header and 1201 solved samples");
    assert!(joints.lines().skip(1).all(|l| l.contains(",solved,")));
}

#[test]
fn init_writes_an_editable_copy_that_config_accepts_and_refuses_to_overwrite() {
    let p = Place::new();
    let out = p.run(&["init", "robot"]);
    let text = stdout(&out);
    for f in ["robot.toml", "humanoid.urdf", "custom_task.csv", "ik_targets.csv"] {
        assert!(p.cwd.path().join("robot").join(f).exists(), "{f}");
        assert!(text.contains(f), "init names what it wrote: {text}");
    }
    assert!(text.contains("ilc-console serve --config robot/robot.toml"), "{text}");
    // The copy works, with a custom task from the example.
    p.run(&[
        "learn",
        "--config",
        "robot/robot.toml",
        "--task",
        "robot/custom_task.csv",
        "--max-trials",
        "1",
        "--out",
        "runs/custom",
    ]);
    // Nothing is overwritten without --force.
    std::fs::write(p.cwd.path().join("robot/robot.toml"), "# my edits\n").unwrap();
    let refused = p.command().args(["init", "robot"]).output().unwrap();
    assert!(!refused.status.success());
    assert!(String::from_utf8_lossy(&refused.stderr).contains("--force"));
    assert_eq!(
        std::fs::read_to_string(p.cwd.path().join("robot/robot.toml")).unwrap(),
        "# my edits\n"
    );
    p.run(&["init", "robot", "--force"]);
    assert!(
        std::fs::read_to_string(p.cwd.path().join("robot/robot.toml"))
            .unwrap()
            .contains("urdf = \"humanoid.urdf\"")
    );
}

#[test]
fn doctor_reports_each_item() {
    let p = Place::new();
    let out = p.command().arg("doctor").output().unwrap();
    let text = stdout(&out);
    for item in ["config:", "plots:", "real time:", "data folder:"] {
        assert!(text.contains(item), "{item} missing:\n{text}");
    }
    assert!(text.contains("built into this binary"), "{text}");
    assert!(text.contains(&p.data_dir().display().to_string()), "{text}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn serve_runs_outside_the_repository_and_keeps_data_in_the_platform_folder() {
    let p = Place::new();
    let mut child = p
        .command()
        .args(["serve", "--bind", "127.0.0.1:0"])
        .env("ILC_OPERATOR_TOKEN", "anywhere-operator-token")
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let lines = BufReader::new(child.stdout.take().unwrap());
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for l in lines.lines().map_while(Result::ok) {
            let _ = tx.send(l);
        }
    });
    let mut base = None;
    let mut data_line = None;
    while base.is_none() || data_line.is_none() {
        let l = rx.recv_timeout(Duration::from_secs(60)).expect("serve starts");
        if let Some(("console", b)) = crate::common::process::listening(&l) {
            base = Some(b);
        }
        if l.starts_with("sessions are stored in ") {
            data_line = Some(l);
        }
    }
    let base = base.unwrap();
    assert!(
        data_line.unwrap().ends_with(&p.data_dir().display().to_string()),
        "serve names the data folder"
    );
    assert!(p.data_dir().join("journal.db").exists());
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(p.data_dir()).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o700);
    }
    let http = reqwest::Client::new();
    let page = http.get(format!("{base}/")).send().await.unwrap();
    assert_eq!(page.status(), 200);
    let status = http
        .get(format!("{base}/api/status"))
        .bearer_auth("anywhere-operator-token")
        .send()
        .await
        .unwrap();
    assert_eq!(status.status(), 200);
    let robot: serde_json::Value = http
        .get(format!("{base}/api/robot"))
        .bearer_auth("anywhere-operator-token")
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(robot["joints"].as_array().unwrap().len(), 15);
    let _ = child.kill();
    let _ = child.wait();
    assert!(!Path::new(&p.cwd.path().join("config")).exists());
}
