//! Rendered images and PNG encoding.

/// 8-bit RGBA, rows top to bottom, no padding.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub rgba: Vec<u8>,
}

impl Image {
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 4] {
        let i = ((y * self.width + x) * 4) as usize;
        [self.rgba[i], self.rgba[i + 1], self.rgba[i + 2], self.rgba[i + 3]]
    }

    /// PNG with a pHYs chunk carrying `dpi`.
    pub fn to_png(&self, dpi: f32) -> Vec<u8> {
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, self.width, self.height);
            enc.set_color(png::ColorType::Rgba);
            enc.set_depth(png::BitDepth::Eight);
            // Plots are flat colour: fast deflate with the Sub filter is small enough.
            enc.set_compression(png::Compression::Fast);
            let ppm = (dpi / 0.0254).round() as u32;
            enc.set_pixel_dims(Some(png::PixelDimensions {
                xppu: ppm,
                yppu: ppm,
                unit: png::Unit::Meter,
            }));
            let mut w = enc.write_header().expect("in-memory PNG header");
            w.write_image_data(&self.rgba).expect("in-memory PNG data");
        }
        out
    }

    /// Decodes an 8-bit RGBA or RGB PNG (for comparing against references).
    pub fn from_png(bytes: &[u8]) -> Result<Image, String> {
        let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
        let mut reader = decoder.read_info().map_err(|e| e.to_string())?;
        let mut buf = vec![0; reader.output_buffer_size().ok_or("PNG too large")?];
        let info = reader.next_frame(&mut buf).map_err(|e| e.to_string())?;
        let rgba = match info.color_type {
            png::ColorType::Rgba => buf[..info.buffer_size()].to_vec(),
            png::ColorType::Rgb => buf[..info.buffer_size()]
                .chunks(3)
                .flat_map(|c| [c[0], c[1], c[2], 255])
                .collect(),
            other => return Err(format!("unsupported PNG colour type {other:?}")),
        };
        Ok(Image {
            width: info.width,
            height: info.height,
            rgba,
        })
    }

    /// Mean absolute channel difference (0..255) and the fraction of pixels
    /// differing by more than `threshold` in any channel.
    pub fn difference(&self, other: &Image, threshold: u8) -> Option<(f64, f64)> {
        if self.width != other.width || self.height != other.height {
            return None;
        }
        let mut sum = 0u64;
        let mut off = 0usize;
        for (a, b) in self.rgba.chunks(4).zip(other.rgba.chunks(4)) {
            let d = a.iter().zip(b).map(|(x, y)| x.abs_diff(*y)).max().unwrap_or(0);
            sum += a.iter().zip(b).map(|(x, y)| u64::from(x.abs_diff(*y))).sum::<u64>();
            if d > threshold {
                off += 1;
            }
        }
        let n = (self.width * self.height) as f64;
        Some((sum as f64 / (n * 4.0), off as f64 / n))
    }
}
