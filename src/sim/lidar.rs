//! The laser range finder: each beam returns the distance to the first wall or robot body, as
//! Stage's ranger does (teammates are seen: hence mutual detection). Walls come from the raster's
//! ray walker; bodies from an exact ray-vs-disc test (parry2d), run only on the beams whose bearing
//! falls inside the angle a body subtends.

use super::physics::to_glam;
use super::{Stream, rng_for};
use crate::pose::{Pose2, normalize_angle, position};
use crate::scenario::LidarSpec;
use crate::world::RayCaster;
use nalgebra::Point2;
use parry2d::math::Pose as GlamPose;
use parry2d::query::{Ray, RayCast};
use parry2d::shape::Ball;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// A range reading with no return (nothing within the maximum range).
pub const NO_RETURN: f32 = f32::INFINITY;

/// A body that beams can hit.
#[derive(Debug, Clone, Copy)]
pub struct Body {
    /// Centre in the world frame.
    pub center: Point2<f64>,
    /// Disc radius (m).
    pub radius: f64,
}

/// One robot's laser.
#[derive(Debug, Clone)]
pub struct Lidar {
    spec: LidarSpec,
    first: f64,
    increment: f64,
    /// (cos, sin) of each beam's bearing relative to the heading: one rotation per scan then
    /// replaces a sine and cosine per beam.
    bearings: Vec<(f64, f64)>,
    rng: ChaCha8Rng,
    /// A scan's beam directions in the world and the walker's answers, kept between scans so
    /// that a scan allocates only the ranges it returns.
    directions: Vec<(f64, f64)>,
    hits: Vec<Option<f64>>,
}

impl Lidar {
    /// The laser of robot `robot` with its own seeded noise.
    pub fn new(spec: LidarSpec, seed: u64, robot: usize) -> Self {
        let (first, increment) = spec.beam_angles();
        let bearings = (0..spec.beams)
            .map(|i| (first + i as f64 * increment).sin_cos())
            .map(|(s, c)| (c, s))
            .collect();
        Self {
            spec,
            first,
            increment,
            bearings,
            rng: rng_for(seed, robot, Stream::Lidar),
            directions: Vec::new(),
            hits: Vec::new(),
        }
    }

    /// The specification.
    pub fn spec(&self) -> &LidarSpec {
        &self.spec
    }

    /// A scan from `sensor` (world pose), seeing the walls of `caster` and `bodies` (the robot's own
    /// body excluded by the caller). Ranges are noisy; [`NO_RETURN`] marks beams without a hit.
    pub fn scan(&mut self, caster: &RayCaster, sensor: &Pose2, bodies: &[Body]) -> Vec<f32> {
        let (mut directions, mut hits) = (
            std::mem::take(&mut self.directions),
            std::mem::take(&mut self.hits),
        );
        let mut ranges = self.ranges(caster, sensor, bodies, &mut directions, &mut hits);
        (self.directions, self.hits) = (directions, hits);
        let sigma = self.spec.noise_sigma;
        let max = self.spec.max_range;
        for r in ranges.iter_mut() {
            if r.is_finite() {
                let n: f64 = self.rng.sample(StandardNormal);
                *r = ((*r as f64) + sigma * n).clamp(0.0, max) as f32;
            }
        }
        ranges
    }

    /// Noiseless ranges (no noise drawn).
    pub fn exact_ranges(&self, caster: &RayCaster, sensor: &Pose2, bodies: &[Body]) -> Vec<f32> {
        self.ranges(caster, sensor, bodies, &mut Vec::new(), &mut Vec::new())
    }

    fn ranges(
        &self,
        caster: &RayCaster,
        sensor: &Pose2,
        bodies: &[Body],
        directions: &mut Vec<(f64, f64)>,
        hits: &mut Vec<Option<f64>>,
    ) -> Vec<f32> {
        let n = self.spec.beams;
        debug_assert_eq!(n, self.bearings.len());
        let (sx, sy) = (sensor.translation.x, sensor.translation.y);
        let heading = sensor.rotation.angle();
        let (sh, ch) = heading.sin_cos();
        directions.clear();
        directions.extend(
            self.bearings
                .iter()
                .map(|&(cb, sb)| (ch * cb - sh * sb, sh * cb + ch * sb)),
        );
        hits.clear();
        hits.resize(n, None);
        caster.cast_fan(sx, sy, directions, self.spec.max_range, hits);
        let mut ranges: Vec<f32> = hits
            .iter()
            .map(|h| h.map_or(NO_RETURN, |d| d as f32))
            .collect();
        self.add_bodies(&mut ranges, sensor, bodies, directions);
        ranges
    }

