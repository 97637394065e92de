//! The GPU mapper: fuses stops into a [`GlobalMap`] with `shaders/fuse.wgsl`, giving
//! the J-sums of [`crate::fusion::cpu_mapper::fuse_stops`] (the reference).
//!
//! Per call: the map's J-sums go up once into a storage buffer, the stops are laid
//! out on the CPU ([`crate::gpu::binning`]: per-stop network half, disc spans,
//! covered tiles), and up to [`GpuMapper::max_stops_per_batch`] stops are fused per
//! submit, one dispatch per stop in log order (so the belief clamp sees the CPU's
//! order and overlapping discs never race); the map comes back once. Pipelines (one
//! per network × rule × belief clamp), buffers are built once and reused.
//!
//! Design measurements (lavapipe on 2 cores, 1000 stops on 800 × 800 cells of 1 mm,
//! CPU-seconds of the driver's threads per map; see the report of issue 6):
//! - one dispatch per stop with the stop in a uniform block at a dynamic offset:
//!   0.73, against 0.95 for one dispatch over tiles that loop over their stop lists
//!   (llvmpipe gathers every storage read lane by lane; per-dispatch data is cheaper);
//! - the map in a storage buffer: 0.65, against 0.72 as an r32float storage texture
//!   (an image access adds per-lane texel addressing and bounds checks; the buffer
//!   is also `GlobalMap::sum` byte for byte, no row padding on the way back);
//! - workgroups of 8 × 8 cells (see [`crate::gpu::layout::TILE_W`]); 91 % of the
//!   lanes then do useful work on the paper's workload;
//! - the price of one dispatch per stop: about 65 µs each on lavapipe (its thread
//!   pool wakes and joins per dispatch), 65 ms of a 0.37 s map.

use std::collections::HashMap;

use crate::error::{Error, Result};
use crate::fusion::cpu_mapper::{FusionParams, MapStop};
use crate::fusion::global_map::GlobalMap;
use crate::gpu::binning::{bin_stops, Binned};
use crate::gpu::buffers::{self, GrowBuffer};
use crate::gpu::context::GpuContext;
use crate::gpu::layout::{
    kernel_source, network_overrides, overrides, FuseParams, GpuStop, Kernel, MAX_TILES_PER_AXIS,
    MAX_WORKGROUPS_PER_DIM, TILE_H, TILE_W,
};
use crate::ism::network::Network;

/// What one [`GpuMapper::fuse`] call did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FuseStats {
    /// (cell, stop) pairs with the cell centre inside the stop's disc: cell updates.
    pub cell_updates: u64,
    /// Workgroups run, one per (tile, stop) pair: `cell_updates / (workgroups · 64)`
    /// is the share of lanes doing useful work.
    pub workgroups: u64,
    /// Dispatches (stops whose disc meets the map).
    pub dispatches: u64,
    /// Submits (batches of stops).
    pub batches: u32,
}

/// Pipelines are specialised by rule, belief clamp and network weights.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
struct PipelineKey {
    rule: u32,
    clamp: bool,
    weights: Vec<u32>,
}

/// Cached pipelines kept at most (a new network beyond this clears the cache).
const MAX_PIPELINES: usize = 32;

