//! CPU-side preparation of a batch of stops for the fusion kernel (no wgpu here).
//!
//! For each stop: its per-stop network half (`Network::stop_pre`), its heading's
//! (cos, sin), and, for every map row its disc may touch, the span of columns whose
//! centres are inside the disc — found with the CPU reference's own test
//! (`dx·dx + dy·dy > r·r` in f32, [`crate::fusion::cpu_mapper::fuse_stop`]), so the
//! GPU fuses exactly the same cells whatever its compiler does with the arithmetic
//! (fused multiply-add, reciprocal division). Then the list of bands of
//! [`FUSE_BAND_ROWS`] rows that hold at least one of those cells: the stop's work
//! items (one workgroup each) in its dispatch.

use glam::Vec2;

use crate::fusion::cpu_mapper::MapStop;
use crate::fusion::global_map::GlobalMap;
use crate::gpu::layout::{GpuStop, FUSE_BAND_ROWS, FUSE_WG_COLS, HIDDEN_PAD};
use crate::ism::network::Network;

/// Stops laid out for the fusion kernel: one record ("slot") per stop of a map
/// group, in the order pushed.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Binned {
    /// One record per slot.
    pub stops: Vec<GpuStop>,
    /// Column spans `[first, one past last]` per slot and row (see [`GpuStop::span_base`]).
    pub spans: Vec<[u32; 2]>,
    /// Concatenated per-slot band lists: a band is [`FUSE_BAND_ROWS`] rows of the
    /// slot's span table holding some disc cell, named by its first row's index in
    /// the table (a multiple of `FUSE_BAND_ROWS`). One work item each.
    pub bands: Vec<u32>,
    /// Per slot: `[index of its first band in bands, band count]`.
    pub band_ranges: Vec<[u32; 2]>,
    /// (cell, stop) pairs inside a disc: the cell updates of one map of each slot.
    pub cell_updates: u64,
    /// Lane steps the kernel takes over these cells: per row, the span's length
    /// rounded up to a multiple of [`FUSE_WG_COLS`] (`cell_updates / lane_steps` is
    /// the share of lanes doing useful work).
    pub lane_steps: u64,
}

/// The CPU reference's disc test for one cell, split by axis: the cell with centre
/// offsets dx = cx − x, dy = cy − y is inside iff !(dx·dx + dy·dy > r·r). Written
/// negated, as the reference's `if … > r * r { continue }` (the same answer for NaN).
#[inline]
#[allow(clippy::neg_cmp_op_on_partial_ord)]
fn inside(dx: f32, dy2: f32, r2: f32) -> bool {
    !(dx * dx + dy2 > r2)
}

/// x (or y) of the centre of column (or row) `i`, in `GlobalMap::cell_center`'s order.
#[inline]
fn centre(origin: f32, i: usize, cell_mm: f32) -> f32 {
    origin + (i as f32 + 0.5) * cell_mm
}

/// The columns of `row` in `[c0, c1]` whose centres lie in the disc of radius `r_mm`
/// around (x, y), as `[first, one past last]`, or `None`.
///
/// Exactly the cells [`crate::fusion::cpu_mapper::fuse_stop`] visits in that row: the
/// test is the same f32 expression, and along a row it is true on one interval
/// (dx grows with the column; dx² + dy² is monotone in |dx| under rounding), so a
/// guess from the circle equation is corrected by walking with the exact test.
pub fn row_span(
    map: &GlobalMap,
    x: f32,
    y: f32,
    r_mm: f32,
    row: usize,
    (c0, c1): (usize, usize),
) -> Option<[u32; 2]> {
    let r2 = r_mm * r_mm;
    let dy = centre(map.origin_mm[1], row, map.cell_mm) - y;
    let dy2 = dy * dy;
    let ox = map.origin_mm[0];
    let cm = map.cell_mm;
    let test = |col: usize| inside(centre(ox, col, cm) - x, dy2, r2);
    let clamp = |v: f32| -> usize {
        if v.is_nan() || v <= c0 as f32 {
            c0
        } else if v >= c1 as f32 {
            c1
        } else {
            v as usize
        }
    };
    // The column nearest x has the smallest |dx|; rounding may put it one off.
    let guess = clamp(((x - ox) / cm - 0.5).round());
    let mut best = guess;
    let mut best_d = (centre(ox, guess, cm) - x).abs();
    for c in [guess.saturating_sub(1).max(c0), (guess + 1).min(c1)] {
        let d = (centre(ox, c, cm) - x).abs();
        if d < best_d {
            best = c;
            best_d = d;
        }
    }
    if !test(best) {
        return None;
    }
    let half = (r2 - dy2).max(0.0).sqrt();
    // First inside column: walk from the circle's guess to where the test flips.
    let mut lo = clamp(((x - half - ox) / cm - 0.5).ceil()).min(best);
    if test(lo) {
        while lo > c0 && test(lo - 1) {
            lo -= 1;
        }
    } else {
        while !test(lo) {
            lo += 1; // stops at `best` at the latest
        }
    }
    let mut hi = clamp(((x + half - ox) / cm - 0.5).floor()).max(best);
    if test(hi) {
        while hi < c1 && test(hi + 1) {
            hi += 1;
        }
    } else {
        while !test(hi) {
            hi -= 1; // stops at `best` at the latest
        }
    }
    Some([lo as u32, hi as u32 + 1])
}

