//! A 3x5 pixel bitmap font for the labels of the layer pictures (`#id 1.2m`): digits, `#`,
//! `.` and `m`; other characters are blank. Only [`super::outputs`] uses it.
//!
//! Depends on `image` only.

use image::{Rgb, RgbImage};

/// The glyph of `c`: five rows, top first, the three low bits of each a row's pixels (bit 2
/// the left one).
fn glyph(c: char) -> [u8; 5] {
    match c {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        '.' => [0, 0, 0, 0, 2],
        'm' => [0, 0, 7, 7, 5],
        '#' => [5, 7, 5, 7, 5],
        _ => [0; 5],
    }
}

/// Draws `text` into `img` with its top-left corner at `(x, y)`, each font pixel a `scale` x
/// `scale` square of `colour`, characters 4 font pixels apart; what falls outside is clipped.
pub(super) fn draw_text(
    img: &mut RgbImage,
    x: i64,
    y: i64,
    text: &str,
    scale: i64,
    colour: Rgb<u8>,
) {
    for (k, ch) in text.chars().enumerate() {
        for (r, bits) in glyph(ch).iter().enumerate() {
            for c in 0..3 {
                if bits & (4 >> c) == 0 {
                    continue;
                }
                for dy in 0..scale {
                    for dx in 0..scale {
                        let px = x + (k as i64 * 4 + c) * scale + dx;
                        let py = y + r as i64 * scale + dy;
                        if px >= 0
                            && py >= 0
                            && (px as u32) < img.width()
                            && (py as u32) < img.height()
                        {
                            img.put_pixel(px as u32, py as u32, colour);
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_glyphs_and_clips() {
        let mut img = RgbImage::new(8, 5);
        let ink = Rgb([1, 2, 3]);
        draw_text(&mut img, 0, 0, "1.", 1, ink);
        let lit = |x, y| img.get_pixel(x, y) == &ink;
        // `1`: the top row has its middle pixel only, the bottom row all three.
        assert!(!lit(0, 0) && lit(1, 0) && !lit(2, 0));
        assert!(lit(0, 4) && lit(1, 4) && lit(2, 4));
        // `.` four pixels on: its bottom middle pixel.
        assert!(lit(5, 4) && !lit(5, 3));
        // Half outside the picture: no panic, the inside drawn.
        draw_text(&mut img, -2, 2, "8", 2, Rgb([9, 9, 9]));
        assert_eq!(img.get_pixel(0, 2), &Rgb([9, 9, 9]));
    }
}
