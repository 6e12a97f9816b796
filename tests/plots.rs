//! Every plot type and the session report, from a real (simulated) session,
//! against committed reference images (`UPDATE_REFERENCE=1` rewrites them).

use crate::common;

use std::path::PathBuf;

use axum::body::Body;
use axum::http::{Request, StatusCode};
use common::server::*;
use ilc_console::access::{Principal, Role};
use ilc_console::console::Console;
use ilc_console::http::{AppState, app};
use ilc_plot::Image;
use tower::ServiceExt;

fn run_session(console: &std::sync::Arc<Console>, trials: usize) -> u64 {
    run_task(console, "glass", trials)
}

fn run_task(console: &std::sync::Arc<Console>, task: &str, trials: usize) -> u64 {
    let op = Principal {
        name: "alice".into(),
        role: Role::Operator,
    };
    console.access.take_control(&op, None).unwrap();
    let req = serde_json::from_value(serde_json::json!({"task": task, "max_trials": trials})).unwrap();
    let id = console.create_session(&op, req).unwrap().id;
    for _ in 0..trials {
        let preview = console.plan(&op, id).unwrap();
        console.approve(&op, id, Some(&preview.plan_id), false).unwrap();
        console.wait_idle();
    }
    id.0
}

async fn get(router: &axum::Router, uri: &str) -> (StatusCode, Vec<u8>, String) {
    let req = Request::builder()
        .uri(uri)
        .header("authorization", format!("Bearer {VIEWER}"))
        .body(Body::empty())
        .unwrap();
    let resp = router.clone().oneshot(req).await.unwrap();
    let status = resp.status();
    let ct = resp
        .headers()
        .get("content-type")
        .map(|v| v.to_str().unwrap().to_string())
        .unwrap_or_default();
    (
        status,
        axum::body::to_bytes(resp.into_body(), 1 << 28).await.unwrap().to_vec(),
        ct,
    )
}