/// One stop's record: its pose, (cos θ, sin θ) by `f32::sin_cos` (as the CPU
/// reference) and the sensor half of the first layer; no spans yet.
pub fn stop_record(net: &Network, stop: &MapStop) -> GpuStop {
    let pre_raw = net.stop_pre(&stop.sensors);
    let mut pre = [0.0f32; HIDDEN_PAD];
    pre[..pre_raw.len()].copy_from_slice(&pre_raw);
    GpuStop {
        pos_mm: Vec2::new(stop.x_mm, stop.y_mm),
        cos_sin: stop.cos_sin(),
        pre: bytemuck::cast(pre),
        row0: 0,
        n_rows: 0,
        span_base: 0,
        map_base: 0,
    }
}

impl Binned {
    /// Appends one slot: `stop` on `map`'s grid with local-map radius `radius_mm`,
    /// its maps starting at `map_base` in the maps buffer.
    pub fn push_stop(
        &mut self,
        map: &GlobalMap,
        net: &Network,
        radius_mm: f32,
        stop: &MapStop,
        map_base: u32,
    ) {
        let r = radius_mm;
        let mut rec = stop_record(net, stop);
        rec.map_base = map_base;
        rec.span_base = self.spans.len() as u32;
        let band_base = self.bands.len() as u32;
        let cols = map.axis_range(stop.x_mm, r, map.origin_mm[0], map.cols);
        let rows = map.axis_range(stop.y_mm, r, map.origin_mm[1], map.rows);
        if let (Some(cr), Some((r0, r1))) = (cols, rows) {
            rec.row0 = r0 as u32;
            rec.n_rows = (r1 - r0 + 1) as u32;
            let band = FUSE_BAND_ROWS as usize;
            let mut band_used = false;
            for (dr, row) in (r0..=r1).enumerate() {
                if dr % band == 0 {
                    band_used = false;
                }
                let span = row_span(map, stop.x_mm, stop.y_mm, r, row, cr);
                self.spans.push(span.unwrap_or([0, 0]));
                let Some([lo, hi]) = span else { continue };
                self.cell_updates += u64::from(hi - lo);
                self.lane_steps += u64::from((hi - lo).div_ceil(FUSE_WG_COLS) * FUSE_WG_COLS);
                if !band_used {
                    band_used = true;
                    self.bands.push((dr - dr % band) as u32);
                }
            }
        }
        self.band_ranges
            .push([band_base, self.bands.len() as u32 - band_base]);
        self.stops.push(rec);
    }

    /// Appends another layout's slots after this one's (offsets fixed up).
    pub fn append(&mut self, other: Binned) {
        let span_off = self.spans.len() as u32;
        let band_off = self.bands.len() as u32;
        self.stops.extend(other.stops.into_iter().map(|mut s| {
            s.span_base += span_off;
            s
        }));
        self.band_ranges.extend(
            other
                .band_ranges
                .into_iter()
                .map(|[b, n]| [b + band_off, n]),
        );
        self.spans.extend(other.spans);
        self.bands.extend(other.bands);
        self.cell_updates += other.cell_updates;
        self.lane_steps += other.lane_steps;
    }

    /// Slots in the layout.
    pub fn len(&self) -> usize {
        self.stops.len()
    }

    /// Whether it holds no slot.
    pub fn is_empty(&self) -> bool {
        self.stops.is_empty()
    }
}

