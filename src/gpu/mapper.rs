//! The GPU mapper: fuses stops into a [`GlobalMap`] with `shaders/fuse.wgsl`, giving
//! the J-sums of [`crate::fusion::cpu_mapper::fuse_stops`] (the reference).
//!
//! Per call: the map's J-sums go up once into an r32float storage texture, the stops
//! are binned on the CPU into tiles ([`crate::gpu::binning`]), up to
//! [`GpuMapper::max_stops_per_batch`] stops are fused per submit by one dispatch
//! (each invocation applies its tile's stops in log order in a register, so the
//! belief clamp sees the CPU's order), and the map comes back once. Pipelines
//! (one per rule × belief clamp), buffers and the texture are reused across calls.

use std::collections::HashMap;

use crate::error::{Error, Result};
use crate::fusion::cpu_mapper::{FusionParams, MapStop};
use crate::fusion::global_map::GlobalMap;
use crate::gpu::binning::{bin_stops, Binned};
use crate::gpu::buffers::{self, GrowBuffer};
use crate::gpu::context::GpuContext;
use crate::gpu::layout::{
    kernel_source, overrides, FuseParams, Kernel, NetUniform, MAX_WORKGROUPS_PER_DIM,
};
use crate::ism::network::Network;

/// What one [`GpuMapper::fuse`] call did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FuseStats {
    /// (cell, stop) pairs with the cell centre inside the stop's disc: cell updates.
    pub cell_updates: u64,
    /// (tile, stop) pairs dispatched (each runs one workgroup-wide step).
    pub tile_stop_pairs: u64,
    /// Submits (batches of stops).
    pub batches: u32,
}

/// The global map's J-sums on the GPU, with the buffer it is read back through.
#[derive(Debug)]
struct MapTexture {
    cols: u32,
    rows: u32,
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    readback: wgpu::Buffer,
    padded_row_bytes: u32,
}

/// Fuses stops on the GPU; build once, call [`GpuMapper::fuse`] many times.
#[derive(Debug)]
pub struct GpuMapper {
    ctx: GpuContext,
    module: wgpu::ShaderModule,
    bind_layout: wgpu::BindGroupLayout,
    pipeline_layout: wgpu::PipelineLayout,
    pipelines: HashMap<(u32, bool), wgpu::ComputePipeline>,
    params_buf: wgpu::Buffer,
    net_buf: wgpu::Buffer,
    stops_buf: GrowBuffer,
    tiles_buf: GrowBuffer,
    tile_stops_buf: GrowBuffer,
    spans_buf: GrowBuffer,
    map_tex: Option<MapTexture>,
    /// Stops fused per submit (more stops are split into several submits, in order).
    pub max_stops_per_batch: usize,
}

/// Compiles one kernel's assembled WGSL into a shader module.
pub(crate) fn kernel_module(ctx: &GpuContext, kernel: Kernel) -> Result<wgpu::ShaderModule> {
    let src = kernel_source(kernel);
    ctx.checked(&format!("compiling shaders/{}", kernel.file_name()), || {
        ctx.device
            .create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(kernel.file_name()),
                source: wgpu::ShaderSource::Wgsl(src.into()),
            })
    })
}