/// Fuses stops on the GPU; build once, call [`GpuMapper::fuse`] many times.
#[derive(Debug)]
pub struct GpuMapper {
    ctx: GpuContext,
    module: wgpu::ShaderModule,
    bind_layout: wgpu::BindGroupLayout,
    pipeline_layout: wgpu::PipelineLayout,
    pipelines: HashMap<PipelineKey, wgpu::ComputePipeline>,
    params_buf: wgpu::Buffer,
    /// Stop records, one per `stop_stride` bytes (the dynamic-offset alignment).
    stops_buf: GrowBuffer,
    stop_stride: usize,
    tiles_buf: GrowBuffer,
    spans_buf: GrowBuffer,
    map_buf: GrowBuffer,
    readback: Option<wgpu::Buffer>,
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

/// Builds `kernel`'s pipeline for a network, rule and belief clamp.
pub(crate) fn kernel_pipeline(
    ctx: &GpuContext,
    kernel: Kernel,
    module: &wgpu::ShaderModule,
    layout: &wgpu::PipelineLayout,
    net: &Network,
    rule: u32,
    clamp: bool,
) -> Result<wgpu::ComputePipeline> {
    let mut named = network_overrides(net);
    named.push((overrides::RULE.to_string(), f64::from(rule)));
    named.push((
        overrides::BELIEF_CLAMP.to_string(),
        if clamp { 1.0 } else { 0.0 },
    ));
    let constants: Vec<(&str, f64)> = named.iter().map(|(n, v)| (n.as_str(), *v)).collect();
    ctx.checked(
        &format!("building the pipeline of shaders/{}", kernel.file_name()),
        || {
            ctx.device
                .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some(kernel.file_name()),
                    layout: Some(layout),
                    module,
                    entry_point: Some(kernel.entry_point()),
                    compilation_options: wgpu::PipelineCompilationOptions {
                        constants: &constants,
                        zero_initialize_workgroup_memory: false,
                    },
                    cache: None,
                })
        },
    )
}

/// The bit patterns of a network's weights, as a cache key.
pub(crate) fn weight_bits(net: &Network) -> Vec<u32> {
    network_overrides(net)
        .iter()
        .map(|(_, v)| (*v as f32).to_bits())
        .collect()
}

