//! Warm plot rendering: 1200×800, one panel with three lines of 1200 points,
//! axes, labels, title and legend, on the software adapter.
//! Compare with `python3 benches/matplotlib_plot.py` (the same figure, Agg).

use criterion::{Criterion, criterion_group, criterion_main};
use ilc_plot::{Figure, LineStyle, Panel, Renderer, Series, palette};

pub fn figure() -> Figure {
    let wave = |a: f64, p: f64| {
        (0..1200)
            .map(|i| {
                let t = i as f64 / 120.0;
                [t, a * (0.7 * t + p).sin() + 0.1 * (5.0 * t).cos()]
            })
            .collect::<Vec<_>>()
    };
    let mut fig = Figure::new(1200, 800, 96.0);
    fig.title = "Tracking error".into();
    fig.panels.push(Panel {
        x_label: "time (s)".into(),
        y_label: "error (cm)".into(),
        legend: true,
        series: vec![
            Series::line("reference", wave(1.0, 0.0), palette::BLACK, LineStyle::Solid),
            Series::line("trial 1", wave(1.3, 0.2), palette::BLUE, LineStyle::DashDot),
            Series::line("trial 18", wave(1.02, 0.01), palette::RED, LineStyle::Dashed),
        ],
        ..Default::default()
    });
    fig
}

fn benches(c: &mut Criterion) {
    let r = Renderer::new().expect("an adapter");
    eprintln!("adapter: {}", r.adapter());
    let fig = figure();
    r.render(&fig).unwrap();
    c.bench_function("plot/render_1200x800_3x1200_points", |b| {
        b.iter(|| r.render(&fig).unwrap())
    });
    c.bench_function("plot/render_and_png_1200x800_3x1200_points", |b| {
        b.iter(|| r.render(&fig).unwrap().to_png(96.0))
    });
}

criterion_group!(plots, benches);
criterion_main!(plots);
