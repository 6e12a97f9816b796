//! The wgpu side: one warm device, two pipelines (shapes, text), offscreen
//! rendering and read-back.

use bytemuck::{Pod, Zeroable};

use crate::figure::{Figure, LineStyle};
use crate::image::Image;
use crate::layout::{Prim, Scene, layout};
use crate::text::TextRasterizer;

#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error(
        "no graphics adapter found (neither a GPU nor a software one): install Mesa's llvmpipe (libegl-mesa0, libgl1-mesa-dri) or lavapipe (mesa-vulkan-drivers); {0}"
    )]
    NoAdapter(String),
    #[error("the graphics device could not be created: {0}")]
    Device(String),
    #[error("figure size {width}×{height} px is outside 16..={max} px")]
    BadSize { width: u32, height: u32, max: u32 },
    #[error("dpi must be between 24 and 1200, got {0}")]
    BadDpi(f32),
    #[error("reading the rendered image back failed: {0}")]
    Readback(String),
    #[error("the figure needs a {bytes}-byte vertex buffer; the device allows {max}")]
    TooComplex { bytes: u64, max: u64 },
    #[error("the graphics device refused the figure: {0}")]
    Validation(String),
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Vertex {
    pos: [f32; 2],
    color: [f32; 4],
    /// across (px from the centre line), half width, along (px), kind (0 line, 1 disc, 2 fill)
    params: [f32; 4],
    /// dash pattern: on, off, on, off (px); all 0 for solid
    dash: [f32; 4],
}

const SHADER: &str = r#"
struct View { size: vec2<f32>, _pad: vec2<f32> };
@group(0) @binding(0) var<uniform> view: View;

struct VsIn {
    @location(0) pos: vec2<f32>,
    @location(1) color: vec4<f32>,
    @location(2) params: vec4<f32>,
    @location(3) dash: vec4<f32>,
};
struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) color: vec4<f32>,
    @location(1) params: vec4<f32>,
    @location(2) dash: vec4<f32>,
};

@vertex
fn vs(v: VsIn) -> VsOut {
    var o: VsOut;
    o.clip = vec4<f32>(v.pos.x / view.size.x * 2.0 - 1.0, 1.0 - v.pos.y / view.size.y * 2.0, 0.0, 1.0);
    o.color = v.color;
    o.params = v.params;
    o.dash = v.dash;
    return o;
}

@fragment
fn fs(i: VsOut) -> @location(0) vec4<f32> {
    var coverage = 1.0;
    let kind = i.params.w;
    if (kind < 0.5) {
        // Anti-aliased line: coverage from the distance to the centre line.
        coverage = clamp(i.params.y + 0.5 - abs(i.params.x), 0.0, 1.0);
        if (i.dash.x > 0.0) {
            let period = i.dash.x + i.dash.y + i.dash.z + i.dash.w;
            let m = i.params.z - floor(i.params.z / period) * period;
            let second = i.dash.x + i.dash.y;
            if ((m > i.dash.x && m < second) || m > second + i.dash.z) { discard; }
        }
    } else if (kind < 1.5) {
        coverage = clamp(i.params.y + 0.5 - length(vec2<f32>(i.params.x, i.params.z)), 0.0, 1.0);
    }
    if (coverage <= 0.0) { discard; }
    return vec4<f32>(i.color.rgb, i.color.a * coverage);
}

@group(0) @binding(1) var mask: texture_2d<f32>;

// Text: quads over each label's box, sampling the coverage mask.
@vertex
fn vs_text(@location(0) pos: vec2<f32>) -> @builtin(position) vec4<f32> {
    return vec4<f32>(pos.x / view.size.x * 2.0 - 1.0, 1.0 - pos.y / view.size.y * 2.0, 0.0, 1.0);
}

@fragment
fn fs_text(@builtin(position) p: vec4<f32>) -> @location(0) vec4<f32> {
    let a = textureLoad(mask, vec2<i32>(floor(p.xy)), 0).r;
    if (a <= 0.0) { discard; }
    return vec4<f32>(0.1, 0.1, 0.12, a);
}
"#;

