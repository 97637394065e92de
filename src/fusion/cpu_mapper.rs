//! Rotated fusion on the CPU: the reference the GPU kernel is diffed against, and
//! its parallel twin.
//!
//! For every global cell whose centre lies within R of a stop's position, the
//! centre is turned into the robot frame at that stop's pose and the network is
//! evaluated there — exact at any resolution, no resampling. Parts of a disc
//! outside the map are clipped.
//!
//! [`fuse_stops`] / [`fuse_stops_multi`] are the single-threaded reference.
//! [`fuse_stops_par`] / [`fuse_stops_multi_par`] / [`fuse_groups`] spread the same
//! work over all cores (rayon): the map is cut into bands of [`PAR_BAND_ROWS`] rows,
//! and each band runs every stop, in log order, over its own rows with the same
//! f32 expressions. Each cell then sees the same updates in the same order as in
//! the reference, so the J-sums are equal bit for bit by construction, whatever
//! the number of threads.

use rayon::prelude::*;

use glam::Vec2;

use crate::constants::N_SENSORS;
use crate::fusion::global_map::GlobalMap;
use crate::fusion::group::FuseGroup;
use crate::fusion::rule::FusionRule;
use crate::ism::sensor_model::LocalModel;

/// Map rows per task of the parallel CPU mapper: small enough to balance the work
/// of stops that crowd one part of the map, large enough that a task's pass over
/// the stop list is cheap beside its cells.
pub const PAR_BAND_ROWS: usize = 16;

/// One stop to fuse: pose (x mm, y mm, θ rad CCW from +x) and averaged readings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapStop {
    /// Position x in the world frame, mm.
    pub x_mm: f32,
    /// Position y in the world frame, mm.
    pub y_mm: f32,
    /// Heading, radians CCW from +x.
    pub theta_rad: f32,
    /// The 8 averaged readings, 0..1023, in the sensor order of `constants::SENSOR_POSITION_DEG`.
    pub sensors: [f32; N_SENSORS],
}

impl MapStop {
    /// The position (x, y), mm.
    #[inline]
    pub fn position(&self) -> Vec2 {
        Vec2::new(self.x_mm, self.y_mm)
    }

    /// (cos θ, sin θ), as the shaders take the heading.
    #[inline]
    pub fn cos_sin(&self) -> Vec2 {
        let (s, c) = self.theta_rad.sin_cos();
        Vec2::new(c, s)
    }
}

/// Which prior each update subtracts (docs/quality.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PriorMode {
    /// Subtract J(p0) with p0 from the model file: an output equal to the prior changes nothing.
    Model,
    /// The paper's plain rule: add J(p_i) as is (prior ½).
    None,
}

/// Everything the per-cell update needs, resolved once per map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FusionParams {
    /// The fusion rule.
    pub rule: FusionRule,
    /// J(clamp(p0)) subtracted from each update (0 for `PriorMode::None`).
    pub j_prior: f32,
    /// Input clamp ε: outputs are clamped to [ε, 1 − ε].
    pub eps: f32,
    /// Optional belief clamp as J-sum bounds [J(min), J(max)].
    pub clamp_sum: Option<(f32, f32)>,
    /// Local-map radius R, mm.
    pub radius_mm: f32,
}

impl FusionParams {
    /// Resolves the options: `prior_p0` is the model's prior; `clamp_belief` in probabilities.
    pub fn new(
        rule: FusionRule,
        prior: PriorMode,
        prior_p0: f32,
        eps: f32,
        clamp_belief: Option<(f32, f32)>,
        radius_mm: f32,
    ) -> Self {
        let j_prior = match prior {
            PriorMode::Model => rule.j(prior_p0.clamp(eps, 1.0 - eps)),
            PriorMode::None => 0.0,
        };
        FusionParams {
            rule,
            j_prior,
            eps,
            clamp_sum: clamp_belief.map(|(lo, hi)| (rule.j(lo), rule.j(hi))),
            radius_mm,
        }
    }

    /// The update of one cell's J-sum `s` by a network output `p`.
    #[inline]
    pub fn update(&self, s: f32, p: f32) -> f32 {
        let p = p.clamp(self.eps, 1.0 - self.eps);
        let mut s = s + (self.rule.j(p) - self.j_prior);
        if let Some((lo, hi)) = self.clamp_sum {
            s = s.clamp(lo, hi);
        }
        s
    }
}

/// Robot-frame offset of a world point from a stop, as `shaders/ism.wgsl`'s
/// `to_robot_frame` computes it (same f32 operations in the same order): `d` = point −
/// position (mm), `cs` = (cos θ, sin θ); local = (c·dx + s·dy, −s·dx + c·dy), i.e. `d`
/// turned by −θ.
#[inline]
pub fn to_robot_frame(d: Vec2, cs: Vec2) -> Vec2 {
    Vec2::new(cs.x * d.x + cs.y * d.y, -cs.y * d.x + cs.x * d.y)
}