impl GpuMapper {
    /// Compiles the fusion kernel and allocates the reusable buffers.
    pub fn new(ctx: &GpuContext) -> Result<GpuMapper> {
        let module = kernel_module(ctx, Kernel::Fuse)?;
        let dev = &ctx.device;
        let align = dev.limits().min_uniform_buffer_offset_alignment as usize;
        let stop_stride = std::mem::size_of::<GpuStop>().div_ceil(align) * align;
        let bind_layout = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("gridfuse.fuse"),
            entries: &[
                buffers::uniform(0),
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: true,
                        min_binding_size: wgpu::BufferSize::new(
                            std::mem::size_of::<GpuStop>() as u64
                        ),
                    },
                    count: None,
                },
                buffers::storage_ro(2),
                buffers::storage_ro(3),
                buffers::buffer_entry(4, wgpu::BufferBindingType::Storage { read_only: false }),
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
            stops_buf: GrowBuffer::new(ctx, "gridfuse.fuse.stops", wgpu::BufferUsages::UNIFORM),
            stop_stride,
            tiles_buf: GrowBuffer::new(ctx, "gridfuse.fuse.stop_tiles", storage),
            spans_buf: GrowBuffer::new(ctx, "gridfuse.fuse.spans", storage),
            map_buf: GrowBuffer::new(
                ctx,
                "gridfuse.fuse.map",
                storage | wgpu::BufferUsages::COPY_SRC,
            ),
            readback: None,
            ctx: ctx.clone(),
            module,
            bind_layout,
            pipeline_layout,
            pipelines: HashMap::new(),
            max_stops_per_batch: 4096,
        })
    }

    /// The context this mapper runs on.
    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }

    /// Builds (once) the pipeline for this network, rule and belief clamp: the driver
    /// compiles the kernel then (tens of milliseconds on lavapipe). [`GpuMapper::fuse`]
    /// calls it; call it first to keep the compile out of a timing.
    pub fn prepare(&mut self, net: &Network, params: &FusionParams) -> Result<()> {
        let key = PipelineKey {
            rule: params.rule.id(),
            clamp: params.clamp_sum.is_some(),
            weights: weight_bits(net),
        };
        if self.pipelines.contains_key(&key) {
            return Ok(());
        }
        let pipeline = kernel_pipeline(
            &self.ctx,
            Kernel::Fuse,
            &self.module,
            &self.pipeline_layout,
            net,
            key.rule,
            key.clamp,
        )?;
        if self.pipelines.len() >= MAX_PIPELINES {
            self.pipelines.clear();
        }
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
        self.prepare(net, params)?;
        let ctx = self.ctx.clone();
        self.map_buf.write(&ctx, bytemuck::cast_slice(&map.sum))?;
        let fp = fuse_params(map, params, 1, 0);
        ctx.queue
            .write_buffer(&self.params_buf, 0, bytemuck::bytes_of(&fp));
        let key = PipelineKey {
            rule: params.rule.id(),
            clamp: params.clamp_sum.is_some(),
            weights: weight_bits(net),
        };
        for chunk in stops.chunks(self.batch_len(map, params)) {
            let binned = bin_stops(map, net, params, chunk);
            stats.cell_updates += binned.cell_updates;
            stats.workgroups += binned.stop_tiles.len() as u64;
            stats.batches += 1;
            stats.dispatches += self.dispatch(&key, &binned)?;
        }
        // The queue runs submits in order: the read-back follows every batch.
        self.read_back(map)?;
        Ok(stats)
    }

    /// Uploads one binned batch and fuses it: one submit, one dispatch per stop.
    /// Returns the number of dispatches.
    fn dispatch(&mut self, key: &PipelineKey, b: &Binned) -> Result<u64> {
        if b.stop_tiles.is_empty() {
            return Ok(0);
        }
        let ctx = self.ctx.clone();
        let stride = self.stop_stride;
        let mut records = vec![0u8; b.stops.len() * stride];
        for (i, st) in b.stops.iter().enumerate() {
            records[i * stride..i * stride + std::mem::size_of::<GpuStop>()]
                .copy_from_slice(bytemuck::bytes_of(st));
        }
        self.stops_buf.write(&ctx, &records)?;
        self.tiles_buf
            .write(&ctx, bytemuck::cast_slice(&b.stop_tiles))?;
        self.spans_buf.write(&ctx, bytemuck::cast_slice(&b.spans))?;
        let pipeline = &self.pipelines[key];
        let mut n = 0u64;
        ctx.checked("fusing a batch of stops", || {
            let bind = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("gridfuse.fuse"),
                layout: &self.bind_layout,
                entries: &[
                    bind(0, &self.params_buf),
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                            buffer: self.stops_buf.buffer(),
                            offset: 0,
                            size: wgpu::BufferSize::new(std::mem::size_of::<GpuStop>() as u64),
                        }),
                    },
                    bind(2, self.tiles_buf.buffer()),
                    bind(3, self.spans_buf.buffer()),
                    bind(4, self.map_buf.buffer()),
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
                for (i, st) in b.stops.iter().enumerate() {
                    if st.n_tiles == 0 {
                        continue;
                    }
                    let (gx, gy) = buffers::split_dispatch(st.n_tiles, MAX_WORKGROUPS_PER_DIM);
                    debug_assert_eq!(gx, st.groups_x);
                    pass.set_bind_group(0, &bind, &[(i * stride) as u32]);
                    pass.dispatch_workgroups(gx, gy, 1);
                    n += 1;
                }
            }
            ctx.queue.submit([enc.finish()]);
        })?;
        Ok(n)
    }

    /// Copies the map buffer back into `map.sum`.
    fn read_back(&mut self, map: &mut GlobalMap) -> Result<()> {
        let ctx = self.ctx.clone();
        let len = (map.sum.len() * 4) as u64;
        let fits = matches!(&self.readback, Some(b) if b.size() >= len);
        if !fits {
            self.readback = Some(buffers::readback_buffer(
                &ctx,
                "gridfuse.fuse.readback",
                len,
            ));
        }
        let readback = self.readback.as_ref().expect("read-back buffer just made");
        let submission = ctx.checked("reading the map back", || {
            let mut enc = ctx
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("gridfuse.fuse.readback"),
                });
            enc.copy_buffer_to_buffer(self.map_buf.buffer(), 0, readback, 0, len);
            ctx.queue.submit([enc.finish()])
        })?;
        let sum = &mut map.sum;
        buffers::read_mapped(&ctx, readback, len, submission, |bytes| {
            sum.copy_from_slice(bytemuck::cast_slice(bytes));
        })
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