impl GpuMapper {
    /// Compiles the fusion kernel and allocates the reusable buffers.
    pub fn new(ctx: &GpuContext) -> Result<GpuMapper> {
        let module = kernel_module(ctx, Kernel::Fuse)?;
        let dev = &ctx.device;
        let bind_layout = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("gridfuse.fuse"),
            entries: &[
                buffers::uniform(0),
                buffers::uniform(1),
                buffers::storage_ro(2),
                buffers::storage_ro(3),
                buffers::storage_ro(4),
                buffers::storage_ro(5),
                wgpu::BindGroupLayoutEntry {
                    binding: 6,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::StorageTexture {
                        access: wgpu::StorageTextureAccess::ReadWrite,
                        format: wgpu::TextureFormat::R32Float,
                        view_dimension: wgpu::TextureViewDimension::D2,
                    },
                    count: None,
                },
            ],
        });
        let pipeline_layout = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("gridfuse.fuse"),
            bind_group_layouts: &[Some(&bind_layout)],
            immediate_size: 0,
        });
        let storage = wgpu::BufferUsages::STORAGE;
        Ok(GpuMapper {
            params_buf: buffers::uniform_buffer(
                ctx,
                "gridfuse.fuse.params",
                std::mem::size_of::<FuseParams>() as u64,
            ),
            net_buf: buffers::uniform_buffer(
                ctx,
                "gridfuse.fuse.net",
                std::mem::size_of::<NetUniform>() as u64,
            ),
            stops_buf: GrowBuffer::new(ctx, "gridfuse.fuse.stops", storage),
            tiles_buf: GrowBuffer::new(ctx, "gridfuse.fuse.tiles", storage),
            tile_stops_buf: GrowBuffer::new(ctx, "gridfuse.fuse.tile_stops", storage),
            spans_buf: GrowBuffer::new(ctx, "gridfuse.fuse.spans", storage),
            ctx: ctx.clone(),
            module,
            bind_layout,
            pipeline_layout,
            pipelines: HashMap::new(),
            map_tex: None,
            max_stops_per_batch: 4096,
        })
    }

    /// The context this mapper runs on.
    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }

    /// Builds (once) the pipeline for `params`' rule and belief clamp. Building is
    /// slow on software adapters (the driver compiles the kernel); call this to warm up.
    pub fn prepare(&mut self, params: &FusionParams) -> Result<()> {
        let key = (params.rule.id(), params.clamp_sum.is_some());
        if self.pipelines.contains_key(&key) {
            return Ok(());
        }
        let constants = [
            (overrides::RULE, f64::from(key.0)),
            (overrides::BELIEF_CLAMP, if key.1 { 1.0 } else { 0.0 }),
        ];
        let pipeline = self.ctx.checked("building the fusion pipeline", || {
            self.ctx
                .device
                .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some("gridfuse.fuse"),
                    layout: Some(&self.pipeline_layout),
                    module: &self.module,
                    entry_point: Some(Kernel::Fuse.entry_point()),
                    compilation_options: wgpu::PipelineCompilationOptions {
                        constants: &constants,
                        zero_initialize_workgroup_memory: false,
                    },
                    cache: None,
                })
        })?;
        self.pipelines.insert(key, pipeline);
        Ok(())
    }

    /// Fuses `stops`, in order, into `map`: the same J-sums as
    /// [`crate::fusion::cpu_mapper::fuse_stops`] within float rounding (the cells
    /// chosen are identical; the network and J are evaluated by the GPU's maths).
    pub fn fuse(
        &mut self,
        map: &mut GlobalMap,
        net: &Network,
        params: &FusionParams,
        stops: &[MapStop],
    ) -> Result<FuseStats> {
        check_inputs(map, net, params, stops)?;
        let mut stats = FuseStats::default();
        if map.sum.is_empty() {
            return Ok(stats);
        }
        self.prepare(params)?;
        self.ensure_texture(map.cols, map.rows)?;
        let tex = self.map_tex.as_ref().expect("texture just ensured");
        self.ctx.queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &tex.texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            bytemuck::cast_slice(&map.sum),
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(tex.cols * 4),
                rows_per_image: Some(tex.rows),
            },
            tex_extent(tex),
        );
        self.ctx.queue.write_buffer(
            &self.net_buf,
            0,
            bytemuck::bytes_of(&NetUniform::from_network(net)),
        );
        let batch = self.max_stops_per_batch.max(1);
        for chunk in stops.chunks(batch) {
            let binned = bin_stops(map, net, params, chunk);
            stats.cell_updates += binned.cell_updates;
            stats.tile_stop_pairs += binned.tile_stops.len() as u64;
            stats.batches += 1;
            self.dispatch(map, params, &binned)?;
        }
        self.read_back(map)?;
        Ok(stats)
    }

    /// Uploads one binned batch and fuses it (one submit).
    fn dispatch(&mut self, map: &GlobalMap, params: &FusionParams, b: &Binned) -> Result<()> {
        if b.tiles.is_empty() {
            return Ok(());
        }
        let ctx = self.ctx.clone();
        self.stops_buf.write(&ctx, bytemuck::cast_slice(&b.stops))?;
        self.tiles_buf.write(&ctx, bytemuck::cast_slice(&b.tiles))?;
        self.tile_stops_buf
            .write(&ctx, bytemuck::cast_slice(&b.tile_stops))?;
        self.spans_buf.write(&ctx, bytemuck::cast_slice(&b.spans))?;
        let n = b.tiles.len() as u32;
        let (gx, gy) = buffers::split_dispatch(n, MAX_WORKGROUPS_PER_DIM);
        let fp = fuse_params(map, params, gx, n);
        ctx.queue
            .write_buffer(&self.params_buf, 0, bytemuck::bytes_of(&fp));
        let tex = self.map_tex.as_ref().expect("texture ensured by fuse");
        let key = (params.rule.id(), params.clamp_sum.is_some());
        let pipeline = &self.pipelines[&key];
        let submission = ctx.checked("fusing a batch of stops", || {
            let bind = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("gridfuse.fuse"),
                layout: &self.bind_layout,
                entries: &[
                    bind(0, &self.params_buf),
                    bind(1, &self.net_buf),
                    bind(2, self.stops_buf.buffer()),
                    bind(3, self.tiles_buf.buffer()),
                    bind(4, self.tile_stops_buf.buffer()),
                    bind(5, self.spans_buf.buffer()),
                    wgpu::BindGroupEntry {
                        binding: 6,
                        resource: wgpu::BindingResource::TextureView(&tex.view),
                    },
                ],
            });
            let mut enc = ctx
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("gridfuse.fuse"),
                });
            {
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("gridfuse.fuse"),
                    timestamp_writes: None,
                });
                pass.set_pipeline(pipeline);
                pass.set_bind_group(0, &bind, &[]);
                pass.dispatch_workgroups(gx, gy, 1);
            }
            ctx.queue.submit([enc.finish()])
        })?;
        // Wait, so the next batch's uploads cannot overtake this batch on a queue
        // that reorders (they do not on wgpu's, but the buffers are reused).
        ctx.wait(submission)
    }

    /// Copies the texture back into `map.sum`.
    fn read_back(&self, map: &mut GlobalMap) -> Result<()> {
        let ctx = &self.ctx;
        let tex = self.map_tex.as_ref().expect("texture ensured by fuse");
        let submission = ctx.checked("reading the map back", || {
            let mut enc = ctx
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("gridfuse.fuse.readback"),
                });
            enc.copy_texture_to_buffer(
                wgpu::TexelCopyTextureInfo {
                    texture: &tex.texture,
                    mip_level: 0,
                    origin: wgpu::Origin3d::ZERO,
                    aspect: wgpu::TextureAspect::All,
                },
                wgpu::TexelCopyBufferInfo {
                    buffer: &tex.readback,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(tex.padded_row_bytes),
                        rows_per_image: Some(tex.rows),
                    },
                },
                tex_extent(tex),
            );
            ctx.queue.submit([enc.finish()])
        })?;
        let cols = map.cols;
        let row_bytes = tex.padded_row_bytes as usize;
        let len = u64::from(tex.padded_row_bytes) * u64::from(tex.rows);
        let sum = &mut map.sum;
        buffers::read_mapped(ctx, &tex.readback, len, submission, |bytes| {
            for (r, dst) in sum.chunks_exact_mut(cols).enumerate() {
                let src = &bytes[r * row_bytes..r * row_bytes + cols * 4];
                dst.copy_from_slice(bytemuck::cast_slice(src));
            }
        })
    }

    /// (Re)creates the texture when the map's size changes.
    fn ensure_texture(&mut self, cols: usize, rows: usize) -> Result<()> {
        let max = self.ctx.device.limits().max_texture_dimension_2d as usize;
        if cols > max || rows > max {
            return Err(Error::Gpu(format!(
                "a {cols}×{rows}-cell map exceeds this adapter's texture limit of {max}×{max} \
                 cells (use coarser cells or --backend cpu)"
            )));
        }
        let (c, r) = (cols as u32, rows as u32);
        if matches!(&self.map_tex, Some(t) if t.cols == c && t.rows == r) {
            return Ok(());
        }
        let texture = self.ctx.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("gridfuse.map"),
            size: wgpu::Extent3d {
                width: c,
                height: r,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::R32Float,
            usage: wgpu::TextureUsages::STORAGE_BINDING
                | wgpu::TextureUsages::COPY_DST
                | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let padded_row_bytes = (c * 4).div_ceil(align) * align;
        let readback = buffers::readback_buffer(
            &self.ctx,
            "gridfuse.map.readback",
            u64::from(padded_row_bytes) * u64::from(r),
        );
        self.map_tex = Some(MapTexture {
            cols: c,
            rows: r,
            texture,
            view,
            readback,
            padded_row_bytes,
        });
        Ok(())
    }
}