/// Calls `f(index, dx, dy)` for every cell of `map` whose centre lies within `r` mm of
/// the stop's position (dx, dy = centre − position, mm, f32 in the shader's order),
/// row by row. The one definition of "the cells a stop's disc touches".
#[inline]
pub fn for_each_disc_cell(map: &GlobalMap, stop: &MapStop, r: f32, f: impl FnMut(usize, f32, f32)) {
    for_each_disc_cell_in_rows(map, stop, r, 0, map.rows, f);
}

/// [`for_each_disc_cell`] restricted to map rows `row_lo..row_hi` (the same cells of
/// those rows, in the same order, with the same f32 expressions).
#[inline]
pub fn for_each_disc_cell_in_rows(
    map: &GlobalMap,
    stop: &MapStop,
    r: f32,
    row_lo: usize,
    row_hi: usize,
    mut f: impl FnMut(usize, f32, f32),
) {
    let Some((c0, c1)) = map.axis_range(stop.x_mm, r, map.origin_mm[0], map.cols) else {
        return;
    };
    let Some((r0, r1)) = map.axis_range(stop.y_mm, r, map.origin_mm[1], map.rows) else {
        return;
    };
    let (r0, r1) = (r0.max(row_lo), r1.min(row_hi.saturating_sub(1)));
    if r0 > r1 || row_lo >= row_hi {
        return;
    }
    for row in r0..=r1 {
        for col in c0..=c1 {
            let d = map.cell_center(col, row) - stop.position();
            if d.x * d.x + d.y * d.y <= r * r {
                f(row * map.cols + col, d.x, d.y);
            }
        }
    }
}

/// Fuses one stop into the map with any local model (the network, whose kernel the
/// GPU runs, or the analytic baseline).
pub fn fuse_stop<M: LocalModel + ?Sized>(
    map: &mut GlobalMap,
    net: &M,
    params: &FusionParams,
    stop: &MapStop,
) {
    let pre = net.prepare(&stop.sensors);
    let r = params.radius_mm;
    let cs = stop.cos_sin();
    let mut sum = std::mem::take(&mut map.sum);
    for_each_disc_cell(map, stop, r, |i, dx, dy| {
        let l = to_robot_frame(Vec2::new(dx, dy), cs);
        let p = net.eval(&pre, l.x, l.y, r);
        sum[i] = params.update(sum[i], p);
    });
    map.sum = sum;
}

/// Fuses stops in order.
pub fn fuse_stops<M: LocalModel + ?Sized>(
    map: &mut GlobalMap,
    net: &M,
    params: &FusionParams,
    stops: &[MapStop],
) {
    for s in stops {
        fuse_stop(map, net, params, s);
    }
}

/// Fuses stops in order into several maps of the same grid at once, one rule each
/// (`params[k]` for `maps[k]`): the network is evaluated once per (cell, stop) and
/// every map's J-sum is updated from that output — bit for bit what [`fuse_stops`]
/// gives each map alone, at about the cost of one.
///
/// # Panics
/// If `maps` and `params` differ in length, or the maps' grids differ.
pub fn fuse_stops_multi<M: LocalModel + ?Sized>(
    maps: &mut [GlobalMap],
    net: &M,
    params: &[FusionParams],
    stops: &[MapStop],
) {
    assert_eq!(
        maps.len(),
        params.len(),
        "fuse_stops_multi: one rule per map"
    );
    let Some((first, rest)) = maps.split_first_mut() else {
        return;
    };
    assert!(
        rest.iter().all(|m| m.cols == first.cols
            && m.rows == first.rows
            && m.cell_mm == first.cell_mm
            && m.origin_mm == first.origin_mm),
        "fuse_stops_multi: the maps must share one grid"
    );
    let r = params[0].radius_mm;
    assert!(
        params.iter().all(|p| p.radius_mm == r),
        "fuse_stops_multi: one radius"
    );
    let mut sums: Vec<Vec<f32>> = std::iter::once(std::mem::take(&mut first.sum))
        .chain(rest.iter_mut().map(|m| std::mem::take(&mut m.sum)))
        .collect();
    for stop in stops {
        let pre = net.prepare(&stop.sensors);
        let cs = stop.cos_sin();
        for_each_disc_cell(first, stop, r, |i, dx, dy| {
            let l = to_robot_frame(Vec2::new(dx, dy), cs);
            let p = net.eval(&pre, l.x, l.y, r);
            for (sum, params) in sums.iter_mut().zip(params) {
                sum[i] = params.update(sum[i], p);
            }
        });
    }
    let mut sums = sums.into_iter();
    first.sum = sums.next().expect("one sum per map");
    for (m, s) in rest.iter_mut().zip(sums) {
        m.sum = s;
    }
}

