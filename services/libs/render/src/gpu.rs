//! The wgpu side: one device, one pipeline, and a few render slots (colour + depth targets,
//! instance and uniform buffers, a readback buffer) so that the next view renders while the
//! previous one is read back and encoded.
//!
//! Both eyes go into one side-by-side colour target in one render pass, the left eye in the
//! left half, through two viewports.

use crate::RenderError;
use crate::geometry::{Mesh, Primitive, Vertex};
use crate::scene_model::{Instance, Instances};
use nalgebra::Matrix4;
use std::num::NonZeroU64;
use std::time::Duration;

/// Uniform blocks are placed at this stride: the largest alignment wgpu allows a device to ask.
const UNIFORM_STRIDE: u64 = 256;
/// Bytes of one eye's uniform block (a 4×4 matrix and two vectors).
const UNIFORM_BYTES: u64 = 96;
const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Sky colour (linear RGB) where nothing is drawn.
pub const SKY_RGB: [f64; 3] = [0.62, 0.74, 0.86];
/// Unit vector towards the key light in the world frame: normalize(1, 2, 3), from above.
const TO_LIGHT: [f32; 3] = [0.267_261_24, 0.534_522_5, 0.801_783_7];
/// Unit vector towards the fill light: normalize(-3, -1.5, 1), low from the other side, so
/// that faces turned from the key light keep their shape.
const TO_FILL: [f32; 3] = [-0.857_142_9, -0.428_571_43, 0.285_714_3];

/// The brightness factor the shader gives a surface of world normal `normal` (unit).
pub fn shade(normal: [f64; 3]) -> f64 {
    let dot = |l: [f32; 3]| {
        (0..3)
            .map(|k| normal[k] * f64::from(l[k]))
            .sum::<f64>()
            .max(0.0)
    };
    0.3 + 0.55 * dot(TO_LIGHT) + 0.25 * dot(TO_FILL)
}
/// Longest wait for the device before a frame is given up.
const DEVICE_TIMEOUT: Duration = Duration::from_secs(20);

struct Slot {
    _color: wgpu::Texture,
    color_view: wgpu::TextureView,
    _depth: wgpu::Texture,
    depth_view: wgpu::TextureView,
    readback: wgpu::Buffer,
    instances: wgpu::Buffer,
    instance_capacity: u64,
    uniforms: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    submitted: Option<wgpu::SubmissionIndex>,
}

struct GpuMesh {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    index_count: u32,
}

/// A headless side-by-side stereo rasteriser.
pub struct Gpu {
    device: wgpu::Device,
    queue: wgpu::Queue,
    pipeline: wgpu::RenderPipeline,
    bind_group_layout: wgpu::BindGroupLayout,
    meshes: Vec<GpuMesh>,
    slots: Vec<Slot>,
    eye_width_px: u32,
    height_px: u32,
    padded_row_bytes: u32,
    adapter: String,
    sky_rgb: [f64; 3],
}

impl std::fmt::Debug for Gpu {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Gpu")
            .field("adapter", &self.adapter)
            .field("eye_width_px", &self.eye_width_px)
            .field("height_px", &self.height_px)
            .field("slots", &self.slots.len())
            .finish()
    }
}

