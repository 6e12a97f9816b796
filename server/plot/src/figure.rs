//! What to draw: figures, panels, series.

/// Linear RGBA in 0..1.
pub type Color = [f32; 4];

/// Colours that stay distinguishable in print and for most colour-blind readers.
pub mod palette {
    use super::Color;
    pub const BLACK: Color = [0.0, 0.0, 0.0, 1.0];
    pub const BLUE: Color = [0.0, 0.447, 0.698, 1.0];
    pub const RED: Color = [0.835, 0.369, 0.0, 1.0];
    pub const GREEN: Color = [0.0, 0.62, 0.451, 1.0];
    pub const PURPLE: Color = [0.8, 0.475, 0.655, 1.0];
    pub const SKY: Color = [0.337, 0.706, 0.914, 1.0];
    pub const ORANGE: Color = [0.902, 0.624, 0.0, 1.0];
    pub const GREY: Color = [0.55, 0.55, 0.55, 1.0];
    /// Cycle for many series (joints).
    pub const CYCLE: [Color; 7] = [BLUE, RED, GREEN, PURPLE, SKY, ORANGE, BLACK];
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LineStyle {
    Solid,
    Dashed,
    DashDot,
    Dotted,
}

/// One line (and optionally its markers) in a panel.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub label: String,
    /// Data coordinates `[x, y]`; non-finite points break the line.
    pub points: Vec<[f64; 2]>,
    pub color: Color,
    /// Line width at 96 dpi (px); 0 draws markers only.
    pub width_px: f32,
    pub style: LineStyle,
    /// Disc markers of this diameter at 96 dpi (px), 0 for none.
    pub marker_px: f32,
    /// Shown in the legend.
    pub in_legend: bool,
}

impl Series {
    pub fn line(label: impl Into<String>, points: Vec<[f64; 2]>, color: Color, style: LineStyle) -> Series {
        Series {
            label: label.into(),
            points,
            color,
            width_px: 1.6,
            style,
            marker_px: 0.0,
            in_legend: true,
        }
    }
    pub fn with_markers(mut self, diameter_px: f32) -> Series {
        self.marker_px = diameter_px;
        self
    }
    pub fn with_width(mut self, width_px: f32) -> Series {
        self.width_px = width_px;
        self
    }
    pub fn unlisted(mut self) -> Series {
        self.in_legend = false;
        self
    }
}

/// One set of axes.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    pub x_range: Option<(f64, f64)>,
    pub y_range: Option<(f64, f64)>,
    pub y_log: bool,
    /// Same scale on both axes (paths in space).
    pub equal_aspect: bool,
    pub legend: bool,
}

/// A figure: panels on a grid, an optional title, a size and a resolution.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    pub width_px: u32,
    pub height_px: u32,
    /// 96 is 1:1; 192 doubles every line width and font size.
    pub dpi: f32,
    pub title: String,
    pub rows: usize,
    pub cols: usize,
    pub panels: Vec<Panel>,
}

impl Figure {
    pub fn new(width_px: u32, height_px: u32, dpi: f32) -> Figure {
        Figure {
            width_px,
            height_px,
            dpi,
            title: String::new(),
            rows: 1,
            cols: 1,
            panels: Vec::new(),
        }
    }
    pub fn scale(&self) -> f32 {
        self.dpi / 96.0
    }
}