/// Can the GPU mapper hold a `cols × rows` map: the kernel's tile and index range and,
/// given the device's `limits`, its storage-buffer binding and buffer size? The reason
/// when not.
pub fn map_fits(
    cols: usize,
    rows: usize,
    limits: Option<&wgpu::Limits>,
) -> std::result::Result<(), String> {
    let tiles_x = cols.div_ceil(TILE_W as usize);
    let tiles_y = rows.div_ceil(TILE_H as usize);
    let cells = (cols as u64).saturating_mul(rows as u64);
    if tiles_x > MAX_TILES_PER_AXIS || tiles_y > MAX_TILES_PER_AXIS || cells > u32::MAX as u64 {
        return Err(format!(
            "a {cols}×{rows}-cell map is beyond the GPU kernel's index range"
        ));
    }
    if let Some(l) = limits {
        let bytes = cells.saturating_mul(4);
        let max = l.max_storage_buffer_binding_size.min(l.max_buffer_size);
        if bytes > max {
            return Err(format!(
                "a {cols}×{rows}-cell map needs a {} storage buffer; the adapter binds at most {}",
                crate::limits::human(bytes),
                crate::limits::human(max)
            ));
        }
    }
    Ok(())
}

impl GpuMapper {
    /// Stops per submit: [`GpuMapper::max_stops_per_batch`], fewer when each stop's
    /// disc spans so many cells that a batch's tile lists and spans would pass
    /// [`crate::limits::MAX_BATCH_BYTES`] (or the device's storage-buffer limit).
    fn batch_len(&self, map: &GlobalMap, params: &FusionParams) -> usize {
        let side = (2.0 * f64::from(params.radius_mm) / f64::from(map.cell_mm)).ceil() + 3.0;
        let side = side.min(map.cols.max(map.rows) as f64 + 3.0);
        let tiles = (side / f64::from(TILE_W) + 1.0).powi(2);
        let per_stop = (tiles * 4.0 + side * 8.0).max(1.0);
        let l = self.ctx.device.limits();
        let cap = (crate::limits::MAX_BATCH_BYTES)
            .min(l.max_storage_buffer_binding_size)
            .min(l.max_buffer_size) as f64;
        ((cap / per_stop) as usize).clamp(1, self.max_stops_per_batch.max(1))
    }

    /// [`map_fits`] on this mapper's device.
    pub fn fits(&self, cols: usize, rows: usize) -> std::result::Result<(), String> {
        map_fits(cols, rows, Some(&self.ctx.device.limits()))
    }
}

/// Rejects inputs the GPU path cannot reproduce the CPU on (non-finite numbers,
/// maps beyond the kernel's index range).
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
    if let Err(why) = map_fits(map.cols, map.rows, None) {
        return Err(Error::Usage(format!(
            "{why} (use coarser cells or --backend cpu)"
        )));
    }
    let cell_ok = map.cell_mm.is_finite() && map.cell_mm > 0.0;
    if !cell_ok || !map.origin_mm.iter().all(|v| v.is_finite()) {
        return Err(Error::Usage(format!(
            "map cell size {} mm / origin {:?} mm must be finite (cell > 0)",
            map.cell_mm, map.origin_mm
        )));
    }
    if !net.is_finite() {
        return Err(Error::Usage("network weights are not all finite".into()));
    }
    let radius_ok = params.radius_mm.is_finite() && params.radius_mm > 0.0;
    if !radius_ok {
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
                "stop {i} of the batch: its pose ({} mm, {} mm, {} rad) or readings are not finite numbers",
                s.x_mm, s.y_mm, s.theta_rad
            )));
        }
    }
    Ok(())
}