impl Gpu {
    /// Opens the first Vulkan adapter (a GPU if there is one, else lavapipe) with `slots`
    /// render slots of `eye_width_px`×`height_px` per eye.
    pub fn new(eye_width_px: u32, height_px: u32, slots: usize) -> Result<Self, RenderError> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = wgpu::Backends::VULKAN;
        // No validation layers: they are not installed in CI and cost a lot per draw.
        desc.flags = wgpu::InstanceFlags::empty();
        let instance = wgpu::Instance::new(desc);
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            apply_limit_buckets: false,
        }))
        .map_err(|e| RenderError::NoAdapter(e.to_string()))?;
        let info = adapter.get_info();
        let adapter_name = format!("{} ({:?}, {:?})", info.name, info.device_type, info.backend);
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("mate-render"),
            required_features: wgpu::Features::empty(),
            required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
            ..Default::default()
        }))
        .map_err(|e| RenderError::Device(e.to_string()))?;
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("mate-render shader"),
            source: wgpu::ShaderSource::Wgsl(include_str!("shader.wgsl").into()),
        });
        let bind_group_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("eye"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: true,
                    min_binding_size: NonZeroU64::new(UNIFORM_BYTES),
                },
                count: None,
            }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("mate-render layout"),
            bind_group_layouts: &[Some(&bind_group_layout)],
            immediate_size: 0,
        });
        let vertex_attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3];
        let instance_attributes = wgpu::vertex_attr_array![
            2 => Float32x4, 3 => Float32x4, 4 => Float32x4,
            5 => Float32x4, 6 => Float32x4, 7 => Float32x4
        ];
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("mate-render pipeline"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[
                    Some(wgpu::VertexBufferLayout {
                        array_stride: size_of::<Vertex>() as u64,
                        step_mode: wgpu::VertexStepMode::Vertex,
                        attributes: &vertex_attributes,
                    }),
                    Some(wgpu::VertexBufferLayout {
                        array_stride: size_of::<Instance>() as u64,
                        step_mode: wgpu::VertexStepMode::Instance,
                        attributes: &instance_attributes,
                    }),
                ],
            },
            primitive: wgpu::PrimitiveState {
                cull_mode: Some(wgpu::Face::Back),
                ..Default::default()
            },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Less),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some("fs_main"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format: COLOR_FORMAT,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        });
        let meshes = Primitive::ALL
            .iter()
            .map(|p| {
                let mesh = Mesh::of(*p);
                let vertices = device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("mesh vertices"),
                    size: std::mem::size_of_val(mesh.vertices.as_slice()) as u64,
                    usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                });
                queue.write_buffer(&vertices, 0, bytemuck::cast_slice(&mesh.vertices));
                let indices = device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("mesh indices"),
                    size: std::mem::size_of_val(mesh.indices.as_slice()) as u64,
                    usage: wgpu::BufferUsages::INDEX | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                });
                queue.write_buffer(&indices, 0, bytemuck::cast_slice(&mesh.indices));
                GpuMesh {
                    vertices,
                    indices,
                    index_count: mesh.indices.len() as u32,
                }
            })
            .collect();
        let row_bytes = 2 * eye_width_px * 4;
        let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let padded_row_bytes = row_bytes.div_ceil(align) * align;
        let mut gpu = Self {
            device,
            queue,
            pipeline,
            bind_group_layout,
            meshes,
            slots: Vec::new(),
            eye_width_px,
            height_px,
            padded_row_bytes,
            adapter: adapter_name,
            sky_rgb: SKY_RGB,
        };
        for _ in 0..slots.max(1) {
            let slot = gpu.new_slot(256);
            gpu.slots.push(slot);
        }
        Ok(gpu)
    }

    /// The adapter in use (name, device type, backend).
    pub fn adapter(&self) -> &str {
        &self.adapter
    }

    /// Sets the background colour (linear RGB).
    pub fn set_sky(&mut self, sky_rgb: [f64; 3]) {
        self.sky_rgb = sky_rgb;
    }

    /// How many views can be in flight.
    pub fn slots(&self) -> usize {
        self.slots.len()
    }

    fn new_slot(&self, instance_capacity: u64) -> Slot {
        let size = wgpu::Extent3d {
            width: 2 * self.eye_width_px,
            height: self.height_px,
            depth_or_array_layers: 1,
        };
        let texture = |label, format, usage| {
            self.device.create_texture(&wgpu::TextureDescriptor {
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
        let color = texture(
            "colour",
            COLOR_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        );
        let depth = texture(
            "depth",
            DEPTH_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        );
        let readback = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: u64::from(self.padded_row_bytes) * u64::from(self.height_px),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let instances = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("instances"),
            size: instance_capacity * size_of::<Instance>() as u64,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let uniforms = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("eye uniforms"),
            size: 2 * UNIFORM_STRIDE,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("eye"),
            layout: &self.bind_group_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &uniforms,
                    offset: 0,
                    size: NonZeroU64::new(UNIFORM_BYTES),
                }),
            }],
        });
        Slot {
            color_view: color.create_view(&Default::default()),
            _color: color,
            depth_view: depth.create_view(&Default::default()),
            _depth: depth,
            readback,
            instances,
            instance_capacity,
            uniforms,
            bind_group,
            submitted: None,
        }
    }

    /// Records and submits the side-by-side view of `instances` into `slot`; the left half is
    /// seen through `clip_from_world[0]`, the right half through `clip_from_world[1]`.
    /// Read it with [`Gpu::read`] before submitting to the same slot again.
    pub fn submit(
        &mut self,
        slot: usize,
        instances: &Instances,
        clip_from_world: [&Matrix4<f64>; 2],
    ) -> Result<(), RenderError> {
        let count = instances.instances.len() as u64;
        let Some(current) = self.slots.get(slot) else {
            return Err(RenderError::NoSlot(slot));
        };
        if current.submitted.is_some() {
            return Err(RenderError::SlotBusy(slot));
        }
        if count > current.instance_capacity {
            let grown = self.new_slot(count.next_power_of_two());
            self.slots[slot] = grown;
        }
        let s = &self.slots[slot];
        if count > 0 {
            self.queue
                .write_buffer(&s.instances, 0, bytemuck::cast_slice(&instances.instances));
        }
        let mut uniform_bytes = vec![0u8; 2 * UNIFORM_STRIDE as usize];
        for (eye, m) in clip_from_world.iter().enumerate() {
            let mut block = [0f32; 24];
            // nalgebra stores column-major, as WGSL's mat4x4 expects.
            for (k, v) in m.as_slice().iter().enumerate() {
                block[k] = *v as f32;
            }
            block[16..19].copy_from_slice(&TO_LIGHT);
            block[20..23].copy_from_slice(&TO_FILL);
            let at = eye * UNIFORM_STRIDE as usize;
            uniform_bytes[at..at + UNIFORM_BYTES as usize]
                .copy_from_slice(bytemuck::cast_slice(&block));
        }
        self.queue.write_buffer(&s.uniforms, 0, &uniform_bytes);
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("view"),
            });
        {
            let [r, g, b] = self.sky_rgb;
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("stereo"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &s.color_view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color { r, g, b, a: 1.0 }),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &s.depth_view,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.pipeline);
            if count > 0 {
                pass.set_vertex_buffer(1, s.instances.slice(..));
            }
            for eye in 0..2u32 {
                let x = (eye * self.eye_width_px) as f32;
                pass.set_viewport(
                    x,
                    0.0,
                    self.eye_width_px as f32,
                    self.height_px as f32,
                    0.0,
                    1.0,
                );
                pass.set_bind_group(0, &s.bind_group, &[eye * UNIFORM_STRIDE as u32]);
                for (k, mesh) in self.meshes.iter().enumerate() {
                    let range = instances.ranges[k].clone();
                    if range.is_empty() {
                        continue;
                    }
                    pass.set_vertex_buffer(0, mesh.vertices.slice(..));
                    pass.set_index_buffer(mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
                    pass.draw_indexed(0..mesh.index_count, 0, range);
                }
            }
        }
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &s._color,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &s.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.padded_row_bytes),
                    rows_per_image: Some(self.height_px),
                },
            },
            wgpu::Extent3d {
                width: 2 * self.eye_width_px,
                height: self.height_px,
                depth_or_array_layers: 1,
            },
        );
        let index = self.queue.submit(Some(encoder.finish()));
        self.slots[slot].submitted = Some(index);
        Ok(())
    }

    /// Waits for `slot`'s view and copies it into `rgba` (tightly packed RGBA8, the left eye in
    /// the left half, rows top to bottom).
    pub fn read(&mut self, slot: usize, rgba: &mut Vec<u8>) -> Result<(), RenderError> {
        let s = self.slots.get_mut(slot).ok_or(RenderError::NoSlot(slot))?;
        let index = s.submitted.take().ok_or(RenderError::SlotIdle(slot))?;
        let (tx, rx) = std::sync::mpsc::sync_channel(1);
        let buffer = s.readback.slice(..);
        buffer.map_async(wgpu::MapMode::Read, move |result| {
            // The receiver waits below; a full channel cannot happen (one message).
            let _ = tx.try_send(result);
        });
        self.device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(index),
                timeout: Some(DEVICE_TIMEOUT),
            })
            .map_err(|e| RenderError::Device(e.to_string()))?;
        rx.recv_timeout(DEVICE_TIMEOUT)
            .map_err(|_| RenderError::Device("readback never mapped".into()))?
            .map_err(|e| RenderError::Device(e.to_string()))?;
        {
            let view = buffer
                .get_mapped_range()
                .map_err(|e| RenderError::Device(e.to_string()))?;
            let row = (2 * self.eye_width_px * 4) as usize;
            rgba.clear();
            rgba.reserve(row * self.height_px as usize);
            for y in 0..self.height_px as usize {
                let at = y * self.padded_row_bytes as usize;
                rgba.extend_from_slice(&view[at..at + row]);
            }
        }
        s.readback.unmap();
        Ok(())
    }
}
