//! The teammate detector, after Stage's fiducial sensor: every teammate within range, inside the
//! field of view and in line of sight of the walls (to its centre or a flank) is reported with a noisy range, bearing and
//! heading (relative to the detector), and its size.

use super::{Stream, rng_for};
use crate::pose::{Pose2, normalize_angle, position};
use crate::scenario::FiducialSpec;
pub use crate::sensing::Detection;
use crate::world::RayCaster;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// A teammate as the detector may see it.
#[derive(Debug, Clone, Copy)]
pub struct Target {
    /// Its true pose.
    pub pose: Pose2,
    /// Its body radius (m).
    pub radius: f64,
}

/// One robot's detector.
#[derive(Debug, Clone)]
pub struct Fiducial {
    spec: FiducialSpec,
    rng: ChaCha8Rng,
}

impl Fiducial {
    /// The detector of robot `robot`, with its own seeded noise.
    pub fn new(spec: FiducialSpec, seed: u64, robot: usize) -> Self {
        Self {
            spec,
            rng: rng_for(seed, robot, Stream::Fiducial),
        }
    }

    /// The teammates seen from `sensor` (world pose); `targets[own]` is the detector's own robot.
    pub fn detect(
        &mut self,
        caster: &RayCaster,
        sensor: &Pose2,
        own: usize,
        targets: &[Target],
    ) -> Vec<Detection> {
        let origin = position(sensor);
        let heading = sensor.rotation.angle();
        let mut seen = Vec::new();
        for (j, t) in targets.iter().enumerate() {
            if j == own {
                continue;
            }
            let to = position(&t.pose) - origin;
            let d = to.norm();
            if d > self.spec.range || d <= 1e-9 {
                continue;
            }
            let bearing = normalize_angle(to.y.atan2(to.x) - heading);
            if bearing.abs() > self.spec.fov / 2.0 + 1e-12 {
                continue;
            }
            // In sight when no wall stands before its body along the line to its centre or to
            // either flank: a teammate half behind a pillar is seen, as the laser sees it.
            let side = nalgebra::Vector2::new(-to.y, to.x) / d * (0.8 * t.radius);
            let visible = [to, to + side, to - side].iter().any(|v| {
                let n = v.norm();
                caster
                    .cast(origin.x, origin.y, v.x / n, v.y / n, n - t.radius)
                    .is_none()
            });
            if !visible {
                continue;
            }
            let noise = |rng: &mut ChaCha8Rng, sigma: f64| -> f64 {
                let n: f64 = rng.sample(StandardNormal);
                sigma * n
            };
            let range = (d + noise(&mut self.rng, self.spec.range_sigma)).max(0.0);
            let bearing = normalize_angle(bearing + noise(&mut self.rng, self.spec.bearing_sigma));
            let relative_heading = normalize_angle(
                t.pose.rotation.angle() - heading + noise(&mut self.rng, self.spec.heading_sigma),
            );
            seen.push(Detection {
                teammate: j,
                range,
                bearing,
                heading: relative_heading,
                radius: t.radius,
            });
        }
        seen
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::GridGeometry;
    use crate::pose::pose;
    use crate::world::World;

    /// A 10 × 10 m world with a wall along x = 5 from y = 0 to y = 5.
    fn world() -> World {
        let g = GridGeometry::new(0.05, Pose2::identity(), 200, 200).unwrap();
        let mut walls = vec![false; g.len()];
        for r in 0..100 {
            for c in 99..101 {
                walls[g.index(c, r)] = true;
            }
        }
        World::from_walls(g, walls)
    }

    fn targets(points: &[(f64, f64, f64)]) -> Vec<Target> {
        points
            .iter()
            .map(|&(x, y, t)| Target {
                pose: pose(x, y, t),
                radius: 0.2,
            })
            .collect()
    }

    #[test]
    fn sees_teammates_in_range_view_and_sight_only() {
        let caster = RayCaster::new(&world());
        let spec = FiducialSpec {
            range: 4.0,
            fov: std::f64::consts::PI,
            range_sigma: 0.0,
            bearing_sigma: 0.0,
            heading_sigma: 0.0,
        };
        let mut f = Fiducial::new(spec, 1, 0);
        let sensor = pose(2.0, 7.0, 0.0);
        let t = targets(&[
            (2.0, 7.0, 0.0), // itself
            (4.0, 8.0, 1.0), // ahead-left, 2.24 m: seen
            (0.5, 7.0, 0.0), // behind: outside a 180° view
            (2.0, 1.0, 0.0), // 6 m away: out of range
            (6.0, 4.0, 0.0), // behind the wall... in range? 5 m: out of range anyway
            (5.5, 6.0, 0.0), // across the wall's top end, in sight
        ]);
        let seen = f.detect(&caster, &sensor, 0, &t);
        let ids: Vec<usize> = seen.iter().map(|d| d.teammate).collect();
        assert_eq!(ids, vec![1, 5]);
        let d = seen[0];
        assert!((d.range - 5f64.sqrt()).abs() < 1e-12);
        assert!((d.bearing - 0.5f64.atan()).abs() < 1e-12);
        assert!((d.heading - 1.0).abs() < 1e-12);
        let rel = d.relative_pose();
        assert!((rel.translation.x - 2.0).abs() < 1e-9 && (rel.translation.y - 1.0).abs() < 1e-9);
        // The wall hides a teammate straight across it.
        let low = pose(3.0, 2.0, 0.0);
        let t = targets(&[(3.0, 2.0, 0.0), (6.5, 2.0, 0.0)]);
        assert!(f.detect(&caster, &low, 0, &t).is_empty());
    }

    #[test]
    fn noise_is_seeded_and_of_the_given_size() {
        let caster = RayCaster::new(&world());
        let spec = FiducialSpec {
            fov: std::f64::consts::TAU,
            ..FiducialSpec::default()
        };
        let t = targets(&[(2.0, 7.0, 0.0), (4.0, 7.0, 0.0)]);
        let draw = |seed| {
            let mut f = Fiducial::new(spec, seed, 0);
            (0..2000)
                .map(|_| f.detect(&caster, &t[0].pose, 0, &t)[0].range - 2.0)
                .collect::<Vec<f64>>()
        };
        let a = draw(3);
        assert_eq!(a, draw(3));
        assert_ne!(a, draw(4));
        let sd = (a.iter().map(|e| e * e).sum::<f64>() / a.len() as f64).sqrt();
        assert!(
            (sd - spec.range_sigma).abs() < 0.1 * spec.range_sigma,
            "{sd}"
        );
    }
}
