//! From a figure to primitives in pixels: panel rectangles, ticks, grid,
//! clipped data lines, legends and text.

use crate::figure::{Color, Figure, LineStyle, Panel};

/// A plot area in pixels (origin top left) and the data range it shows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlotRect {
    pub left: f32,
    pub top: f32,
    pub right: f32,
    pub bottom: f32,
    pub x_range: (f64, f64),
    /// For log axes, the range of log10(y).
    pub y_range: (f64, f64),
    pub y_log: bool,
}

impl PlotRect {
    /// Pixel position of a data point (None for y ≤ 0 on a log axis).
    pub fn to_px(&self, x: f64, y: f64) -> Option<[f32; 2]> {
        let y = if self.y_log {
            if y <= 0.0 {
                return None;
            }
            y.log10()
        } else {
            y
        };
        if !(x.is_finite() && y.is_finite()) {
            return None;
        }
        let (x0, x1) = self.x_range;
        let (y0, y1) = self.y_range;
        let px = self.left as f64 + (x - x0) / (x1 - x0) * (self.right - self.left) as f64;
        let py = self.bottom as f64 - (y - y0) / (y1 - y0) * (self.bottom - self.top) as f64;
        Some([px as f32, py as f32])
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HAlign {
    Left,
    Center,
    Right,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum VAlign {
    Top,
    Middle,
    Bottom,
}

#[derive(Debug, Clone, PartialEq)]
pub struct TextItem {
    pub text: String,
    pub x: f32,
    pub y: f32,
    pub size_px: f32,
    pub h: HAlign,
    pub v: VAlign,
    /// Rotated 90° counter-clockwise (y-axis labels).
    pub vertical: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Prim {
    Polyline {
        points: Vec<[f32; 2]>,
        color: Color,
        width: f32,
        style: LineStyle,
    },
    Disc {
        center: [f32; 2],
        radius: f32,
        color: Color,
    },
    Rect {
        min: [f32; 2],
        max: [f32; 2],
        color: Color,
    },
}

/// Primitives drawn with one scissor rectangle (None: the whole canvas).
#[derive(Debug, Clone, PartialEq)]
pub struct Group {
    pub clip: Option<[u32; 4]>,
    pub prims: Vec<Prim>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    pub width: u32,
    pub height: u32,
    pub groups: Vec<Group>,
    pub texts: Vec<TextItem>,
    pub rects: Vec<PlotRect>,
}

/// "Nice" tick positions (1, 2, 5 × 10ⁿ) covering about `target` intervals.
pub fn nice_ticks(lo: f64, hi: f64, target: usize) -> Vec<f64> {
    if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) || !lo.is_finite() || !hi.is_finite() {
        return vec![lo];
    }
    let raw = (hi - lo) / target.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last)
        .map(|i| i as f64 * step)
        .map(|v| if v.abs() < step * 1e-9 { 0.0 } else { v })
        .collect()
}

fn tick_label(v: f64, step: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    if v.abs() >= 1e5 || v.abs() < 1e-3 {
        return format!("{v:.1e}");
    }
    let decimals = (-step.log10().floor()).max(0.0) as usize;
    format!("{v:.decimals$}")
}

fn data_range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return None;
    }
    if hi - lo < 1e-12 * (1.0 + lo.abs()) {
        let pad = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
        return Some((lo - pad, hi + pad));
    }
    let pad = (hi - lo) * 0.04;
    Some((lo - pad, hi + pad))
}

const GRID: Color = [0.88, 0.88, 0.88, 1.0];
const FRAME: Color = [0.15, 0.15, 0.15, 1.0];

