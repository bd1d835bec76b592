//! The radio between two antennas: its quality falls linearly with distance and by a share for
//! every wall it crosses (walls counted on the world's raster), and nothing passes below a
//! threshold. The simulator's side of the exchange: it reads the truth (where the robots are),
//! but tells the robots only whether a message arrived.

use crate::scenario::LinkSpec;
use crate::world::World;
use nalgebra::Point2;
use serde::Serialize;

/// A link at one moment.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LinkState {
    /// Between the antennas (m).
    pub distance_m: f64,
    /// Walls the straight line crosses.
    pub walls: usize,
    /// In [0, 1].
    pub quality: f64,
    /// Whether a message passes.
    pub up: bool,
}

/// The link model of a scenario.
#[derive(Debug, Clone, Copy)]
pub struct LinkModel {
    spec: LinkSpec,
}

impl LinkModel {
    /// The model of `spec`.
    pub fn new(spec: LinkSpec) -> Self {
        Self { spec }
    }

    /// The link between `a` and `b` in `world`.
    pub fn between(&self, world: &World, a: &Point2<f64>, b: &Point2<f64>) -> LinkState {
        let distance_m = (b - a).norm();
        let walls = walls_crossed(world, a, b);
        let quality = ((1.0 - distance_m / self.spec.range_m).max(0.0)
            * (1.0 - self.spec.wall_loss).powi(walls.min(i32::MAX as usize) as i32))
        .clamp(0.0, 1.0);
        LinkState {
            distance_m,
            walls,
            quality,
            up: quality > 0.0 && quality >= self.spec.threshold,
        }
    }

    /// Seconds to carry `bytes`.
    pub fn transfer_seconds(&self, bytes: usize) -> f64 {
        bytes as f64 * 8.0 / (self.spec.bandwidth_kbps * 1000.0)
    }
}

/// Walls the segment from `a` to `b` crosses: the runs of wall cells it enters, sampled every
/// half cell (a wall thicker than a cell counts once).
pub fn walls_crossed(world: &World, a: &Point2<f64>, b: &Point2<f64>) -> usize {
    let g = world.geometry();
    let step = g.resolution() / 2.0;
    let length = (b - a).norm();
    let n = (length / step).ceil().max(1.0) as usize;
    let mut inside = false;
    let mut count = 0;
    for k in 0..=n {
        let p = a + (b - a) * (k as f64 / n as f64);
        let wall = g.cell_of(&p).is_some_and(|(c, r)| world.is_wall(c, r));
        if wall && !inside {
            count += 1;
        }
        inside = wall;
    }
    count
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::GridGeometry;
    use crate::pose::Pose2;

    /// 10 × 4 m at 0.05 m, with two walls 0.2 m thick at x = 3 and x = 6.
    fn world() -> World {
        let g = GridGeometry::new(0.05, Pose2::identity(), 200, 80).unwrap();
        let mut walls = vec![false; g.len()];
        for r in 0..80 {
            for c in (60..64).chain(120..124) {
                walls[g.index(c, r)] = true;
            }
        }
        World::from_walls(g, walls)
    }

    #[test]
    fn quality_falls_with_distance_and_walls() {
        let w = world();
        let model = LinkModel::new(LinkSpec {
            range_m: 20.0,
            wall_loss: 0.5,
            threshold: 0.3,
            ..LinkSpec::default()
        });
        let p = |x: f64| Point2::new(x, 2.0);
        let open = model.between(&w, &p(0.5), &p(2.5));
        assert_eq!(open.walls, 0);
        assert!((open.quality - 0.9).abs() < 1e-12 && open.up);
        let one = model.between(&w, &p(0.5), &p(4.5));
        assert_eq!(one.walls, 1);
        assert!((one.quality - 0.8 * 0.5).abs() < 1e-12 && one.up);
        let two = model.between(&w, &p(0.5), &p(8.5));
        assert_eq!(two.walls, 2);
        assert!((two.quality - 0.6 * 0.25).abs() < 1e-12 && !two.up);
        // The same both ways.
        assert_eq!(model.between(&w, &p(8.5), &p(0.5)).walls, 2);
        // Out of range: quality zero, even with a zero threshold.
        let far = LinkModel::new(LinkSpec {
            range_m: 5.0,
            threshold: 0.0,
            ..LinkSpec::default()
        });
        assert!(!far.between(&w, &p(0.1), &p(9.9)).up);
        assert!((model.transfer_seconds(250_000) - 1.0).abs() < 1e-12);
    }
}