fn check_reference(name: &str, img: &Image) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/reference")
        .join(format!("{name}.png"));
    if std::env::var_os("UPDATE_REFERENCE").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, img.to_png(96.0)).unwrap();
        return;
    }
    let reference = Image::from_png(
        &std::fs::read(&path).unwrap_or_else(|_| panic!("missing {}; run with UPDATE_REFERENCE=1", path.display())),
    )
    .unwrap();
    let (mean, off) = img.difference(&reference, 64).expect("same size");
    if mean > 1.5 || off > 0.01 {
        let out = std::env::temp_dir().join(format!("{name}-actual.png"));
        std::fs::write(&out, img.to_png(96.0)).unwrap();
        panic!(
            "{name}: mean difference {mean:.3}, {:.2} % pixels off (actual in {})",
            off * 100.0,
            out.display()
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_plot_type_renders_as_png_and_matches_its_reference() {
    let dir = tempfile::tempdir().unwrap();
    let console = console(dir.path());
    let c = console.clone();
    let id = tokio::task::spawn_blocking(move || run_session(&c, 3)).await.unwrap();
    let router = app(AppState::new(console));
    for kind in [
        "path",
        "path-xy",
        "path-xz",
        "path-yz",
        "convergence",
        "errors",
        "joints",
    ] {
        let (s, png, ct) = get(
            &router,
            &format!("/api/sessions/{id}/plots/{kind}.png?width=900&height=600"),
        )
        .await;
        assert_eq!(s, StatusCode::OK, "{kind}: {}", String::from_utf8_lossy(&png));
        assert_eq!(ct, "image/png");
        let img = Image::from_png(&png).unwrap();
        assert_eq!((img.width, img.height), (900, 600));
        check_reference(&format!("plot-{kind}"), &img);
    }
    // Sizes and resolutions are selectable; bad ones are refused.
    let (s, png, _) = get(
        &router,
        &format!("/api/sessions/{id}/plots/convergence.png?width=400&height=300&dpi=192&trial=2"),
    )
    .await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(Image::from_png(&png).unwrap().width, 400);
    assert_eq!(
        get(&router, &format!("/api/sessions/{id}/plots/convergence.png?width=9"))
            .await
            .0,
        StatusCode::UNPROCESSABLE_ENTITY
    );
    assert_eq!(
        get(&router, &format!("/api/sessions/{id}/plots/pie.png")).await.0,
        StatusCode::NOT_FOUND
    );
    assert_eq!(
        get(&router, &format!("/api/sessions/{id}/plots/convergence.png?trial=9"))
            .await
            .0,
        StatusCode::NOT_FOUND
    );
    assert_eq!(
        get(&router, &format!("/api/sessions/{id}/plots/convergence.png?colour=red"))
            .await
            .0,
        StatusCode::BAD_REQUEST
    );
}

/// `<time datetime="2026-12-14T09:30:05Z">` somewhere in the page.
fn regex_like_iso(html: &str) -> bool {
    html.split("<time datetime=\"").skip(1).any(|rest| {
        let t: Vec<char> = rest.chars().take(20).collect();
        t.len() == 20 && t[4] == '-' && t[7] == '-' && t[10] == 'T' && t[13] == ':' && t[16] == ':' && t[19] == 'Z'
    })
}

/// The writing task's figure eight lies in the y–z plane: in x–y it is a
/// line, in its own plane the eight (its width along y, its height along z).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_writing_task_is_drawn_in_its_own_plane() {
    let dir = tempfile::tempdir().unwrap();
    let console = console(dir.path());
    let c = console.clone();
    let id = tokio::task::spawn_blocking(move || run_task(&c, "lemniscate", 2))
        .await
        .unwrap();
    let router = app(AppState::new(console));
    let (s, png, _) = get(
        &router,
        &format!("/api/sessions/{id}/plots/path.png?width=900&height=600"),
    )
    .await;
    assert_eq!(s, StatusCode::OK);
    let img = Image::from_png(&png).unwrap();
    check_reference("plot-path-lemniscate", &img);
    // Dark (reference) pixels in the left panel span a wide, tall region:
    // the eight, not a line.
    let (mut x0, mut x1, mut y0, mut y1) = (u32::MAX, 0, u32::MAX, 0);
    for y in 60..560 {
        for x in 60..440 {
            let [r, g, b, _] = img.pixel(x, y);
            if r < 60 && g < 60 && b < 60 {
                (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
            }
        }
    }
    assert!(
        x1 > x0 + 200 && y1 > y0 + 80,
        "reference spans x {x0}..{x1}, y {y0}..{y1}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_report_is_self_contained_and_the_bundle_holds_everything() {
    let dir = tempfile::tempdir().unwrap();
    let console = console(dir.path());
    let c = console.clone();
    let id = tokio::task::spawn_blocking(move || run_session(&c, 2)).await.unwrap();
    let router = app(AppState::new(console));
    let (s, html, ct) = get(&router, &format!("/api/sessions/{id}/report.html")).await;
    assert_eq!(s, StatusCode::OK);
    assert!(ct.starts_with("text/html"));
    let html = String::from_utf8(html).unwrap();
    assert_eq!(html.matches("<img ").count(), 7, "seven plots embedded");
    assert_eq!(html.matches("data:image/png;base64,").count(), 7);
    // The report leads with the task plane, and its header says when in ISO 8601.
    let first = html.find("<img ").unwrap();
    assert!(
        html[first..].starts_with("<img alt=\"Tool path in the task's plane\""),
        "{}",
        &html[first..first + 80]
    );
    assert!(regex_like_iso(&html), "no ISO 8601 creation time");
    assert!(!html.contains("src=\"http"), "no external resources");
    assert!(html.contains("id=\"trials\"") && html.contains("<td>alice</td>"));
    assert!(html.contains("@media print"));
    let (s, zip, _) = get(&router, &format!("/api/sessions/{id}/bundle.zip")).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(&zip[..4], b"PK\x03\x04");
    // A real archive, entry for entry, the recordings byte for byte.
    let mut archive = zip::ZipArchive::new(std::io::Cursor::new(zip)).expect("a valid ZIP");
    let mut names: Vec<String> = archive.file_names().map(|n| n.unwrap().to_string()).collect();
    names.sort();
    assert_eq!(
        names,
        [
            "foxglove-layout.json",
            "learned_command.csv",
            "report.html",
            "summary.json",
            "trials/trial-001.mcap",
            "trials/trial-002.mcap",
        ]
    );
    // The layout opens the 3D, plot and log panels on topics the recordings have.
    let mut layout = String::new();
    std::io::Read::read_to_string(&mut archive.by_name("foxglove-layout.json").unwrap(), &mut layout).unwrap();
    let layout: serde_json::Value = serde_json::from_str(&layout).unwrap();
    let panels = layout["configById"].as_object().unwrap();
    for kind in ["3D!", "Plot!", "RosOut!"] {
        assert!(panels.keys().any(|k| k.starts_with(kind)), "no {kind} panel");
    }
    assert_eq!(
        layout["configById"]["3D!robot"]["layers"]["robot"]["topic"],
        "/robot_description"
    );
    assert_eq!(layout["configById"]["RosOut!log"]["topicToRender"], "/log");
    for trial in [1, 2] {
        let mut inside = Vec::new();
        std::io::Read::read_to_end(
            &mut archive.by_name(&format!("trials/trial-{trial:03}.mcap")).unwrap(),
            &mut inside,
        )
        .unwrap();
        let on_disk = std::fs::read(dir.path().join(format!("sessions/{id:06}/trial-{trial:03}.mcap"))).unwrap();
        assert_eq!(inside, on_disk, "trial {trial}'s recording");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_comparison_overlay_matches_its_reference() {
    let dir = tempfile::tempdir().unwrap();
    let console = console(dir.path());
    let c = console.clone();
    let (a, b) = tokio::task::spawn_blocking(move || (run_session(&c, 3), run_session(&c, 2)))
        .await
        .unwrap();
    let router = app(AppState::new(console));
    let (s, png, ct) = get(
        &router,
        &format!("/api/compare/convergence.png?sessions={a},{b}&target=0.001"),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{}", String::from_utf8_lossy(&png));
    assert_eq!(ct, "image/png");
    let img = Image::from_png(&png).unwrap();
    assert_eq!((img.width, img.height), (1100, 620));
    check_reference("plot-comparison", &img);
}

/// Every plot of the longest trial the bounds allow (600 s at 120 Hz,
/// 72 001 samples of 15 joints) renders, at the size the report uses.
#[test]
fn every_plot_of_a_trial_at_the_duration_bound_renders() {
    use ilc_console::plots::{PlotData, PlotKind, figure};
    use ilc_core::kinematics::Pose;
    use ilc_core::nalgebra::{Translation3, UnitQuaternion};
    let robot = common::humanoid();
    let n = 72_001;
    let pose = |i: usize, wobble: f64| {
        let t = i as f64 / 120.0;
        Pose::from_parts(
            Translation3::new(
                0.45,
                -0.22 + 0.15 * (t * 0.7).sin(),
                1.3 + 0.07 * (t * 1.4).sin() + wobble,
            ),
            UnitQuaternion::identity(),
        )
    };
    let reference: Vec<Pose> = (0..n).map(|i| pose(i, 0.0)).collect();
    let measured: Vec<Pose> = (0..n).map(|i| pose(i, 1e-3 * ((i % 97) as f64 / 97.0))).collect();
    let joints = robot.model.dof();
    let command: Vec<Vec<f64>> = (0..n)
        .map(|i| {
            (0..joints)
                .map(|k| 0.1 * ((i as f64 / 500.0) + k as f64).sin())
                .collect()
        })
        .collect();
    let data = PlotData {
        sample_period_s: 1.0 / 120.0,
        reference,
        first: Some((1, measured.clone())),
        latest: Some((2, measured)),
        e_norms: vec![(1, 1e-3), (2, 1e-4)],
        command: Some((2, command)),
        joint_names: robot.model.joint_names().map(String::from).collect(),
        limits: robot.model.joints().iter().map(|j| (j.lower, j.upper)).collect(),
    };
    let renderer = ilc_plot::Renderer::new().expect("a graphics adapter (llvmpipe) for the plot tests");
    for kind in PlotKind::ALL {
        let height = if kind == PlotKind::Joints { 900 } else { 620 };
        let img = renderer
            .render(&figure(kind, &data, 1100, height, 96.0))
            .unwrap_or_else(|e| panic!("{} did not render: {e}", kind.name()));
        assert_eq!((img.width, img.height), (1100, height));
    }
}