    /// Shortens the beams that hit a body first; `directions` are the beams' in the world.
    fn add_bodies(
        &self,
        ranges: &mut [f32],
        sensor: &Pose2,
        bodies: &[Body],
        directions: &[(f64, f64)],
    ) {
        let n = ranges.len() as i64;
        let origin = position(sensor);
        let heading = sensor.rotation.angle();
        let full_circle = (self.spec.fov - std::f64::consts::TAU).abs() < 1e-9;
        for b in bodies {
            let to = b.center - origin;
            let d = to.norm();
            if d <= b.radius || d - b.radius > self.spec.max_range {
                continue;
            }
            let half_width = (b.radius / d).asin();
            // Bearing of the body relative to the first beam, in [0, 2π).
            let rel = normalize_angle(to.y.atan2(to.x) - heading - self.first)
                .rem_euclid(std::f64::consts::TAU);
            let lo = ((rel - half_width) / self.increment).ceil() as i64;
            let hi = ((rel + half_width) / self.increment).floor() as i64;
            let ball = Ball::new(b.radius as f32);
            let at = GlamPose::from_translation(to_glam(&b.center));
            for k in lo..=hi {
                let j = if full_circle { k.rem_euclid(n) } else { k };
                if j < 0 || j >= n {
                    continue;
                }
                let (dx, dy) = directions[j as usize];
                let ray = Ray::new(to_glam(&origin), to_glam(&Point2::new(dx, dy)));
                let current = ranges[j as usize];
                let limit = if current.is_finite() {
                    current
                } else {
                    self.spec.max_range as f32
                };
                if let Some(t) = ball.cast_ray(&at, &ray, limit, true) {
                    ranges[j as usize] = t;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::pose;
    use crate::world::World;

    fn open_room() -> RayCaster {
        RayCaster::new(&World::walled_square(200, 0.05))
    }

    #[test]
    fn teammate_appears_at_its_range_and_bearing() {
        let caster = open_room();
        let spec = LidarSpec {
            beams: 360,
            fov: std::f64::consts::TAU,
            max_range: 8.0,
            noise_sigma: 0.0,
            rate_hz: 10.0,
            mount: [0.0; 3],
        };
        let lidar = Lidar::new(spec, 0, 0);
        let sensor = pose(3.0, 3.0, 0.3);
        // Teammate 2 m away at world bearing 60°, radius 0.2.
        let bearing = 60f64.to_radians();
        let center = Point2::new(3.0 + 2.0 * bearing.cos(), 3.0 + 2.0 * bearing.sin());
        let ranges = lidar.exact_ranges(
            &caster,
            &sensor,
            &[Body {
                center,
                radius: 0.2,
            }],
        );
        let (first, inc) = spec.beam_angles();
        let (best, &r) = ranges
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.partial_cmp(b.1).unwrap())
            .unwrap();
        let beam_bearing = normalize_angle(0.3 + first + best as f64 * inc);
        assert!((r - 1.8).abs() < 0.01, "range {r}");
        assert!(
            (beam_bearing - bearing).abs() <= inc,
            "bearing {beam_bearing}"
        );
        // It hides about 2·asin(0.2/2) ≈ 11.5° of the scan: 11 or 12 beams shorter than the walls.
        let hidden = ranges.iter().filter(|&&r| r < 2.2).count();
        assert!((11..=12).contains(&hidden), "{hidden} beams on the body");
    }

    #[test]
    fn partial_fan_ignores_bodies_behind() {
        let caster = open_room();
        let spec = LidarSpec {
            beams: 181,
            fov: std::f64::consts::PI,
            max_range: 8.0,
            noise_sigma: 0.0,
            rate_hz: 10.0,
            mount: [0.0; 3],
        };
        let lidar = Lidar::new(spec, 0, 0);
        let behind = Body {
            center: Point2::new(3.0, 5.0),
            radius: 0.2,
        };
        let with = lidar.exact_ranges(&caster, &pose(5.0, 5.0, 0.0), &[behind]);
        let without = lidar.exact_ranges(&caster, &pose(5.0, 5.0, 0.0), &[]);
        assert_eq!(with, without);
    }

    #[test]
    fn noise_is_seeded_and_has_the_configured_spread() {
        let caster = open_room();
        let spec = LidarSpec {
            noise_sigma: 0.02,
            beams: 360,
            fov: std::f64::consts::TAU,
            ..LidarSpec::default()
        };
        let sensor = pose(5.0, 5.0, 0.0);
        let exact = Lidar::new(spec, 0, 0).exact_ranges(&caster, &sensor, &[]);
        let a = Lidar::new(spec, 4, 1).scan(&caster, &sensor, &[]);
        let b = Lidar::new(spec, 4, 1).scan(&caster, &sensor, &[]);
        assert_eq!(a, b);
        let errs: Vec<f64> = a
            .iter()
            .zip(&exact)
            .filter(|(x, _)| x.is_finite())
            .map(|(x, e)| (x - e) as f64)
            .collect();
        let sd = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
        assert!((sd - 0.02).abs() < 0.004, "noise sd {sd}");
    }
}
