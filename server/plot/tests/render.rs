//! Rendering on the software adapter: lines land where the data says, sizes
//! and resolutions are honoured, and figures match committed references
//! (`UPDATE_REFERENCE=1 cargo test -p ilc-plot` rewrites them).

use std::path::PathBuf;
use std::sync::OnceLock;

use ilc_plot::*;

fn renderer() -> &'static Renderer {
    static R: OnceLock<Renderer> = OnceLock::new();
    R.get_or_init(|| Renderer::new().expect("a software adapter (llvmpipe/lavapipe) is available"))
}

fn reference_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/reference")
        .join(format!("{name}.png"))
}

/// Compares with the committed reference: mean channel difference below 1.5
/// and under 1 % of pixels off by more than 64 (font hinting and rasteriser
/// versions may move a few edge pixels).
pub fn assert_matches_reference(name: &str, img: &Image) {
    let path = reference_path(name);
    if std::env::var_os("UPDATE_REFERENCE").is_some() || !path.exists() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, img.to_png(96.0)).unwrap();
        if std::env::var_os("UPDATE_REFERENCE").is_none() {
            panic!("wrote missing reference {}; commit it and rerun", path.display());
        }
        return;
    }
    let reference = Image::from_png(&std::fs::read(&path).unwrap()).unwrap();
    let (mean, off) = img.difference(&reference, 64).expect("same size as the reference");
    if mean > 1.5 || off > 0.01 {
        let out = std::env::temp_dir().join(format!("{name}-actual.png"));
        std::fs::write(&out, img.to_png(96.0)).unwrap();
        panic!(
            "{name} differs from its reference: mean {mean:.3}, {:.2} % pixels off; actual written to {}",
            off * 100.0,
            out.display()
        );
    }
}

fn darkness(p: [u8; 4]) -> u32 {
    765 - (p[0] as u32 + p[1] as u32 + p[2] as u32)
}

#[test]
fn lines_land_where_the_data_says() {
    let r = renderer();
    let mut fig = Figure::new(400, 300, 96.0);
    fig.panels.push(Panel {
        series: vec![
            Series::line("h", vec![[0.0, 0.25], [1.0, 0.25]], palette::RED, LineStyle::Solid).with_width(3.0),
            Series::line("v", vec![[0.75, 0.0], [0.75, 1.0]], palette::BLUE, LineStyle::Solid).with_width(3.0),
        ],
        x_range: Some((0.0, 1.0)),
        y_range: Some((0.0, 1.0)),
        ..Default::default()
    });
    let img = r.render(&fig).unwrap();
    let rect = r.layout_of(&fig)[0];
    let [hx, hy] = rect.to_px(0.4, 0.25).unwrap();
    let [vx, vy] = rect.to_px(0.75, 0.6).unwrap();
    let red = img.pixel(hx as u32, hy.round() as u32);
    assert!(red[0] > 180 && red[2] < 80, "red line at its y: {red:?}");
    let blue = img.pixel(vx.round() as u32, vy as u32);
    assert!(blue[2] > 150 && blue[0] < 60, "blue line at its x: {blue:?}");
    // Six pixels away from the 3 px line there is only background (or light grid).
    let off = img.pixel(hx as u32, hy.round() as u32 + 6);
    assert!(darkness(off) < 120, "{off:?}");
    // Anti-aliasing: the line's edge has intermediate values.
    let column: Vec<u32> = (hy as u32 - 4..hy as u32 + 5)
        .map(|y| darkness(img.pixel(hx as u32 + 20, y)))
        .collect();
    assert!(
        column.iter().any(|&d| d > 50 && d < 300),
        "no partial coverage at the edge: {column:?}"
    );
}

#[test]
fn size_and_dpi_are_honoured_and_bad_ones_refused() {
    let r = renderer();
    let mut fig = Figure::new(640, 360, 192.0);
    fig.panels.push(Panel {
        title: "t".into(),
        series: vec![Series::line(
            "a",
            vec![[0.0, 0.0], [1.0, 1.0]],
            palette::BLUE,
            LineStyle::Solid,
        )],
        ..Default::default()
    });
    let img = r.render(&fig).unwrap();
    assert_eq!((img.width, img.height), (640, 360));
    let png = img.to_png(192.0);
    let back = Image::from_png(&png).unwrap();
    assert_eq!(back, img);
    fig.width_px = 4;
    assert!(matches!(r.render(&fig), Err(RenderError::BadSize { .. })));
    fig.width_px = 640;
    fig.dpi = 0.0;
    assert!(matches!(r.render(&fig), Err(RenderError::BadDpi(_))));
    assert!(r.adapter().len() > 3);
}

#[test]
fn a_publication_figure_matches_its_reference() {
    let mut fig = Figure::new(900, 500, 96.0);
    fig.title = "Reference figure".into();
    fig.cols = 2;
    let wave = |a: f64, p: f64| {
        (0..600)
            .map(|i| {
                let t = i as f64 / 60.0;
                [t, a * (t + p).sin()]
            })
            .collect::<Vec<_>>()
    };
    fig.panels.push(Panel {
        title: "lines".into(),
        x_label: "time (s)".into(),
        y_label: "error (cm)".into(),
        legend: true,
        series: vec![
            Series::line("reference", wave(1.0, 0.0), palette::BLACK, LineStyle::Solid),
            Series::line("trial 1", wave(1.2, 0.3), palette::BLUE, LineStyle::DashDot),
            Series::line("trial 9", wave(1.02, 0.02), palette::RED, LineStyle::Dashed),
        ],
        ..Default::default()
    });
    fig.panels.push(Panel {
        title: "log axis".into(),
        x_label: "trial".into(),
        y_label: "e_norm".into(),
        y_log: true,
        legend: true,
        series: vec![
            Series::line(
                "e_norm",
                (1..12).map(|i| [i as f64, 0.03 * 0.4f64.powi(i - 1)]).collect(),
                palette::GREEN,
                LineStyle::Solid,
            )
            .with_markers(7.0),
        ],
        ..Default::default()
    });
    assert_matches_reference("publication_figure", &renderer().render(&fig).unwrap());
}
