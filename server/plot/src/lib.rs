//! Headless plot rendering with wgpu.
//!
//! A [`Figure`] (panels of series with axes, labels, title and legend) goes
//! in; an RGBA [`Image`] comes out, ready to encode as PNG. The
//! [`Renderer`] keeps one wgpu device warm between figures and works on a
//! software adapter (Mesa's llvmpipe through GL, or lavapipe through
//! Vulkan); with no adapter at all it fails with a clear message.
//!
//! Lines are drawn as quads with analytic anti-aliasing (coverage from the
//! distance to the centre line), dashes from the distance along the line.
//! Text is rasterised with `ab_glyph` from the Ubuntu Light font that the
//! `epaint_default_fonts` crate ships, into a coverage mask that the GPU
//! composites in the same pass. This crate knows nothing about robots.

mod figure;
mod gpu;
mod image;
mod layout;
mod text;

pub use figure::{Color, Figure, LineStyle, Panel, Series, palette};
pub use gpu::{RenderError, Renderer};
pub use image::Image;
pub use layout::{PlotRect, nice_ticks};
