//! Text rasterised on the CPU into a coverage mask the GPU composites.

use ab_glyph::{Font, FontRef, PxScale, ScaleFont};

use crate::layout::{HAlign, TextItem, VAlign};

pub struct TextRasterizer {
    font: FontRef<'static>,
}

impl TextRasterizer {
    pub fn new() -> TextRasterizer {
        let font = FontRef::try_from_slice(epaint_default_fonts::UBUNTU_LIGHT).expect("the bundled font parses");
        TextRasterizer { font }
    }

    pub fn measure(&self, text: &str, size_px: f32) -> f32 {
        let f = self.font.as_scaled(PxScale::from(size_px));
        let mut w = 0.0;
        let mut prev = None;
        for c in text.chars() {
            let id = f.glyph_id(c);
            if let Some(p) = prev {
                w += f.kern(p, id);
            }
            w += f.h_advance(id);
            prev = Some(id);
        }
        w
    }

    /// Draws `item` into `mask` (`width` × `height`, one byte per pixel,
    /// max-combined) and returns the pixel box it touched, if any.
    pub fn draw(&self, item: &TextItem, mask: &mut [u8], width: u32, height: u32) -> Option<[f32; 4]> {
        let mut touched = [f32::INFINITY, f32::INFINITY, f32::NEG_INFINITY, f32::NEG_INFINITY];
        let f = self.font.as_scaled(PxScale::from(item.size_px));
        let text_w = self.measure(&item.text, item.size_px);
        let ascent = f.ascent();
        let line_h = ascent - f.descent();
        // Offsets of the text box's top-left corner from the anchor, in text coordinates.
        let dx = match item.h {
            HAlign::Left => 0.0,
            HAlign::Center => -text_w / 2.0,
            HAlign::Right => -text_w,
        };
        let dy = match item.v {
            VAlign::Top => 0.0,
            VAlign::Middle => -line_h / 2.0,
            VAlign::Bottom => -line_h,
        };
        let mut caret = 0.0;
        let mut prev = None;
        for c in item.text.chars() {
            let id = f.glyph_id(c);
            if let Some(p) = prev {
                caret += f.kern(p, id);
            }
            let glyph = id.with_scale_and_position(PxScale::from(item.size_px), ab_glyph::point(caret, ascent));
            caret += f.h_advance(id);
            prev = Some(id);
            let Some(outlined) = self.font.outline_glyph(glyph) else {
                continue;
            };
            let bounds = outlined.px_bounds();
            outlined.draw(|gx, gy, coverage| {
                // Position in the unrotated text box.
                let tx = bounds.min.x + gx as f32 + dx;
                let ty = bounds.min.y + gy as f32 + dy;
                let (px, py) = if item.vertical {
                    (item.x + ty, item.y - tx)
                } else {
                    (item.x + tx, item.y + ty)
                };
                let (px, py) = (px.round() as i64, py.round() as i64);
                if px >= 0 && py >= 0 && (px as u32) < width && (py as u32) < height {
                    let i = py as usize * width as usize + px as usize;
                    let v = (coverage.clamp(0.0, 1.0) * 255.0).round() as u8;
                    mask[i] = mask[i].max(v);
                    touched = [
                        touched[0].min(px as f32),
                        touched[1].min(py as f32),
                        touched[2].max(px as f32 + 1.0),
                        touched[3].max(py as f32 + 1.0),
                    ];
                }
            });
        }
        touched[0].is_finite().then_some(touched)
    }
}