/// Lays out `stops` of one map (fused in this order; maps buffer base 0) for the
/// fusion kernel.
pub fn bin_stops(map: &GlobalMap, net: &Network, radius_mm: f32, stops: &[MapStop]) -> Binned {
    let mut out = Binned::default();
    for stop in stops {
        out.push_stop(map, net, radius_mm, stop, 0);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::constants::{ISM_HIDDEN, ISM_INPUTS};
    use crate::fusion::cpu_mapper::observed_mask;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn zero_net() -> Network {
        Network {
            w1: [[0.0; ISM_INPUTS]; ISM_HIDDEN],
            b1: [0.0; ISM_HIDDEN],
            w2: [0.0; ISM_HIDDEN],
            b2: 0.0,
            reading_max: 1023.0,
        }
    }

    fn random_stops(rng: &mut ChaCha8Rng, map: &GlobalMap, n: usize) -> Vec<MapStop> {
        let w = map.cols as f32 * map.cell_mm;
        let h = map.rows as f32 * map.cell_mm;
        (0..n)
            .map(|i| {
                // Every fourth stop exactly on a cell centre, a cell edge or the map edge.
                let (x, y) = match i % 4 {
                    0 => (
                        map.origin_mm[0] + rng.gen_range(-100.0..w + 100.0),
                        map.origin_mm[1] + rng.gen_range(-100.0..h + 100.0),
                    ),
                    1 => {
                        let c =
                            map.cell_center(rng.gen_range(0..map.cols), rng.gen_range(0..map.rows));
                        (c[0], c[1])
                    }
                    2 => (
                        map.origin_mm[0] + rng.gen_range(0..=map.cols) as f32 * map.cell_mm,
                        map.origin_mm[1] + rng.gen_range(0..=map.rows) as f32 * map.cell_mm,
                    ),
                    _ => (
                        map.origin_mm[0] + [0.0, w][rng.gen_range(0..2)],
                        map.origin_mm[1] + rng.gen_range(0.0..h),
                    ),
                };
                MapStop {
                    x_mm: x,
                    y_mm: y,
                    theta_rad: rng.gen_range(-3.2..3.2),
                    sensors: [0.0; 8],
                }
            })
            .collect()
    }

    /// Spans mark exactly the cells of the CPU reference's disc test.
    #[test]
    fn spans_equal_cpu_disc_test() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for (cols, rows, cell, origin, r) in [
            (200usize, 150usize, 1.0f32, [0.0f32, 0.0f32], 85.0f32),
            (97, 61, 2.5, [-13.3, 40.7], 85.0),
            (333, 120, 0.7, [5.0, -2.0], 31.3),
            (40, 40, 10.0, [0.0, 0.0], 85.0),
        ] {
            let map = GlobalMap::new(cols, rows, cell, origin);
            for stop in random_stops(&mut rng, &map, 60) {
                let want = observed_mask(&map, r, std::slice::from_ref(&stop));
                let b = bin_stops(&map, &zero_net(), r, std::slice::from_ref(&stop));
                let mut got = vec![false; cols * rows];
                let st = b.stops[0];
                for k in 0..st.n_rows as usize {
                    let [lo, hi] = b.spans[st.span_base as usize + k];
                    for c in lo..hi {
                        got[(st.row0 as usize + k) * cols + c as usize] = true;
                    }
                }
                assert_eq!(got, want, "map {cols}x{rows} cell {cell} stop {stop:?}");
                let n = want.iter().filter(|&&v| v).count() as u64;
                assert_eq!(b.cell_updates, n);
            }
        }
    }

    /// Every row holding a disc cell lies in exactly one of its stop's bands, and
    /// no band is empty.
    #[test]
    fn bands_cover_discs_once() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let map = GlobalMap::new(150, 90, 1.0, [0.0, 0.0]);
        let stops = random_stops(&mut rng, &map, 40);
        let b = bin_stops(&map, &zero_net(), 40.0, &stops);
        let band = FUSE_BAND_ROWS as usize;
        for (si, stop) in stops.iter().enumerate() {
            let rec = b.stops[si];
            let [base, n] = b.band_ranges[si];
            let bands = &b.bands[base as usize..(base + n) as usize];
            let mask = observed_mask(&map, 40.0, std::slice::from_ref(stop));
            let mut rows_needed: Vec<usize> = mask
                .iter()
                .enumerate()
                .filter(|(_, &m)| m)
                .map(|(i, _)| i / map.cols - rec.row0 as usize)
                .collect();
            rows_needed.dedup();
            let mut covered: Vec<usize> = Vec::new();
            for &first in bands {
                assert_eq!(first as usize % band, 0, "stop {si}: band not aligned");
                let rows: Vec<usize> = (first as usize..(first as usize + band))
                    .filter(|dr| rows_needed.contains(dr))
                    .collect();
                assert!(!rows.is_empty(), "stop {si}: empty band {first}");
                covered.extend(rows);
            }
            assert_eq!(covered, rows_needed, "stop {si}: rows covered differ");
        }
    }
}