/// Size-dependent resources, kept between figures of the same size: new
/// textures and buffers are zero-filled by wgpu, which costs more than the
/// drawing itself on a software adapter.
struct Targets {
    size: (u32, u32),
    target: wgpu::Texture,
    mask: wgpu::Texture,
    readback: wgpu::Buffer,
    padded_row: u32,
}

/// A warm wgpu device with the plot pipelines. Create once, render many.
pub struct Renderer {
    targets: std::sync::Mutex<Option<Targets>>,
    device: wgpu::Device,
    queue: wgpu::Queue,
    shapes: wgpu::RenderPipeline,
    text: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    text_rasterizer: TextRasterizer,
    adapter: String,
    max_size: u32,
}

const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

fn dash_pattern(style: LineStyle, width: f32) -> [f32; 4] {
    let w = width.max(1.0);
    match style {
        LineStyle::Solid => [0.0; 4],
        LineStyle::Dashed => [3.0 * w, 2.0 * w, 3.0 * w, 2.0 * w],
        LineStyle::DashDot => [4.5 * w, 1.8 * w, 0.8 * w, 1.8 * w],
        LineStyle::Dotted => [0.8 * w, 1.6 * w, 0.8 * w, 1.6 * w],
    }
}

fn push_quad(
    out: &mut Vec<Vertex>,
    corners: [[f32; 2]; 4],
    local: [[f32; 2]; 4],
    color: [f32; 4],
    half: f32,
    kind: f32,
    dash: [f32; 4],
) {
    let v = |k: usize| Vertex {
        pos: corners[k],
        color,
        params: [local[k][0], half, local[k][1], kind],
        dash,
    };
    out.extend([v(0), v(1), v(2), v(2), v(1), v(3)]);
}

fn tessellate(prims: &[Prim], out: &mut Vec<Vertex>) {
    for p in prims {
        match p {
            Prim::Polyline {
                points,
                color,
                width,
                style,
            } => {
                let half = width / 2.0;
                let ext = half + 1.0;
                let dash = dash_pattern(*style, *width);
                let mut along = 0.0;
                for w in points.windows(2) {
                    let (a, b) = (w[0], w[1]);
                    let d = [b[0] - a[0], b[1] - a[1]];
                    let len = (d[0] * d[0] + d[1] * d[1]).sqrt();
                    if len < 1e-6 {
                        continue;
                    }
                    let u = [d[0] / len, d[1] / len];
                    let n = [-u[1], u[0]];
                    // Extend by the half width so joints overlap instead of notching.
                    let a2 = [a[0] - u[0] * half, a[1] - u[1] * half];
                    let b2 = [b[0] + u[0] * half, b[1] + u[1] * half];
                    let c = |p: [f32; 2], s: f32| [p[0] + n[0] * ext * s, p[1] + n[1] * ext * s];
                    let (s0, s1) = (along - half, along + len + half);
                    push_quad(
                        out,
                        [c(a2, -1.0), c(a2, 1.0), c(b2, -1.0), c(b2, 1.0)],
                        [[-ext, s0], [ext, s0], [-ext, s1], [ext, s1]],
                        *color,
                        half,
                        0.0,
                        dash,
                    );
                    along += len;
                }
            }
            Prim::Disc { center, radius, color } => {
                let e = radius + 1.0;
                let (x, y) = (center[0], center[1]);
                push_quad(
                    out,
                    [[x - e, y - e], [x + e, y - e], [x - e, y + e], [x + e, y + e]],
                    [[-e, -e], [e, -e], [-e, e], [e, e]],
                    *color,
                    *radius,
                    1.0,
                    [0.0; 4],
                );
            }
            Prim::Rect { min, max, color } => {
                push_quad(
                    out,
                    [[min[0], min[1]], [max[0], min[1]], [min[0], max[1]], [max[0], max[1]]],
                    [[0.0; 2]; 4],
                    *color,
                    0.0,
                    2.0,
                    [0.0; 4],
                );
            }
        }
    }
}