/// [`fuse_stops`] on all cores: bit for bit the reference's J-sums.
pub fn fuse_stops_par<M>(map: &mut GlobalMap, net: &M, params: &FusionParams, stops: &[MapStop])
where
    M: LocalModel + ?Sized,
    M::Stop: Send + Sync,
{
    fuse_stops_multi_par(
        std::slice::from_mut(map),
        net,
        std::slice::from_ref(params),
        stops,
    );
}

/// [`fuse_stops_multi`] on all cores: bit for bit the reference's J-sums. The map
/// is cut into bands of [`PAR_BAND_ROWS`] rows fused in parallel, each running
/// every stop in log order over its rows.
///
/// # Panics
/// As [`fuse_stops_multi`].
pub fn fuse_stops_multi_par<M>(
    maps: &mut [GlobalMap],
    net: &M,
    params: &[FusionParams],
    stops: &[MapStop],
) where
    M: LocalModel + ?Sized,
    M::Stop: Send + Sync,
{
    assert_eq!(
        maps.len(),
        params.len(),
        "fuse_stops_multi_par: one rule per map"
    );
    let Some(first) = maps.first() else {
        return;
    };
    assert!(
        maps.iter()
            .all(|m| crate::fusion::group::same_grid(m, first)),
        "fuse_stops_multi_par: the maps must share one grid"
    );
    let r = params[0].radius_mm;
    assert!(
        params.iter().all(|p| p.radius_mm == r),
        "fuse_stops_multi_par: one radius"
    );
    let grid = first.clone_empty();
    let cols = grid.cols;
    if cols == 0 || grid.rows == 0 || stops.is_empty() {
        return;
    }
    // The per-stop work, once: the model's per-stop part and the heading's sin/cos.
    let prepared: Vec<(M::Stop, Vec2)> = stops
        .par_iter()
        .map(|s| (net.prepare(&s.sensors), s.cos_sin()))
        .collect();
    let band_len = PAR_BAND_ROWS * cols;
    // bands[b][k]: band b of map k.
    let mut bands: Vec<Vec<&mut [f32]>> = Vec::new();
    for m in maps.iter_mut() {
        for (b, chunk) in m.sum.chunks_mut(band_len).enumerate() {
            if bands.len() <= b {
                bands.push(Vec::with_capacity(params.len()));
            }
            bands[b].push(chunk);
        }
    }
    bands.into_par_iter().enumerate().for_each(|(b, mut sums)| {
        let row_lo = b * PAR_BAND_ROWS;
        let row_hi = (row_lo + PAR_BAND_ROWS).min(grid.rows);
        let base = row_lo * cols;
        for (stop, (pre, cs)) in stops.iter().zip(&prepared) {
            for_each_disc_cell_in_rows(&grid, stop, r, row_lo, row_hi, |i, dx, dy| {
                let l = to_robot_frame(Vec2::new(dx, dy), *cs);
                let p = net.eval(pre, l.x, l.y, r);
                for (sum, params) in sums.iter_mut().zip(params) {
                    sum[i - base] = params.update(sum[i - base], p);
                }
            });
        }
    });
}

/// Fuses every group's stops into its maps on all cores (groups in parallel, each
/// group's rows in parallel bands): for each map, bit for bit what
/// [`fuse_stops`] gives it alone.
///
/// # Panics
/// If a group fails [`FuseGroup::check`] (a bug in the caller).
pub fn fuse_groups<M>(net: &M, groups: &mut [FuseGroup<'_>])
where
    M: LocalModel + ?Sized,
    M::Stop: Send + Sync,
{
    groups.par_iter_mut().enumerate().for_each(|(i, g)| {
        if let Err(e) = g.check(i) {
            panic!("fuse_groups: {e}");
        }
        if !g.maps.is_empty() {
            fuse_stops_multi_par(g.maps, net, g.params, g.stops);
        }
    });
}

/// The single-threaded reference of [`fuse_groups`]: each group with
/// [`fuse_stops_multi`], one after another.
///
/// # Panics
/// If a group fails [`FuseGroup::check`].
pub fn fuse_groups_ref<M: LocalModel + ?Sized>(net: &M, groups: &mut [FuseGroup<'_>]) {
    for (i, g) in groups.iter_mut().enumerate() {
        if let Err(e) = g.check(i) {
            panic!("fuse_groups_ref: {e}");
        }
        fuse_stops_multi(g.maps, net, g.params, g.stops);
    }
}

/// Marks the cells some stop's disc touched (the "observed" cells of docs/quality.md),
/// with the same disc test as [`fuse_stop`].
pub fn observed_mask(map: &GlobalMap, radius_mm: f32, stops: &[MapStop]) -> Vec<bool> {
    let mut seen = vec![false; map.cols * map.rows];
    for stop in stops {
        for_each_disc_cell(map, stop, radius_mm, |i, _, _| seen[i] = true);
    }
    seen
}
