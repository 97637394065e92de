//! CPU-side preparation of a batch of stops for the fusion kernel (no wgpu here).
//!
//! For each stop: its per-stop network half (`Network::stop_pre`), its heading's
//! (cos, sin), and, for every map row its disc may touch, the span of columns whose
//! centres are inside the disc — found with the CPU reference's own test
//! (`dx·dx + dy·dy > r·r` in f32, [`crate::fusion::cpu_mapper::fuse_stop`]), so the
//! GPU fuses exactly the same cells whatever its compiler does with the arithmetic
//! (fused multiply-add, reciprocal division). Then the list of tiles of
//! [`TILE_W`] × [`TILE_H`] cells that hold at least one of those cells: the
//! workgroups of the stop's dispatch.

use crate::fusion::cpu_mapper::{FusionParams, MapStop};
use crate::fusion::global_map::GlobalMap;
use crate::gpu::layout::{pack_tile, GpuStop, HIDDEN_PAD, MAX_WORKGROUPS_PER_DIM, TILE_H, TILE_W};
use crate::ism::network::Network;

/// A batch of stops laid out for the fusion kernel.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Binned {
    /// One record per stop, in log order (index = position in the batch).
    pub stops: Vec<GpuStop>,
    /// Column spans `[first, one past last]` per stop and row (see [`GpuStop::span_base`]).
    pub spans: Vec<[u32; 2]>,
    /// Concatenated per-stop tile lists, packed with [`pack_tile`].
    pub stop_tiles: Vec<u32>,
    /// (cell, stop) pairs inside a disc: the cell updates this batch performs.
    pub cell_updates: u64,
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
/// reference) and the sensor half of the first layer; no spans or tiles yet.
pub fn stop_record(net: &Network, stop: &MapStop) -> GpuStop {
    let pre_raw = net.stop_pre(&stop.sensors);
    let mut pre = [0.0f32; HIDDEN_PAD];
    pre[..pre_raw.len()].copy_from_slice(&pre_raw);
    let (sin_t, cos_t) = stop.theta_rad.sin_cos();
    GpuStop {
        pos_mm: [stop.x_mm, stop.y_mm],
        cos_sin: [cos_t, sin_t],
        pre: bytemuck::cast(pre),
        row0: 0,
        n_rows: 0,
        span_base: 0,
        tile_base: 0,
        n_tiles: 0,
        groups_x: 1,
        _pad: [0; 2],
    }
}

/// Lays out `stops` (fused in this order) for the fusion kernel.
pub fn bin_stops(
    map: &GlobalMap,
    net: &Network,
    params: &FusionParams,
    stops: &[MapStop],
) -> Binned {
    let r = params.radius_mm;
    let tw = TILE_W as usize;
    let th = TILE_H as usize;
    let mut out = Binned {
        stops: Vec::with_capacity(stops.len()),
        ..Binned::default()
    };
    for stop in stops {
        let mut rec = stop_record(net, stop);
        rec.span_base = out.spans.len() as u32;
        rec.tile_base = out.stop_tiles.len() as u32;
        let cols = map.axis_range(stop.x_mm, r, map.origin_mm[0], map.cols);
        let rows = map.axis_range(stop.y_mm, r, map.origin_mm[1], map.rows);
        if let (Some(cr), Some((r0, r1))) = (cols, rows) {
            rec.row0 = r0 as u32;
            rec.n_rows = (r1 - r0 + 1) as u32;
            // Per tile row: the union of its rows' spans (an interval: the disc is convex).
            let mut band: Option<(usize, u32, u32)> = None;
            let flush = |band: Option<(usize, u32, u32)>, tiles: &mut Vec<u32>| {
                if let Some((ty, lo, hi)) = band {
                    for tx in lo as usize / tw..=(hi as usize - 1) / tw {
                        tiles.push(pack_tile(tx, ty));
                    }
                }
            };
            for row in r0..=r1 {
                let span = row_span(map, stop.x_mm, stop.y_mm, r, row, cr);
                out.spans.push(span.unwrap_or([0, 0]));
                let Some([lo, hi]) = span else { continue };
                out.cell_updates += u64::from(hi - lo);
                let ty = row / th;
                band = match band {
                    Some((bty, blo, bhi)) if bty == ty => Some((ty, blo.min(lo), bhi.max(hi))),
                    other => {
                        flush(other, &mut out.stop_tiles);
                        Some((ty, lo, hi))
                    }
                };
            }
            flush(band, &mut out.stop_tiles);
        }
        rec.n_tiles = out.stop_tiles.len() as u32 - rec.tile_base;
        rec.groups_x = rec.n_tiles.clamp(1, MAX_WORKGROUPS_PER_DIM);
        out.stops.push(rec);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::constants::{ISM_HIDDEN, ISM_INPUTS};
    use crate::fusion::cpu_mapper::{observed_mask, PriorMode};
    use crate::fusion::rule::FusionRule;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn zero_net() -> Network {
        Network {
            w1: [[0.0; ISM_INPUTS]; ISM_HIDDEN],
            b1: [0.0; ISM_HIDDEN],
            w2: [0.0; ISM_HIDDEN],
            b2: 0.0,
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
            let params = FusionParams::new(FusionRule::Bayes, PriorMode::None, 0.5, 1e-3, None, r);
            for stop in random_stops(&mut rng, &map, 60) {
                let want = observed_mask(&map, r, std::slice::from_ref(&stop));
                let b = bin_stops(&map, &zero_net(), &params, std::slice::from_ref(&stop));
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

    /// Every covered cell lies in one of its stop's tiles, listed once.
    #[test]
    fn stop_tiles_cover_discs_once() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let map = GlobalMap::new(150, 90, 1.0, [0.0, 0.0]);
        let params = FusionParams::new(FusionRule::Bayes, PriorMode::None, 0.5, 1e-3, None, 40.0);
        let stops = random_stops(&mut rng, &map, 40);
        let b = bin_stops(&map, &zero_net(), &params, &stops);
        for (si, stop) in stops.iter().enumerate() {
            let rec = b.stops[si];
            let tiles =
                &b.stop_tiles[rec.tile_base as usize..(rec.tile_base + rec.n_tiles) as usize];
            let mut sorted = tiles.to_vec();
            sorted.sort_unstable();
            sorted.dedup();
            assert_eq!(sorted.len(), tiles.len(), "stop {si}: a tile listed twice");
            let mask = observed_mask(&map, 40.0, std::slice::from_ref(stop));
            let mut needed: Vec<u32> = mask
                .iter()
                .enumerate()
                .filter(|(_, &m)| m)
                .map(|(i, _)| {
                    pack_tile(
                        (i % map.cols) / TILE_W as usize,
                        (i / map.cols) / TILE_H as usize,
                    )
                })
                .collect();
            needed.sort_unstable();
            needed.dedup();
            assert_eq!(
                sorted, needed,
                "stop {si}: tiles differ from the covered ones"
            );
        }
    }
}