impl Renderer {
    /// Finds an adapter (Vulkan or GL; software ones included) and builds the pipelines.
    pub fn new() -> Result<Renderer, RenderError> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends: wgpu::Backends::VULKAN | wgpu::Backends::GL,
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::None,
            force_fallback_adapter: false,
            compatible_surface: None,
            apply_limit_buckets: false,
        }))
        .map_err(|e| RenderError::NoAdapter(e.to_string()))?;
        let info = adapter.get_info();
        let limits = wgpu::Limits::downlevel_webgl2_defaults().using_resolution(adapter.limits());
        let max_size = limits.max_texture_dimension_2d;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("ilc-plot"),
            required_features: wgpu::Features::empty(),
            required_limits: limits,
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| RenderError::Device(e.to_string()))?;
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("plot"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("plot"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: false },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("plot"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let blend = Some(wgpu::BlendState::ALPHA_BLENDING);
        let target = [Some(wgpu::ColorTargetState {
            format: FORMAT,
            blend,
            write_mask: wgpu::ColorWrites::ALL,
        })];
        let attrs = wgpu::vertex_attr_array![0 => Float32x2, 1 => Float32x4, 2 => Float32x4, 3 => Float32x4];
        let shapes = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("shapes"),
            layout: Some(&pipeline_layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs"),
                compilation_options: Default::default(),
                buffers: &[Some(wgpu::VertexBufferLayout {
                    array_stride: std::mem::size_of::<Vertex>() as u64,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &attrs,
                })],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: None,
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs"),
                compilation_options: Default::default(),
                targets: &target,
            }),
            multiview_mask: None,
            cache: None,
        });
        let text = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("text"),
            layout: Some(&pipeline_layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_text"),
                compilation_options: Default::default(),
                buffers: &[Some(wgpu::VertexBufferLayout {
                    array_stride: 8,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &wgpu::vertex_attr_array![0 => Float32x2],
                })],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: None,
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_text"),
                compilation_options: Default::default(),
                targets: &target,
            }),
            multiview_mask: None,
            cache: None,
        });
        Ok(Renderer {
            targets: std::sync::Mutex::new(None),
            device,
            queue,
            shapes,
            text,
            layout,
            text_rasterizer: TextRasterizer::new(),
            adapter: format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type),
            max_size,
        })
    }

    /// Which adapter renders: name, backend and type (e.g. `llvmpipe … (Gl, Cpu)`).
    pub fn adapter(&self) -> &str {
        &self.adapter
    }

    /// The pixel rectangles and data ranges of each panel, as `render` lays them out.
    pub fn layout_of(&self, fig: &Figure) -> Vec<crate::layout::PlotRect> {
        layout(fig, &|t, s| self.text_rasterizer.measure(t, s)).rects
    }

    pub fn render(&self, fig: &Figure) -> Result<Image, RenderError> {
        let (w, h) = (fig.width_px, fig.height_px);
        if !(16..=self.max_size).contains(&w) || !(16..=self.max_size).contains(&h) {
            return Err(RenderError::BadSize {
                width: w,
                height: h,
                max: self.max_size,
            });
        }
        if !(24.0..=1200.0).contains(&fig.dpi) {
            return Err(RenderError::BadDpi(fig.dpi));
        }
        let scene: Scene = layout(fig, &|t, s| self.text_rasterizer.measure(t, s));
        let mut vertices = Vec::new();
        let mut ranges = Vec::new();
        for g in &scene.groups {
            let start = vertices.len() as u32;
            tessellate(&g.prims, &mut vertices);
            ranges.push((g.clip, start..vertices.len() as u32));
        }
        let mut mask = vec![0u8; (w * h) as usize];
        let mut text_quads: Vec<[f32; 2]> = Vec::new();
        for t in &scene.texts {
            if let Some([x0, y0, x1, y1]) = self.text_rasterizer.draw(t, &mut mask, w, h) {
                text_quads.extend([[x0, y0], [x1, y0], [x0, y1], [x0, y1], [x1, y0], [x1, y1]]);
            }
        }
        let d = &self.device;
        let size = wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        };
        let mut cache = self.targets.lock().unwrap_or_else(|e| e.into_inner());
        if cache.as_ref().is_none_or(|t| t.size != (w, h)) {
            let texture = |label, format, usage| {
                d.create_texture(&wgpu::TextureDescriptor {
                    label: Some(label),
                    size,
                    mip_level_count: 1,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format,
                    usage,
                    view_formats: &[],
                })
            };
            let padded_row = w * 4 + (256 - (w * 4) % 256) % 256;
            *cache = Some(Targets {
                size: (w, h),
                target: texture(
                    "figure",
                    FORMAT,
                    wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
                ),
                mask: texture(
                    "text mask",
                    wgpu::TextureFormat::R8Unorm,
                    wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                ),
                readback: d.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("readback"),
                    size: (padded_row * h) as u64,
                    usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                }),
                padded_row,
            });
        }
        let targets = cache.as_ref().expect("just set");
        let (target, mask_tex, readback, padded) =
            (&targets.target, &targets.mask, &targets.readback, targets.padded_row);
        self.queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: mask_tex,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            &mask,
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(w),
                rows_per_image: Some(h),
            },
            size,
        );
        let max = d.limits().max_buffer_size;
        let bytes = (vertices.len().max(text_quads.len()).max(1) * std::mem::size_of::<Vertex>()) as u64;
        if bytes > max {
            return Err(RenderError::TooComplex { bytes, max });
        }
        // Whatever else the device refuses is an error here, never a panic.
        let scope = d.push_error_scope(wgpu::ErrorFilter::Validation);
        let view_buf = d.create_buffer(&wgpu::BufferDescriptor {
            label: Some("view"),
            size: 16,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.queue
            .write_buffer(&view_buf, 0, bytemuck::cast_slice(&[w as f32, h as f32, 0.0, 0.0]));
        let vbuf = d.create_buffer(&wgpu::BufferDescriptor {
            label: Some("vertices"),
            size: (vertices.len().max(1) * std::mem::size_of::<Vertex>()) as u64,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        if !vertices.is_empty() {
            self.queue.write_buffer(&vbuf, 0, bytemuck::cast_slice(&vertices));
        }
        let tbuf = d.create_buffer(&wgpu::BufferDescriptor {
            label: Some("text quads"),
            size: (text_quads.len().max(1) * 8) as u64,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        if !text_quads.is_empty() {
            self.queue.write_buffer(&tbuf, 0, bytemuck::cast_slice(&text_quads));
        }
        let mask_view = mask_tex.create_view(&Default::default());
        let bind = d.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("plot"),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: view_buf.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&mask_view),
                },
            ],
        });
        let target_view = target.create_view(&Default::default());
        let mut enc = d.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("figure") });
        {
            let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("figure"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &target_view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color::WHITE),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, &bind, &[]);
            pass.set_pipeline(&self.shapes);
            pass.set_vertex_buffer(0, vbuf.slice(..));
            for (clip, range) in ranges {
                if range.is_empty() {
                    continue;
                }
                match clip {
                    Some([x, y, cw, ch]) => {
                        let x = x.min(w - 1);
                        let y = y.min(h - 1);
                        pass.set_scissor_rect(x, y, cw.min(w - x).max(1), ch.min(h - y).max(1));
                    }
                    None => pass.set_scissor_rect(0, 0, w, h),
                }
                pass.draw(range, 0..1);
            }
            pass.set_scissor_rect(0, 0, w, h);
            if !text_quads.is_empty() {
                pass.set_pipeline(&self.text);
                pass.set_vertex_buffer(0, tbuf.slice(..));
                pass.draw(0..text_quads.len() as u32, 0..1);
            }
        }
        enc.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: target,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(padded),
                    rows_per_image: Some(h),
                },
            },
            size,
        );
        self.queue.submit([enc.finish()]);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(RenderError::Validation(e.to_string()));
        }
        let slice = readback.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        d.poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        rx.recv()
            .map_err(|e| RenderError::Readback(e.to_string()))?
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        let data = slice
            .get_mapped_range()
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        let mut rgba = Vec::with_capacity((w * h * 4) as usize);
        for row in 0..h {
            let start = (row * padded) as usize;
            rgba.extend_from_slice(&data[start..start + (w * 4) as usize]);
        }
        drop(data);
        readback.unmap();

        Ok(Image {
            width: w,
            height: h,
            rgba,
        })
    }
}
