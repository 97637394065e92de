//! The training curve (block MSE every D samples) as CSV and as a PNG plot.

use std::io::Write;
use std::path::Path;

use crate::ism::trainer::CurvePoint;
use crate::output::font;
use crate::output::grey::GreyImage;
use crate::output::{atomic, png};
use crate::Result;

/// The CSV text: `samples,block_mse,learning_rate`, one row per block.
pub fn curve_csv(curve: &[CurvePoint]) -> String {
    let mut s = String::from("samples,block_mse,learning_rate\n");
    for p in curve {
        s.push_str(&format!(
            "{},{:.6},{:.6}\n",
            p.samples, p.block_mse, p.learning_rate
        ));
    }
    s
}

/// Writes the CSV atomically.
pub fn write_curve_csv(path: &Path, curve: &[CurvePoint]) -> Result<()> {
    let text = curve_csv(curve);
    atomic::write_file(path, |w: &mut dyn Write| w.write_all(text.as_bytes()))
}

/// Plot size, pixels.
const W: usize = 720;
const H: usize = 420;
const LEFT: usize = 64;
const RIGHT: usize = 20;
const TOP: usize = 34;
const BOTTOM: usize = 44;

/// A line plot of the block MSE against training samples (each block in grey, a running
/// mean in black), with the target as a dashed line; `title` is drawn above it.
///
/// `baseline`, if given, is drawn as a dotted line: the MSE of a network that answers
/// its prior p0 everywhere, p0·(1 − p0), so the curve can be read against it.
pub fn curve_image(
    curve: &[CurvePoint],
    target_mse: f64,
    baseline: Option<f64>,
    title: &str,
) -> GreyImage {
    let mut img = GreyImage::new(W, H, 255);
    let (pw, ph) = (W - LEFT - RIGHT, H - TOP - BOTTOM);
    let x_max = curve.last().map_or(1, |p| p.samples).max(1) as f64;
    let y_top = curve
        .iter()
        .map(|p| p.block_mse)
        .filter(|v| v.is_finite())
        .fold(target_mse.max(baseline.unwrap_or(0.0)) * 1.3, f64::max);
    let y_step = nice_step(y_top / 5.0);
    let y_max = (y_top / y_step).ceil() * y_step;
    let x_step = nice_step(x_max / 6.0);

    let px = |x: f64| LEFT as f64 + x / x_max * pw as f64;
    let py = |y: f64| (TOP + ph) as f64 - y / y_max * ph as f64;

    // Grid, ticks and labels.
    let mut y = 0.0;
    while y <= y_max + 1e-12 {
        let yy = py(y).round() as i64;
        for xx in (LEFT..LEFT + pw).step_by(4) {
            img.put(xx as i64, yy, 215);
        }
        let label = format!("{y:.3}");
        let lw = font::text_width(&label, 1) as i64;
        img.draw_text(LEFT as i64 - 6 - lw, yy - 3, &label, 1, 0);
        y += y_step;
    }
    let mut x = 0.0;
    while x <= x_max + 1e-9 {
        let xx = px(x).round() as i64;
        for k in 0..5 {
            img.put(xx, (TOP + ph) as i64 + k, 0);
        }
        let label = si(x);
        let lw = font::text_width(&label, 1) as i64;
        img.draw_text(xx - lw / 2, (TOP + ph) as i64 + 8, &label, 1, 0);
        x += x_step;
    }
    // Axes.
    line(
        &mut img,
        LEFT as i64,
        TOP as i64,
        LEFT as i64,
        (TOP + ph) as i64,
        0,
    );
    line(
        &mut img,
        LEFT as i64,
        (TOP + ph) as i64,
        (LEFT + pw) as i64,
        (TOP + ph) as i64,
        0,
    );
    // Target, dashed.
    let ty = py(target_mse).round() as i64;
    for xx in LEFT..LEFT + pw {
        if (xx / 6) % 2 == 0 {
            img.put(xx as i64, ty, 110);
        }
    }
    let tl = format!("target {target_mse}");
    img.draw_text(
        (LEFT + pw) as i64 - font::text_width(&tl, 1) as i64 - 2,
        ty - 11,
        &tl,
        1,
        60,
    );
    if let Some(b) = baseline.filter(|b| b.is_finite() && *b <= y_max) {
        let by = py(b).round() as i64;
        for xx in (LEFT..LEFT + pw).step_by(3) {
            img.put(xx as i64, by, 80);
        }
        let bl = format!("prior only {b:.4}");
        img.draw_text(
            (LEFT + pw) as i64 - font::text_width(&bl, 1) as i64 - 2,
            by - 11,
            &bl,
            1,
            60,
        );
    }
    // The curve: every block in light grey, a running mean over SMOOTH blocks in black.
    let pts: Vec<(f64, f64)> = curve
        .iter()
        .filter(|p| p.block_mse.is_finite())
        .map(|p| (p.samples as f64, p.block_mse))
        .collect();
    let smooth = running_mean(&pts.iter().map(|p| p.1).collect::<Vec<_>>(), SMOOTH);
    for (ys, grey) in [
        (pts.iter().map(|p| p.1).collect::<Vec<_>>(), 185u8),
        (smooth, 0u8),
    ] {
        let mut prev: Option<(i64, i64)> = None;
        for (p, y) in pts.iter().zip(ys) {
            let q = (px(p.0).round() as i64, py(y).round() as i64);
            match prev {
                Some(a) => line(&mut img, a.0, a.1, q.0, q.1, grey),
                None => img.put(q.0, q.1, grey),
            }
            prev = Some(q);
        }
    }
    let legend = format!("grey: each block; black: mean of {SMOOTH} blocks");
    img.draw_text(
        (LEFT + pw) as i64 - font::text_width(&legend, 1) as i64 - 2,
        TOP as i64 + 4,
        &legend,
        1,
        0,
    );
    img.draw_text(LEFT as i64, 10, title, 1, 0);
    let xl = "training samples";
    img.draw_text(
        (LEFT + pw / 2) as i64 - font::text_width(xl, 1) as i64 / 2,
        (H - 16) as i64,
        xl,
        1,
        0,
    );
    img.draw_text(6, TOP as i64 - 14, "block MSE", 1, 0);
    img
}

