//! Text on map pictures in DejaVu Sans (`assets/`, its licence beside it), rasterised by ab_glyph
//! with coverage blended into the image. The plots register the same font with plotters, so
//! every picture and plot shares one typeface.

use ab_glyph::{Font, FontRef, PxScale, ScaleFont, point};
use image::RgbImage;
use std::sync::OnceLock;

/// The shipped font, compiled in: pictures look the same on every machine, with no font lookup.
pub const FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// The parsed font.
pub fn font() -> &'static FontRef<'static> {
    static FONT: OnceLock<FontRef<'static>> = OnceLock::new();
    // The bytes are ours and fixed at build time: a test parses them.
    FONT.get_or_init(|| FontRef::try_from_slice(FONT_BYTES).expect("the shipped font parses"))
}

/// Glyphs of `text` at `size` px laid out on one line from x = 0, baseline at the ascent (so
/// that y = 0 is the line's top), with kerning; and the caret's end.
fn layout(text: &str, size: f32) -> (Vec<ab_glyph::Glyph>, f32) {
    let scaled = font().as_scaled(PxScale::from(size));
    let mut caret = 0.0;
    let mut previous = None;
    let mut glyphs = Vec::with_capacity(text.len());
    for c in text.chars() {
        let id = scaled.glyph_id(c);
        if let Some(p) = previous {
            caret += scaled.kern(p, id);
        }
        glyphs.push(id.with_scale_and_position(size, point(caret, scaled.ascent())));
        caret += scaled.h_advance(id);
        previous = Some(id);
    }
    (glyphs, caret)
}

/// Width of `text` at `size` px.
pub fn text_width(text: &str, size: f32) -> u32 {
    layout(text, size).1.ceil() as u32
}

/// Height of a line at `size` px (ascent to descent).
pub fn line_height(size: f32) -> u32 {
    let scaled = font().as_scaled(PxScale::from(size));
    (scaled.ascent() - scaled.descent()).ceil() as u32
}

/// Draws `text` with its line's top-left corner at (`x`, `y`); what falls outside is clipped.
pub fn draw_text(img: &mut RgbImage, x: u32, y: u32, text: &str, size: f32, colour: [u8; 3]) {
    let (glyphs, _) = layout(text, size);
    let (w, h) = (img.width() as i64, img.height() as i64);
    for glyph in glyphs {
        let Some(outline) = font().outline_glyph(glyph) else {
            continue; // a space
        };
        let bounds = outline.px_bounds();
        outline.draw(|gx, gy, coverage| {
            let px = x as i64 + bounds.min.x as i64 + gx as i64;
            let py = y as i64 + bounds.min.y as i64 + gy as i64;
            if px < 0 || py < 0 || px >= w || py >= h {
                return;
            }
            let c = coverage.clamp(0.0, 1.0);
            let dst = img.get_pixel_mut(px as u32, py as u32);
            for (d, &ink) in dst.0.iter_mut().zip(&colour) {
                *d = (f32::from(*d) * (1.0 - c) + f32::from(ink) * c).round() as u8;
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Rgb;

    #[test]
    fn text_is_drawn_inside_its_measured_box_and_wider_text_measures_wider() {
        let size = 16.0;
        let (w, h) = (text_width("scale 2 m", size), line_height(size));
        assert!(
            w > text_width("2 m", size) && (16..=22).contains(&h),
            "{w} × {h}"
        );
        let mut img = RgbImage::from_pixel(200, 40, Rgb([255, 255, 255]));
        draw_text(&mut img, 10, 5, "scale 2 m", size, [0, 0, 0]);
        let inked: Vec<(u32, u32)> = img
            .enumerate_pixels()
            .filter(|(_, _, p)| p.0[0] < 128)
            .map(|(x, y, _)| (x, y))
            .collect();
        assert!(inked.len() > 60, "{} dark pixels", inked.len());
        for (x, y) in inked {
            assert!(
                (10..=10 + w).contains(&x) && (5..=5 + h).contains(&y),
                "({x}, {y})"
            );
        }
    }
}
