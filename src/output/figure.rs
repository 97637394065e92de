//! Side-by-side figures: several grey images in a row, each with a small label above
//! it, and optionally a table of values drawn under them (one column per image),
//! all lettered with the built-in bitmap font.

use std::path::Path;

use crate::error::Result;
use crate::output::font;
use crate::output::grey::GreyImage;
use crate::output::png;

/// Figure background grey.
pub const BACKGROUND: u8 = 255;
/// Text grey.
pub const INK: u8 = 0;
/// Grey of the frame drawn around each image (so a free map stands out from the page).
pub const FRAME: u8 = 128;
/// Grey of the table's row separators.
pub const RULE: u8 = 200;

/// One image of a figure with its label.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    /// Text above the image.
    pub label: String,
    /// The image (row 0 = top).
    pub image: GreyImage,
}

/// A table drawn under the panels: one row per `row_labels` entry, one column per panel.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Table {
    /// Row names, drawn left of the panels.
    pub row_labels: Vec<String>,
    /// `cells[panel][row]`; a missing entry is drawn empty.
    pub cells: Vec<Vec<String>>,
}

/// The text scale chosen for panels of this width: one font pixel per 200 image
/// pixels, from 1 to 4.
pub fn auto_scale(max_panel_width: usize) -> usize {
    (max_panel_width / 200).clamp(1, 4)
}

/// Where a figure's parts go.
struct Layout {
    s: usize,
    margin: usize,
    gap: usize,
    line: usize,
    left: usize,
    col_w: Vec<usize>,
    max_h: usize,
    label_h: usize,
    width: usize,
    height: usize,
    n_rows: usize,
}

fn table_cell(t: &Table, p: usize, r: usize) -> String {
    t.cells
        .get(p)
        .and_then(|c| c.get(r))
        .cloned()
        .unwrap_or_default()
}

/// The layout of panels of sizes and labels `dims` (width, height, label).
fn layout(dims: &[(usize, usize, &str)], table: Option<&Table>, scale: Option<usize>) -> Layout {
    let max_w = dims.iter().map(|d| d.0).max().unwrap_or(0);
    let s = scale.unwrap_or_else(|| auto_scale(max_w)).max(1);
    let margin = 4 * s;
    let gap = 6 * s;
    let line = font::LINE_HEIGHT * s + 2 * s;
    let left = match table {
        Some(t) if !t.row_labels.is_empty() => {
            t.row_labels
                .iter()
                .map(|l| font::text_width(l, s))
                .max()
                .unwrap_or(0)
                + gap
        }
        _ => 0,
    };
    let n_rows = table.map_or(0, |t| t.row_labels.len());
    let col_w: Vec<usize> = dims
        .iter()
        .enumerate()
        .map(|(i, d)| {
            let mut w = (d.0 + 2).max(font::text_width(d.2, s));
            if let Some(t) = table {
                for r in 0..n_rows {
                    w = w.max(font::text_width(&table_cell(t, i, r), s));
                }
            }
            w
        })
        .collect();
    let max_h = dims.iter().map(|d| d.1 + 2).max().unwrap_or(0);
    let label_h = font::text_height(s) + margin;
    let width =
        margin + left + col_w.iter().sum::<usize>() + gap * dims.len().saturating_sub(1) + margin;
    let table_h = if n_rows > 0 {
        margin + n_rows * line
    } else {
        0
    };
    let height = margin + label_h + max_h + table_h + margin;
    Layout {
        s,
        margin,
        gap,
        line,
        left,
        col_w,
        max_h,
        label_h,
        width,
        height,
        n_rows,
    }
}

/// The size (width, height) in pixels that [`side_by_side`] gives panels of sizes and
/// labels `dims` (width, height, label), without drawing it: to check a figure's
/// memory before making it.
pub fn figure_size(
    dims: &[(usize, usize, &str)],
    table: Option<&Table>,
    scale: Option<usize>,
) -> (usize, usize) {
    let l = layout(dims, table, scale);
    (l.width.max(1), l.height.max(1))
}