/// Lays a figure out. `measure(text, size)` gives a text's width in pixels.
pub fn layout(fig: &Figure, measure: &dyn Fn(&str, f32) -> f32) -> Scene {
    let s = fig.scale();
    let (w, h) = (fig.width_px as f32, fig.height_px as f32);
    let mut scene = Scene {
        width: fig.width_px,
        height: fig.height_px,
        groups: Vec::new(),
        texts: Vec::new(),
        rects: Vec::new(),
    };
    let title_h = if fig.title.is_empty() { 0.0 } else { 30.0 * s };
    if !fig.title.is_empty() {
        scene.texts.push(TextItem {
            text: fig.title.clone(),
            x: w / 2.0,
            y: 8.0 * s,
            size_px: 16.0 * s,
            h: HAlign::Center,
            v: VAlign::Top,
            vertical: false,
        });
    }
    let rows = fig.rows.max(1);
    let cols = fig.cols.max(1);
    let cell_w = w / cols as f32;
    let cell_h = (h - title_h) / rows as f32;
    let tick_size = 11.0 * s;
    let label_size = 12.5 * s;
    for (i, panel) in fig.panels.iter().enumerate() {
        let (r, c) = (i / cols, i % cols);
        let (cx, cy) = (c as f32 * cell_w, title_h + r as f32 * cell_h);
        let top_pad = if panel.title.is_empty() { 10.0 * s } else { 26.0 * s };
        let mut rect = PlotRect {
            left: cx + 68.0 * s,
            top: cy + top_pad,
            right: cx + cell_w - 14.0 * s,
            bottom: cy + cell_h - 46.0 * s,
            x_range: (0.0, 1.0),
            y_range: (0.0, 1.0),
            y_log: panel.y_log,
        };
        if rect.right - rect.left < 20.0 || rect.bottom - rect.top < 20.0 {
            continue;
        }
        let xs = panel.series.iter().flat_map(|se| se.points.iter().map(|p| p[0]));
        let ys = panel
            .series
            .iter()
            .flat_map(|se| se.points.iter().map(|p| p[1]))
            .filter(|y| !panel.y_log || *y > 0.0)
            .map(|y| if panel.y_log { y.log10() } else { y });
        rect.x_range = panel.x_range.or_else(|| data_range(xs)).unwrap_or((0.0, 1.0));
        rect.y_range = match panel.y_range {
            Some((a, b)) if panel.y_log => (a.max(1e-300).log10(), b.max(1e-300).log10()),
            Some(r) => r,
            None => data_range(ys).unwrap_or((0.0, 1.0)),
        };
        if panel.y_log {
            rect.y_range = (
                rect.y_range.0.floor(),
                rect.y_range.1.ceil().max(rect.y_range.0.floor() + 1.0),
            );
        }
        if panel.equal_aspect {
            let (pw, ph) = ((rect.right - rect.left) as f64, (rect.bottom - rect.top) as f64);
            let (dx, dy) = (rect.x_range.1 - rect.x_range.0, rect.y_range.1 - rect.y_range.0);
            let per_px = (dx / pw).max(dy / ph);
            let (mx, my) = (
                (rect.x_range.0 + rect.x_range.1) / 2.0,
                (rect.y_range.0 + rect.y_range.1) / 2.0,
            );
            rect.x_range = (mx - per_px * pw / 2.0, mx + per_px * pw / 2.0);
            rect.y_range = (my - per_px * ph / 2.0, my + per_px * ph / 2.0);
        }
        panel_scene(&mut scene, panel, &rect, s, tick_size, label_size, measure);
        scene.rects.push(rect);
    }
    scene
}

