//! A small raster canvas for drawing worlds in metres: boxes, discs, thick segments. The shipped
//! worlds and the synthetic worlds of tests and benchmarks are drawn with it.

use super::World;
use crate::grid::GridGeometry;
use crate::pose::pose;

/// A wall raster being drawn, row 0 at the bottom, origin at (0, 0).
#[derive(Debug, Clone)]
pub struct Canvas {
    geometry: GridGeometry,
    walls: Vec<bool>,
}

impl Canvas {
    /// An empty canvas of `width_m × height_m` metres at `resolution` m/pixel.
    pub fn new(width_m: f64, height_m: f64, resolution: f64) -> Self {
        let w = (width_m / resolution).round() as usize;
        let h = (height_m / resolution).round() as usize;
        let geometry =
            GridGeometry::new(resolution, pose(0.0, 0.0, 0.0), w, h).expect("positive resolution");
        Self {
            walls: vec![false; w * h],
            geometry,
        }
    }

    /// Fills every cell whose centre satisfies `inside`.
    fn fill(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, inside: impl Fn(f64, f64) -> bool) {
        let res = self.geometry.resolution();
        let (w, h) = (self.geometry.width(), self.geometry.height());
        let c0 = ((x0 / res).floor().max(0.0)) as usize;
        let r0 = ((y0 / res).floor().max(0.0)) as usize;
        let c1 = ((x1 / res).ceil() as usize).min(w);
        let r1 = ((y1 / res).ceil() as usize).min(h);
        for row in r0..r1 {
            for col in c0..c1 {
                let (x, y) = ((col as f64 + 0.5) * res, (row as f64 + 0.5) * res);
                if inside(x, y) {
                    self.walls[row * w + col] = true;
                }
            }
        }
    }

    /// An axis-aligned box [x0, x1] × [y0, y1].
    pub fn rect(&mut self, x0: f64, y0: f64, x1: f64, y1: f64) -> &mut Self {
        self.fill(x0, y0, x1, y1, |x, y| {
            x >= x0 && x <= x1 && y >= y0 && y <= y1
        });
        self
    }

    /// A disc.
    pub fn disc(&mut self, cx: f64, cy: f64, r: f64) -> &mut Self {
        self.fill(cx - r, cy - r, cx + r, cy + r, |x, y| {
            (x - cx).powi(2) + (y - cy).powi(2) <= r * r
        });
        self
    }

    /// A wall of `thickness` along the segment (x0, y0)–(x1, y1), with square ends.
    pub fn segment(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, thickness: f64) -> &mut Self {
        let (dx, dy) = (x1 - x0, y1 - y0);
        let len = dx.hypot(dy);
        let (ux, uy) = (dx / len, dy / len);
        let half = thickness / 2.0;
        let pad = half + 1e-9;
        self.fill(
            x0.min(x1) - pad,
            y0.min(y1) - pad,
            x0.max(x1) + pad,
            y0.max(y1) + pad,
            |x, y| {
                let (px, py) = (x - x0, y - y0);
                let along = px * ux + py * uy;
                let across = -px * uy + py * ux;
                along >= -half && along <= len + half && across.abs() <= half
            },
        );
        self
    }

    /// Walls of `thickness` along the four edges.
    pub fn border(&mut self, thickness: f64) -> &mut Self {
        let (w, h) = self.geometry.extent();
        self.rect(0.0, 0.0, w, thickness)
            .rect(0.0, h - thickness, w, h)
            .rect(0.0, 0.0, thickness, h)
            .rect(w - thickness, 0.0, w, h)
    }

    /// The finished world.
    pub fn into_world(self) -> World {
        World::from_walls(self.geometry, self.walls)
    }
}

/// PNG bytes of a world: walls black, free space white, top row first.
pub fn world_png(world: &World) -> Vec<u8> {
    let g = world.geometry();
    let (w, h) = (g.width(), g.height());
    let mut pixels = vec![255u8; w * h];
    for row in 0..h {
        for col in 0..w {
            if world.is_wall(col, row) {
                pixels[(h - 1 - row) * w + col] = 0;
            }
        }
    }
    let mut out = Vec::new();
    image::GrayImage::from_raw(w as u32, h as u32, pixels)
        .expect("buffer matches size")
        .write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png)
        .expect("PNG encoding into memory cannot fail");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_cover_the_expected_area() {
        let mut c = Canvas::new(4.0, 4.0, 0.01);
        c.rect(1.0, 1.0, 1.5, 1.2)
            .disc(3.0, 3.0, 0.2)
            .segment(0.5, 3.0, 1.5, 3.5, 0.1);
        let world = c.into_world();
        let area = world.walls().iter().filter(|&&w| w).count() as f64 * 1e-4;
        let expected = 0.5 * 0.2 + std::f64::consts::PI * 0.04 + (1.25f64.sqrt() + 0.1) * 0.1;
        assert!((area - expected).abs() < 0.01, "{area} vs {expected}");
    }
}