/// Lays out `panels` left to right, labels above, `table` (if any) below, with text at
/// `scale` (font pixel size; `None` chooses [`auto_scale`]). Images are top-aligned
/// and centred in their column, each inside a one-pixel frame.
pub fn side_by_side(panels: &[Panel], table: Option<&Table>, scale: Option<usize>) -> GreyImage {
    let dims: Vec<(usize, usize, &str)> = panels
        .iter()
        .map(|p| (p.image.width, p.image.height, p.label.as_str()))
        .collect();
    let Layout {
        s,
        margin,
        gap,
        line,
        left,
        col_w,
        max_h,
        label_h,
        width,
        height,
        n_rows,
    } = layout(&dims, table, scale);
    let cell = table_cell;
    let mut fig = GreyImage::new(width.max(1), height.max(1), BACKGROUND);

    let top_img = (margin + label_h) as i64;
    let top_table = top_img + (max_h + margin) as i64;
    let mut x = (margin + left) as i64;
    for (i, p) in panels.iter().enumerate() {
        let w = col_w[i] as i64;
        let lw = font::text_width(&p.label, s) as i64;
        fig.draw_text(x + (w - lw) / 2, margin as i64, &p.label, s, INK);
        let iw = (p.image.width + 2) as i64;
        let ix = x + (w - iw) / 2;
        fig.outline_rect(ix, top_img, p.image.width + 2, p.image.height + 2, FRAME);
        fig.blit(&p.image, ix + 1, top_img + 1);
        if let Some(t) = table {
            for r in 0..n_rows {
                let text = cell(t, i, r);
                let tw = font::text_width(&text, s) as i64;
                let y = top_table + (r * line) as i64 + s as i64;
                fig.draw_text(x + (w - tw) / 2, y, &text, s, INK);
            }
        }
        x += w + gap as i64;
    }
    if let Some(t) = table {
        for (r, label) in t.row_labels.iter().enumerate() {
            let y = top_table + (r * line) as i64;
            fig.draw_text(margin as i64, y + s as i64, label, s, INK);
            if r > 0 {
                let rule_w = width - 2 * margin;
                fig.fill_rect(margin as i64, y - 1, rule_w, 1, RULE);
            }
        }
    }
    fig
}

/// Builds the figure with [`side_by_side`] and writes it as PNG, atomically.
pub fn write_side_by_side(
    path: impl AsRef<Path>,
    panels: &[Panel],
    table: Option<&Table>,
    scale: Option<usize>,
) -> Result<()> {
    png::write_png(path, &side_by_side(panels, table, scale))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn panels_are_placed_left_to_right_with_frames() {
        let a = GreyImage::new(10, 6, 0);
        let b = GreyImage::new(10, 6, 100);
        let panels = [
            Panel {
                label: "a".into(),
                image: a,
            },
            Panel {
                label: "b".into(),
                image: b,
            },
        ];
        let fig = side_by_side(&panels, None, Some(1));
        // Both images' pixels appear, a's left of b's.
        let xs = |v: u8| -> Vec<usize> {
            (0..fig.width)
                .filter(|&x| (0..fig.height).any(|y| fig.get(x, y) == Some(v)))
                .collect()
        };
        let xa = xs(0);
        let xb = xs(100);
        assert_eq!(xb.len(), 10);
        assert!(xa.iter().any(|&x| x < xb[0]));
        assert!(xs(FRAME).len() >= 24, "two frames of 12 px");
    }

    #[test]
    fn table_widens_columns_and_adds_rows() {
        let panels = [Panel {
            label: "x".into(),
            image: GreyImage::new(4, 4, 0),
        }];
        let table = Table {
            row_labels: vec!["accuracy".into(), "roc_auc".into()],
            cells: vec![vec!["0.9512".into(), "0.9731".into()]],
        };
        let plain = side_by_side(&panels, None, Some(1));
        let fig = side_by_side(&panels, Some(&table), Some(1));
        assert!(fig.width > plain.width + font::text_width("accuracy", 1));
        assert!(fig.height >= plain.height + 2 * font::LINE_HEIGHT);
    }
}