#[allow(clippy::too_many_arguments)]
fn panel_scene(
    scene: &mut Scene,
    panel: &Panel,
    rect: &PlotRect,
    s: f32,
    tick_size: f32,
    label_size: f32,
    measure: &dyn Fn(&str, f32) -> f32,
) {
    let mut back = Vec::new();
    let line = |a: [f32; 2], b: [f32; 2], color: Color, width: f32| Prim::Polyline {
        points: vec![a, b],
        color,
        width,
        style: LineStyle::Solid,
    };
    // X ticks and grid.
    let xt = nice_ticks(rect.x_range.0, rect.x_range.1, 6);
    let xstep = if xt.len() > 1 { xt[1] - xt[0] } else { 1.0 };
    for &x in &xt {
        let px = rect
            .to_px(
                x,
                if rect.y_log {
                    10f64.powf(rect.y_range.0)
                } else {
                    rect.y_range.0
                },
            )
            .map(|p| p[0])
            .unwrap_or(rect.left);
        back.push(line([px, rect.top], [px, rect.bottom], GRID, 1.0 * s));
        back.push(line([px, rect.bottom], [px, rect.bottom + 5.0 * s], FRAME, 1.0 * s));
        scene.texts.push(TextItem {
            text: tick_label(x, xstep),
            x: px,
            y: rect.bottom + 7.0 * s,
            size_px: tick_size,
            h: HAlign::Center,
            v: VAlign::Top,
            vertical: false,
        });
    }
    // Y ticks and grid (decades on log axes).
    let (yt, ystep): (Vec<f64>, f64) = if rect.y_log {
        let (a, b) = (rect.y_range.0 as i32, rect.y_range.1 as i32);
        let every = (((b - a) as f64) / 6.0).ceil().max(1.0) as i32;
        (
            (a..=b).filter(|k| (k - a) % every == 0).map(|k| k as f64).collect(),
            1.0,
        )
    } else {
        let t = nice_ticks(rect.y_range.0, rect.y_range.1, 5);
        let st = if t.len() > 1 { t[1] - t[0] } else { 1.0 };
        (t, st)
    };
    let mut widest: f32 = 0.0;
    for &y in &yt {
        let py =
            rect.bottom - ((y - rect.y_range.0) / (rect.y_range.1 - rect.y_range.0)) as f32 * (rect.bottom - rect.top);
        back.push(line([rect.left, py], [rect.right, py], GRID, 1.0 * s));
        back.push(line([rect.left - 5.0 * s, py], [rect.left, py], FRAME, 1.0 * s));
        let text = if rect.y_log {
            format!("1e{}", y as i32)
        } else {
            tick_label(y, ystep)
        };
        widest = widest.max(measure(&text, tick_size));
        scene.texts.push(TextItem {
            text,
            x: rect.left - 8.0 * s,
            y: py,
            size_px: tick_size,
            h: HAlign::Right,
            v: VAlign::Middle,
            vertical: false,
        });
    }
    // Frame.
    let (l, t, r, b) = (rect.left, rect.top, rect.right, rect.bottom);
    back.push(Prim::Polyline {
        points: vec![[l, t], [r, t], [r, b], [l, b], [l, t]],
        color: FRAME,
        width: 1.2 * s,
        style: LineStyle::Solid,
    });
    scene.groups.push(Group {
        clip: None,
        prims: back,
    });

    // Data, clipped to the plot area.
    let mut data = Vec::new();
    for se in &panel.series {
        let mut run: Vec<[f32; 2]> = Vec::new();
        for p in &se.points {
            match rect.to_px(p[0], p[1]) {
                Some(px) => {
                    run.push(px);
                    if se.marker_px > 0.0 {
                        data.push(Prim::Disc {
                            center: px,
                            radius: se.marker_px * s / 2.0,
                            color: se.color,
                        });
                    }
                }
                None => {
                    if run.len() > 1 && se.width_px > 0.0 {
                        data.push(Prim::Polyline {
                            points: thin(std::mem::take(&mut run)),
                            color: se.color,
                            width: se.width_px * s,
                            style: se.style,
                        });
                    }
                    run.clear();
                }
            }
        }
        if run.len() > 1 && se.width_px > 0.0 {
            data.push(Prim::Polyline {
                points: thin(run),
                color: se.color,
                width: se.width_px * s,
                style: se.style,
            });
        }
    }
    let clip = [
        l.floor().max(0.0) as u32,
        t.floor().max(0.0) as u32,
        (r - l).ceil() as u32 + 1,
        (b - t).ceil() as u32 + 1,
    ];
    scene.groups.push(Group {
        clip: Some(clip),
        prims: data,
    });

    // Labels and title.
    if !panel.x_label.is_empty() {
        scene.texts.push(TextItem {
            text: panel.x_label.clone(),
            x: (l + r) / 2.0,
            y: b + 24.0 * s,
            size_px: label_size,
            h: HAlign::Center,
            v: VAlign::Top,
            vertical: false,
        });
    }
    if !panel.y_label.is_empty() {
        let x = (l - 10.0 * s - widest).max(label_size * 1.4);
        scene.texts.push(TextItem {
            text: panel.y_label.clone(),
            x,
            y: (t + b) / 2.0,
            size_px: label_size,
            h: HAlign::Center,
            v: VAlign::Bottom,
            vertical: true,
        });
    }
    if !panel.title.is_empty() {
        scene.texts.push(TextItem {
            text: panel.title.clone(),
            x: (l + r) / 2.0,
            y: t - 6.0 * s,
            size_px: 13.5 * s,
            h: HAlign::Center,
            v: VAlign::Bottom,
            vertical: false,
        });
    }
    // Legend, top right inside the axes.
    let entries: Vec<_> = panel
        .series
        .iter()
        .filter(|se| se.in_legend && !se.label.is_empty())
        .collect();
    if panel.legend && !entries.is_empty() {
        let row = 17.0 * s;
        let swatch = 24.0 * s;
        let text_w = entries.iter().map(|e| measure(&e.label, tick_size)).fold(0.0, f32::max);
        let bw = swatch + 14.0 * s + text_w + 8.0 * s;
        let bh = row * entries.len() as f32 + 8.0 * s;
        let (bx, by) = (r - bw - 6.0 * s, t + 6.0 * s);
        let mut prims = vec![
            Prim::Rect {
                min: [bx, by],
                max: [bx + bw, by + bh],
                color: [1.0, 1.0, 1.0, 0.92],
            },
            Prim::Polyline {
                points: vec![[bx, by], [bx + bw, by], [bx + bw, by + bh], [bx, by + bh], [bx, by]],
                color: [0.7, 0.7, 0.7, 1.0],
                width: 1.0 * s,
                style: LineStyle::Solid,
            },
        ];
        for (k, e) in entries.iter().enumerate() {
            let y = by + 4.0 * s + row * (k as f32 + 0.5);
            if e.width_px > 0.0 {
                prims.push(Prim::Polyline {
                    points: vec![[bx + 6.0 * s, y], [bx + 6.0 * s + swatch, y]],
                    color: e.color,
                    width: e.width_px * s,
                    style: e.style,
                });
            }
            if e.marker_px > 0.0 {
                prims.push(Prim::Disc {
                    center: [bx + 6.0 * s + swatch / 2.0, y],
                    radius: e.marker_px * s / 2.0,
                    color: e.color,
                });
            }
            scene.texts.push(TextItem {
                text: e.label.clone(),
                x: bx + swatch + 12.0 * s,
                y,
                size_px: tick_size,
                h: HAlign::Left,
                v: VAlign::Middle,
                vertical: false,
            });
        }
        scene.groups.push(Group { clip: None, prims });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_nice_and_inside() {
        assert_eq!(nice_ticks(0.0, 10.0, 5), vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
        assert_eq!(nice_ticks(-0.13, 0.27, 4), vec![-0.1, 0.0, 0.1, 0.2]);
        assert_eq!(tick_label(0.25, 0.05), "0.25");
        assert_eq!(tick_label(3e-5, 1e-5), "3.0e-5");
    }
}

/// A line's pixel points, thinned to what the pixels can show, so a trial
/// of any length draws with a bounded number of vertices. Where x never
/// goes back (a time series), each pixel column keeps its first and last
/// point and its lowest and highest, in order: a one-sample spike still
/// shows. Elsewhere (a path), no two kept points in a row are within a
/// quarter pixel.
pub fn thin(run: Vec<[f32; 2]>) -> Vec<[f32; 2]> {
    if run.len() < 5 {
        return run;
    }
    if run.windows(2).all(|w| w[1][0] >= w[0][0]) {
        let mut out = Vec::new();
        let mut i = 0;
        while i < run.len() {
            let column = run[i][0].floor();
            let (mut lo, mut hi, mut j) = (i, i, i);
            while j < run.len() && run[j][0].floor() == column {
                if run[j][1] < run[lo][1] {
                    lo = j;
                }
                if run[j][1] > run[hi][1] {
                    hi = j;
                }
                j += 1;
            }
            let mut keep = [i, lo, hi, j - 1];
            keep.sort_unstable();
            let mut last = usize::MAX;
            for k in keep {
                if k != last {
                    out.push(run[k]);
                    last = k;
                }
            }
            i = j;
        }
        out
    } else {
        let mut out = vec![run[0]];
        for &p in &run[1..run.len() - 1] {
            let q = out[out.len() - 1];
            if (p[0] - q[0]).abs() + (p[1] - q[1]).abs() >= 0.25 {
                out.push(p);
            }
        }
        out.push(run[run.len() - 1]);
        out
    }
}

#[cfg(test)]
mod thin_tests {
    use super::thin;

    #[test]
    fn a_long_series_keeps_a_few_points_per_column_and_its_spike() {
        // 72 001 samples (600 s at 120 Hz) across 1000 px, one spike.
        let n = 72_001;
        let run: Vec<[f32; 2]> = (0..n)
            .map(|i| {
                let x = i as f32 * 1000.0 / n as f32;
                [
                    x,
                    if i == 40_000 {
                        900.0
                    } else {
                        100.0 + (i as f32 * 0.01).sin()
                    },
                ]
            })
            .collect();
        let thinned = thin(run.clone());
        assert!(thinned.len() <= 4 * 1001, "{} points", thinned.len());
        assert!(thinned.contains(&run[40_000]), "the spike is kept");
        assert_eq!(thinned[0], run[0]);
        assert_eq!(*thinned.last().unwrap(), run[n - 1]);
        assert!(thinned.windows(2).all(|w| w[1][0] >= w[0][0]), "order kept");
    }

    #[test]
    fn a_path_that_turns_back_keeps_its_ends_and_drops_only_sub_pixel_steps() {
        let run: Vec<[f32; 2]> = (0..10_000)
            .map(|i| {
                let a = i as f32 * 0.001;
                [100.0 + 50.0 * a.cos(), 100.0 + 50.0 * a.sin()]
            })
            .collect();
        let thinned = thin(run.clone());
        assert!(thinned.len() < run.len() / 2, "{} points", thinned.len());
        assert_eq!(thinned[0], run[0]);
        assert_eq!(*thinned.last().unwrap(), run[run.len() - 1]);
        assert!(
            thinned
                .windows(2)
                .all(|w| (w[1][0] - w[0][0]).abs() + (w[1][1] - w[0][1]).abs() < 2.0)
        );
    }
}
