//! Wheel odometry: the robot's true motion between steps, perturbed with the odometry motion model
//! of Thrun, Burgard & Fox (*Probabilistic Robotics*, 2005, table 5.6) and integrated in the robot's
//! own odometry frame (which starts at the identity: the robot does not know where it is).

use super::{Stream, rng_for};
use crate::pose::{Pose2, normalize_angle, pose, xy_theta};
use crate::scenario::OdometryNoise;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// Noisy odometry of one robot.
#[derive(Debug, Clone)]
pub struct Odometry {
    noise: OdometryNoise,
    rng: ChaCha8Rng,
    last_truth: Pose2,
    estimate: Pose2,
}

impl Odometry {
    /// Odometry of robot `robot` starting at `start` (truth), with its own seeded noise.
    pub fn new(noise: OdometryNoise, start: Pose2, seed: u64, robot: usize) -> Self {
        Self {
            noise,
            rng: rng_for(seed, robot, Stream::Odometry),
            last_truth: start,
            estimate: Pose2::identity(),
        }
    }

    /// Takes the new true pose and returns the odometry pose.
    ///
    /// The wheels measure the turn and the travel along the heading, not a sideways slide (a robot
    /// pushed along a wall): the measured motion is the true one seen as an arc, a half turn, the
    /// travel along the mean heading, a half turn; the motion model's noise is applied to that.
    /// (Applying the model to the true displacement instead would read a slide as a turn of up to
    /// 90° and, with α₁, add radians of heading noise per step while a robot scrapes a wall.)
    pub fn update(&mut self, truth: &Pose2) -> Pose2 {
        let (x0, y0, t0) = xy_theta(&self.last_truth);
        let (x1, y1, t1) = xy_theta(truth);
        self.last_truth = *truth;
        let turn = normalize_angle(t1 - t0);
        let (s, c) = (t0 + turn / 2.0).sin_cos();
        let travel = (x1 - x0) * c + (y1 - y0) * s;
        let delta = sample_motion(&self.noise, &mut self.rng, turn / 2.0, travel, turn / 2.0);
        self.estimate *= delta;
        self.estimate
    }

    /// The current odometry pose.
    pub fn pose(&self) -> Pose2 {
        self.estimate
    }
}

/// The motion (rot₁, trans, rot₂) perturbed with the odometry motion model (Thrun, Burgard & Fox,
/// table 5.6: each component's variance is a sum of squared motions times α), as a pose increment.
pub fn sample_motion(
    noise: &OdometryNoise,
    rng: &mut ChaCha8Rng,
    rot1: f64,
    trans: f64,
    rot2: f64,
) -> Pose2 {
    let a = noise;
    let mut sample = |variance: f64| -> f64 {
        let n: f64 = rng.sample(StandardNormal);
        n * variance.sqrt()
    };
    let n_rot1 = rot1 - sample(a.alpha1 * rot1 * rot1 + a.alpha2 * trans * trans);
    let n_trans = trans - sample(a.alpha3 * trans * trans + a.alpha4 * (rot1 * rot1 + rot2 * rot2));
    let n_rot2 = rot2 - sample(a.alpha1 * rot2 * rot2 + a.alpha2 * trans * trans);
    pose(0.0, 0.0, n_rot1) * pose(n_trans, 0.0, 0.0) * pose(0.0, 0.0, n_rot2)
}

/// The motion from `from` to `to` as (rot₁, trans, rot₂), with a backwards move read as a negative
/// translation (not a half turn), as the standard model is usually applied to logged odometry.
pub fn decompose_motion(from: &Pose2, to: &Pose2) -> (f64, f64, f64) {
    let (x0, y0, t0) = xy_theta(from);
    let (x1, y1, t1) = xy_theta(to);
    let (dx, dy) = (x1 - x0, y1 - y0);
    let mut trans = dx.hypot(dy);
    let mut rot1 = if trans < 1e-9 {
        0.0
    } else {
        normalize_angle(dy.atan2(dx) - t0)
    };
    if rot1.abs() > std::f64::consts::FRAC_PI_2 {
        rot1 = normalize_angle(rot1 - std::f64::consts::PI);
        trans = -trans;
    }
    (rot1, trans, normalize_angle(t1 - t0 - rot1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noiseless_odometry_is_the_motion_in_the_start_frame() {
        let zero = OdometryNoise {
            alpha1: 0.0,
            alpha2: 0.0,
            alpha3: 0.0,
            alpha4: 0.0,
        };
        let start = pose(2.0, 1.0, std::f64::consts::FRAC_PI_2);
        let mut odo = Odometry::new(zero, start, 1, 0);
        odo.update(&pose(2.0, 2.0, std::f64::consts::FRAC_PI_2));
        // A quarter circle of radius 0.5 to the left, then backwards along it.
        let arc_end = pose(1.5, 2.5, std::f64::consts::PI);
        let p = odo.update(&arc_end);
        let truth = start.inverse() * arc_end;
        assert!((p.translation.vector - truth.translation.vector).norm() < 1e-9);
        assert!((p.rotation.angle() - truth.rotation.angle()).abs() < 1e-9);
        let p = odo.update(&pose(2.0, 2.0, std::f64::consts::FRAC_PI_2));
        assert!((p.translation.vector - nalgebra::Vector2::new(1.0, 0.0)).norm() < 1e-9);
        assert!(p.rotation.angle().abs() < 1e-9);
    }

    #[test]
    fn a_sideways_slide_is_not_read_as_a_turn() {
        let mut odo = Odometry::new(OdometryNoise::default(), pose(0.0, 0.0, 0.0), 4, 0);
        // Pushed 0.5 m sideways in 25 steps without turning.
        for k in 1..=25 {
            odo.update(&pose(0.0, 0.02 * k as f64, 0.0));
        }
        let p = odo.pose();
        assert!(p.rotation.angle().abs() < 1e-9, "{p:?}");
        assert!(p.translation.vector.norm() < 1e-9);
    }

    #[test]
    fn decomposed_motion_recomposes() {
        for (a, b) in [
            (pose(1.0, 2.0, 0.3), pose(1.5, 2.2, 0.9)),
            (pose(0.0, 0.0, 0.0), pose(-0.4, 0.1, 0.2)),
            (pose(3.0, -1.0, 3.0), pose(3.0, -1.0, -3.0)),
        ] {
            let (r1, t, r2) = decompose_motion(&a, &b);
            let back = a * pose(0.0, 0.0, r1) * pose(t, 0.0, 0.0) * pose(0.0, 0.0, r2);
            assert!((back.translation.vector - b.translation.vector).norm() < 1e-9);
            assert!((back.rotation.angle() - b.rotation.angle()).abs() < 1e-9);
        }
    }

    #[test]
    fn noise_grows_with_distance_and_is_seeded() {
        let noise = OdometryNoise::default();
        let drive = |seed| {
            let mut odo = Odometry::new(noise, pose(0.0, 0.0, 0.0), seed, 0);
            for k in 1..=100 {
                odo.update(&pose(0.05 * k as f64, 0.0, 0.0));
            }
            odo.pose()
        };
        assert_eq!(drive(3), drive(3));
        let errors: Vec<f64> = (0..50)
            .map(|s| (drive(s).translation.vector - nalgebra::Vector2::new(5.0, 0.0)).norm())
            .collect();
        let mean = errors.iter().sum::<f64>() / errors.len() as f64;
        assert!(
            mean > 0.01 && mean < 1.0,
            "mean odometry error after 5 m: {mean}"
        );
    }
}