fn tex_extent(t: &MapTexture) -> wgpu::Extent3d {
    wgpu::Extent3d {
        width: t.cols,
        height: t.rows,
        depth_or_array_layers: 1,
    }
}

fn bind(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: buffer.as_entire_binding(),
    }
}

/// The kernels' uniform constants for `map` and `params`.
pub(crate) fn fuse_params(
    map: &GlobalMap,
    params: &FusionParams,
    groups_x: u32,
    n_items: u32,
) -> FuseParams {
    let (clamp_lo, clamp_hi) = params.clamp_sum.unwrap_or((f32::MIN, f32::MAX));
    FuseParams {
        origin_mm: map.origin_mm,
        cell_mm: map.cell_mm,
        radius_mm: params.radius_mm,
        cols: map.cols as u32,
        rows: map.rows as u32,
        groups_x,
        n_items,
        eps: params.eps,
        j_prior: params.j_prior,
        clamp_lo,
        clamp_hi,
        k: params.rule.k(),
        _pad: [0.0; 3],
    }
}

/// Rejects inputs the GPU path cannot reproduce the CPU on (non-finite numbers).
fn check_inputs(
    map: &GlobalMap,
    net: &Network,
    params: &FusionParams,
    stops: &[MapStop],
) -> Result<()> {
    if map.sum.len() != map.cols * map.rows {
        return Err(Error::Usage(format!(
            "map of {}×{} cells holds {} sums",
            map.cols,
            map.rows,
            map.sum.len()
        )));
    }
    if !(map.cell_mm.is_finite() && map.cell_mm > 0.0)
        || !map.origin_mm.iter().all(|v| v.is_finite())
    {
        return Err(Error::Usage(format!(
            "map cell size {} mm / origin {:?} mm must be finite (cell > 0)",
            map.cell_mm, map.origin_mm
        )));
    }
    if !net.is_finite() {
        return Err(Error::Usage("network weights are not all finite".into()));
    }
    if !(params.radius_mm.is_finite() && params.radius_mm > 0.0) {
        return Err(Error::Usage(format!(
            "local-map radius {} mm must be finite and > 0",
            params.radius_mm
        )));
    }
    for (i, s) in stops.iter().enumerate() {
        let finite = s.x_mm.is_finite()
            && s.y_mm.is_finite()
            && s.theta_rad.is_finite()
            && s.sensors.iter().all(|v| v.is_finite());
        if !finite {
            return Err(Error::Usage(format!(
                "stop {i}: pose or readings not finite: {s:?}"
            )));
        }
    }
    Ok(())
}
