//! An 8-bit grey image in screen order (row 0 = top), with the few drawing operations
//! the figures need, and the conversions from maps (row 0 = lowest y) to images.

use crate::output::font;

/// Grey level of p = 0 (free) in map images: 254 (docs/quality.md).
pub const GREY_FREE: u8 = 254;
/// Grey level of p = 1 (occupied) in map images.
pub const GREY_OCCUPIED: u8 = 0;

/// An 8-bit grey image, row-major, row 0 = top of the picture.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GreyImage {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Pixels, row-major, `pixels[y·width + x]`, y = 0 at the top.
    pub pixels: Vec<u8>,
}

/// Grey level of an occupancy probability: round(254·(1 − p)), occupied dark
/// (docs/quality.md). `p` is clamped to [0, 1]; NaN is drawn as ½ (127).
#[inline]
pub fn probability_to_grey(p: f32) -> u8 {
    let p = if p.is_nan() { 0.5 } else { p.clamp(0.0, 1.0) };
    (254.0 * (1.0 - f64::from(p))).round() as u8
}

impl GreyImage {
    /// A `width × height` image filled with `value`.
    pub fn new(width: usize, height: usize, value: u8) -> Self {
        GreyImage {
            width,
            height,
            pixels: vec![value; width * height],
        }
    }

    /// The pixel at (x, y), y = 0 at the top; `None` outside the image.
    pub fn get(&self, x: usize, y: usize) -> Option<u8> {
        (x < self.width && y < self.height).then(|| self.pixels[y * self.width + x])
    }

    /// Sets the pixel at (x, y) if it lies inside the image (clipped otherwise).
    #[inline]
    pub fn put(&mut self, x: i64, y: i64, value: u8) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            self.pixels[y as usize * self.width + x as usize] = value;
        }
    }

    /// Fills the rectangle with top-left corner (x, y) and size w × h, clipped.
    pub fn fill_rect(&mut self, x: i64, y: i64, w: usize, h: usize, value: u8) {
        for yy in y..y + h as i64 {
            for xx in x..x + w as i64 {
                self.put(xx, yy, value);
            }
        }
    }

    /// Draws a one-pixel rectangle outline, clipped.
    pub fn outline_rect(&mut self, x: i64, y: i64, w: usize, h: usize, value: u8) {
        if w == 0 || h == 0 {
            return;
        }
        let (x1, y1) = (x + w as i64 - 1, y + h as i64 - 1);
        for xx in x..=x1 {
            self.put(xx, y, value);
            self.put(xx, y1, value);
        }
        for yy in y..=y1 {
            self.put(x, yy, value);
            self.put(x1, yy, value);
        }
    }

    /// Copies `src` with its top-left corner at (x, y), clipped.
    pub fn blit(&mut self, src: &GreyImage, x: i64, y: i64) {
        for sy in 0..src.height {
            for sx in 0..src.width {
                self.put(
                    x + sx as i64,
                    y + sy as i64,
                    src.pixels[sy * src.width + sx],
                );
            }
        }
    }

    /// Draws `text` with the built-in 5×7 font, top-left corner at (x, y), each font
    /// pixel a `scale × scale` block (scale ≥ 1), clipped. See [`font::text_width`].
    pub fn draw_text(&mut self, x: i64, y: i64, text: &str, scale: usize, value: u8) {
        font::draw_text(self, x, y, text, scale, value);
    }

    /// An image of a map: probabilities row-major with row 0 = lowest y (the map's
    /// convention), drawn with [`probability_to_grey`] and flipped so that image
    /// row 0 is the top of the map (highest y).
    ///
    /// # Panics
    /// If `probs.len() != cols·rows` (a bug in the caller).
    pub fn from_map(probs: &[f32], cols: usize, rows: usize) -> Self {
        assert_eq!(
            probs.len(),
            cols * rows,
            "GreyImage::from_map: size mismatch"
        );
        let mut img = GreyImage::new(cols, rows, 0);
        for row in 0..rows {
            let y = rows - 1 - row;
            let src = &probs[row * cols..(row + 1) * cols];
            let dst = &mut img.pixels[y * cols..(y + 1) * cols];
            for (d, &p) in dst.iter_mut().zip(src) {
                *d = probability_to_grey(p);
            }
        }
        img
    }

    /// An image of a ground-truth raster (row-major, row 0 = lowest y, nonzero =
    /// occupied): occupied 0, free 254, as a map with p = 1 / p = 0 would be drawn.
    ///
    /// # Panics
    /// If `truth.len() != cols·rows`.
    pub fn from_truth(truth: &[u8], cols: usize, rows: usize) -> Self {
        assert_eq!(
            truth.len(),
            cols * rows,
            "GreyImage::from_truth: size mismatch"
        );
        let probs: Vec<f32> = truth
            .iter()
            .map(|&g| if g != 0 { 1.0 } else { 0.0 })
            .collect();
        GreyImage::from_map(&probs, cols, rows)
    }

    /// The ground truth with the evaluation region marked (docs/quality.md): inside the
    /// region occupied 0 and free 254; outside it occupied 96 and free 205 (the ROS
    /// "unknown" grey), so the region's outline is visible. Row conventions as
    /// [`GreyImage::from_truth`]; `region` is in map order too.
    ///
    /// # Panics
    /// If `truth` or `region` is not `cols·rows` long.
    pub fn from_truth_region(truth: &[u8], region: &[bool], cols: usize, rows: usize) -> Self {
        assert_eq!(
            truth.len(),
            cols * rows,
            "GreyImage::from_truth_region: size mismatch"
        );
        assert_eq!(
            region.len(),
            cols * rows,
            "GreyImage::from_truth_region: size mismatch"
        );
        let mut img = GreyImage::new(cols, rows, 0);
        for row in 0..rows {
            let y = rows - 1 - row;
            for col in 0..cols {
                let i = row * cols + col;
                img.pixels[y * cols + col] = match (truth[i] != 0, region[i]) {
                    (true, true) => GREY_OCCUPIED,
                    (false, true) => GREY_FREE,
                    (true, false) => 96,
                    (false, false) => 205,
                };
            }
        }
        img
    }
}
