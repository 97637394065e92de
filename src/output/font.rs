//! Text for labels and numbers in figures: the public-domain 8×8 bitmap font of the
//! `font8x8` crate (IBM-PC style glyphs, 7 columns of ink and one of spacing; row 7
//! holds the descenders of g, j, p, q, y, `,` and `;`).
//!
//! Printable ASCII is drawn; anything else is drawn as `?`. Each character advances
//! [`ADVANCE`] pixels; a line is [`LINE_HEIGHT`] pixels.

use font8x8::legacy::BASIC_LEGACY;

use crate::output::grey::GreyImage;

/// Glyph cell width, pixels (at scale 1), spacing column included.
pub const GLYPH_WIDTH: usize = 8;
/// Glyph height including the descender row, pixels.
pub const GLYPH_HEIGHT: usize = 8;
/// Horizontal advance per character, pixels.
pub const ADVANCE: usize = GLYPH_WIDTH;
/// Line height, pixels.
pub const LINE_HEIGHT: usize = GLYPH_HEIGHT + 1;

/// The glyph of `c`: 8 rows, top first, bit k of a row = ink at column k (printable
/// ASCII; anything else is `?`).
pub fn glyph(c: char) -> [u8; GLYPH_HEIGHT] {
    let code = c as u32;
    let code = if (32..=126).contains(&code) {
        code
    } else {
        '?' as u32
    };
    BASIC_LEGACY[code as usize]
}

/// Width in pixels of `text` drawn at `scale` (a few glyphs, such as `*`, ink the
/// spacing column too; 0 for "").
pub fn text_width(text: &str, scale: usize) -> usize {
    text.chars().count() * ADVANCE * scale.max(1)
}

/// Height in pixels of one line drawn at `scale` (glyph incl. descender).
pub fn text_height(scale: usize) -> usize {
    GLYPH_HEIGHT * scale.max(1)
}

/// Draws `text` on `img` with its top-left corner at (x, y), each font pixel a
/// `scale × scale` block, in grey `value`; clipped at the image's edges.
pub fn draw_text(img: &mut GreyImage, x: i64, y: i64, text: &str, scale: usize, value: u8) {
    let s = scale.max(1);
    for (i, c) in text.chars().enumerate() {
        let gx = x + (i * ADVANCE * s) as i64;
        for (gy, row) in glyph(c).iter().enumerate() {
            for px in 0..GLYPH_WIDTH {
                if row >> px & 1 == 1 {
                    img.fill_rect(gx + (px * s) as i64, y + (gy * s) as i64, s, s, value);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn printable_glyphs_have_ink_and_are_distinct() {
        let glyphs: Vec<_> = (33u8..=126)
            .map(|c| (c as char, glyph(c as char)))
            .collect();
        for (i, (c, g)) in glyphs.iter().enumerate() {
            assert!(g.iter().any(|&r| r != 0), "{c:?} is blank");
            for (d, h) in &glyphs[i + 1..] {
                assert_ne!(g, h, "{c:?} and {d:?} are equal");
            }
        }
        assert_eq!(glyph(' '), [0; 8]);
        assert_eq!(glyph('é'), glyph('?'));
    }

    #[test]
    fn text_is_drawn_at_scale_and_clipped() {
        let mut img = GreyImage::new(20, 20, 255);
        draw_text(&mut img, 0, 0, "1", 2, 0);
        // '1' row 0 is 0x0C: ink at font x = 2, 3 → pixels 4..8 at scale 2.
        assert_eq!(img.get(4, 0), Some(0));
        assert_eq!(img.get(7, 1), Some(0));
        assert_eq!(img.get(3, 0), Some(255));
        assert_eq!(img.get(8, 0), Some(255));
        assert_eq!(text_width("ab", 2), 32);
        // Off the edge: no panic.
        draw_text(&mut img, 15, 15, "WWW", 3, 0);
        draw_text(&mut img, -40, -40, "x", 1, 0);
    }
}