/// Writes the plot as PNG, atomically.
pub fn write_curve_png(
    path: &Path,
    curve: &[CurvePoint],
    target_mse: f64,
    baseline: Option<f64>,
    title: &str,
) -> Result<()> {
    png::write_png(path, &curve_image(curve, target_mse, baseline, title))
}

/// Blocks averaged by the plot's black line.
pub const SMOOTH: usize = 25;

/// Centred running mean over `w` values (fewer at the ends).
fn running_mean(v: &[f64], w: usize) -> Vec<f64> {
    let half = w / 2;
    (0..v.len())
        .map(|i| {
            let lo = i.saturating_sub(half);
            let hi = (i + half + 1).min(v.len());
            v[lo..hi].iter().sum::<f64>() / (hi - lo) as f64
        })
        .collect()
}

/// A 1-2-5 step at or above `raw`.
fn nice_step(raw: f64) -> f64 {
    if !(raw.is_finite() && raw > 0.0) {
        return 1.0;
    }
    let mag = 10f64.powf(raw.log10().floor());
    let r = raw / mag;
    let m = if r <= 1.0 {
        1.0
    } else if r <= 2.0 {
        2.0
    } else if r <= 5.0 {
        5.0
    } else {
        10.0
    };
    m * mag
}

/// 1500000 → "1.5M", 2000 → "2k".
fn si(x: f64) -> String {
    let trim = |v: f64| {
        let s = format!("{v:.1}");
        s.strip_suffix(".0").map(str::to_string).unwrap_or(s)
    };
    if x >= 1e6 {
        format!("{}M", trim(x / 1e6))
    } else if x >= 1e3 {
        format!("{}k", trim(x / 1e3))
    } else {
        trim(x)
    }
}

/// A one-pixel line (Bresenham), clipped. Hand-written on purpose: `imageproc`'s
/// `draw_line_segment_mut` does the same for `image` buffers only, and brings
/// `nalgebra` and some 25 crates for these 20 lines.
pub(crate) fn line(img: &mut GreyImage, x0: i64, y0: i64, x1: i64, y1: i64, v: u8) {
    let (dx, dy) = ((x1 - x0).abs(), -(y1 - y0).abs());
    let (sx, sy) = (if x0 < x1 { 1 } else { -1 }, if y0 < y1 { 1 } else { -1 });
    let (mut x, mut y, mut err) = (x0, y0, dx + dy);
    loop {
        img.put(x, y, v);
        if x == x1 && y == y1 {
            break;
        }
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x += sx;
        }
        if e2 <= dx {
            err += dx;
            y += sy;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_and_labels() {
        assert_eq!(nice_step(0.013), 0.02);
        assert_eq!(nice_step(3.0e6), 5.0e6);
        assert_eq!(si(1_500_000.0), "1.5M");
        assert_eq!(si(2000.0), "2k");
    }

    #[test]
    fn csv_has_a_row_per_block() {
        let c = [
            CurvePoint {
                samples: 10,
                block_mse: 0.2,
                learning_rate: 0.5,
            },
            CurvePoint {
                samples: 20,
                block_mse: 0.1,
                learning_rate: 0.4,
            },
        ];
        let s = curve_csv(&c);
        assert_eq!(s.lines().count(), 3);
        assert!(s.lines().nth(2).unwrap().starts_with("20,0.100000,"));
    }
}
