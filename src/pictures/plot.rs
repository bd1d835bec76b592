//! Line plots of quantities in [0, 1] over time (global coverage and F1 during a run), with axes,
//! ticks and a legend in the pictures' own font.

use super::font::{draw_text, text_height, text_width};
use image::{Rgb, RgbImage};

/// One line.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// Colour.
    pub colour: [u8; 3],
    /// Drawn dashed.
    pub dashed: bool,
    /// (time, value) points, in time order; values in [0, 1].
    pub points: Vec<(f64, f64)>,
}

const WIDTH: u32 = 900;
const HEIGHT: u32 = 420;
const LEFT: u32 = 46;
const RIGHT: u32 = 16;
const TOP: u32 = 28;
const BOTTOM: u32 = 40;

/// A plot of `series` from time 0 to `end` (s), values 0 to 1, with `title`. Each series is a
/// step line (a value holds until the next point) with a dot at each point.
pub fn step_plot(series: &[Series], end: f64, title: &str) -> RgbImage {
    let legend_rows = series.len().div_ceil(3) as u32;
    let height = HEIGHT + legend_rows * 12;
    let mut img = RgbImage::from_pixel(WIDTH, height, Rgb([255, 255, 255]));
    let (x0, x1) = (LEFT, WIDTH - RIGHT);
    let (y0, y1) = (TOP, HEIGHT - BOTTOM);
    let end = end.max(1e-9);
    let px = |t: f64| x0 as f64 + (t / end).clamp(0.0, 1.0) * (x1 - x0) as f64;
    let py = |v: f64| y1 as f64 - v.clamp(0.0, 1.0) * (y1 - y0) as f64;
    // Grid and axes.
    for k in 0..=10 {
        let y = py(k as f64 / 10.0).round() as u32;
        let shade = if k % 5 == 0 {
            [170, 170, 170]
        } else {
            [225, 225, 225]
        };
        for x in x0..=x1 {
            img.put_pixel(x, y, Rgb(shade));
        }
        if k % 2 == 0 {
            let label = format!("{:.1}", k as f64 / 10.0);
            draw_text(&mut img, 6, y.saturating_sub(5), &label, 2, [0, 0, 0]);
        }
    }
    let step = [
        1.0, 2.0, 5.0, 10.0, 20.0, 30.0, 60.0, 120.0, 300.0, 600.0, 1800.0, 3600.0,
    ]
    .into_iter()
    .find(|s| end / s <= 10.0)
    .unwrap_or(3600.0);
    let mut t = 0.0;
    while t <= end + 1e-9 {
        let x = px(t).round() as u32;
        for y in y0..=y1 {
            img.put_pixel(x, y, Rgb([235, 235, 235]));
        }
        for y in y1..y1 + 4 {
            img.put_pixel(x, y, Rgb([0, 0, 0]));
        }
        let label = format!("{t:.0}");
        let w = text_width(&label, 2);
        draw_text(
            &mut img,
            x.saturating_sub(w / 2),
            y1 + 6,
            &label,
            2,
            [0, 0, 0],
        );
        t += step;
    }
    for x in x0..=x1 {
        img.put_pixel(x, y1, Rgb([0, 0, 0]));
    }
    for y in y0..=y1 {
        img.put_pixel(x0, y, Rgb([0, 0, 0]));
    }
    draw_text(
        &mut img,
        x1 - text_width("TIME S", 2),
        y1 + 20,
        "time s",
        2,
        [0, 0, 0],
    );
    draw_text(&mut img, x0, 8, title, 2, [0, 0, 0]);
    // Lines.
    for s in series {
        let mut last: Option<(f64, f64)> = None;
        let mut drawn = 0.0f64;
        for &(t, v) in s
            .points
            .iter()
            .chain(s.points.last().map(|&(_, v)| (end, v)).iter())
        {
            let (x, y) = (px(t), py(v));
            if let Some((lx, ly)) = last {
                // Hold the old value, then step.
                line(&mut img, (lx, ly), (x, ly), s.colour, s.dashed, &mut drawn);
                line(&mut img, (x, ly), (x, y), s.colour, s.dashed, &mut drawn);
            }
            last = Some((x, y));
        }
        for &(t, v) in &s.points {
            dot(&mut img, px(t), py(v), s.colour);
        }
    }
    // Legend.
    let (mut lx, mut ly) = (x0, HEIGHT - 6);
    for (k, s) in series.iter().enumerate() {
        if k > 0 && k % 3 == 0 {
            (lx, ly) = (x0, ly + 12);
        }
        let mut drawn = 0.0;
        let mid = (ly + text_height(2) / 2) as f64;
        line(
            &mut img,
            (lx as f64, mid),
            (lx as f64 + 18.0, mid),
            s.colour,
            s.dashed,
            &mut drawn,
        );
        draw_text(&mut img, lx + 22, ly, &s.label, 2, [0, 0, 0]);
        lx += 22 + text_width(&s.label, 2) + 24;
    }
    img
}

/// A two-pixel line; `drawn` carries the dash phase from segment to segment.
fn line(
    img: &mut RgbImage,
    from: (f64, f64),
    to: (f64, f64),
    colour: [u8; 3],
    dashed: bool,
    drawn: &mut f64,
) {
    let (dx, dy) = (to.0 - from.0, to.1 - from.1);
    let n = dx.abs().max(dy.abs()).ceil().max(1.0) as usize;
    for k in 0..=n {
        let f = k as f64 / n as f64;
        *drawn += 1.0 / (n as f64 + 1.0) * (dx.hypot(dy));
        if dashed && (*drawn / 6.0) as u64 % 2 == 1 {
            continue;
        }
        let (x, y) = (from.0 + f * dx, from.1 + f * dy);
        for (ox, oy) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
            let (px, py) = ((x + ox - 0.5).round(), (y + oy - 0.5).round());
            if px >= 0.0 && py >= 0.0 && (px as u32) < img.width() && (py as u32) < img.height() {
                img.put_pixel(px as u32, py as u32, Rgb(colour));
            }
        }
    }
}

fn dot(img: &mut RgbImage, x: f64, y: f64, colour: [u8; 3]) {
    for oy in -2i32..=2 {
        for ox in -2i32..=2 {
            if ox * ox + oy * oy > 5 {
                continue;
            }
            let (px, py) = (x.round() as i32 + ox, y.round() as i32 + oy);
            if px >= 0 && py >= 0 && (px as u32) < img.width() && (py as u32) < img.height() {
                img.put_pixel(px as u32, py as u32, Rgb(colour));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_land_where_their_values_say() {
        let s = Series {
            label: "a".into(),
            colour: [255, 0, 0],
            dashed: false,
            points: vec![(0.0, 0.0), (50.0, 1.0)],
        };
        let img = step_plot(&[s], 100.0, "test");
        // The value 1 is held from t = 50 to the end, along the top of the plot area.
        let y = TOP;
        let x = LEFT + (WIDTH - RIGHT - LEFT) * 3 / 4;
        let red = |x: u32, y: u32| {
            (y.saturating_sub(1)..=y + 1).any(|yy| img.get_pixel(x, yy).0 == [255, 0, 0])
        };
        assert!(red(x, y));
        // Before t = 50 it is 0, along the bottom axis.
        assert!(red(LEFT + (WIDTH - RIGHT - LEFT) / 4, HEIGHT - BOTTOM));
        assert!(!red(LEFT + (WIDTH - RIGHT - LEFT) / 4, TOP));
    }
}
