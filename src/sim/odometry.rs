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
    pub fn update(&mut self, truth: &Pose2) -> Pose2 {
        let (x0, y0, t0) = xy_theta(&self.last_truth);
        let (x1, y1, t1) = xy_theta(truth);
        self.last_truth = *truth;
        let (dx, dy) = (x1 - x0, y1 - y0);
        let mut trans = dx.hypot(dy);
        let mut rot1 = if trans < 1e-6 {
            0.0
        } else {
            normalize_angle(dy.atan2(dx) - t0)
        };
        // Driving backwards is a short translation with the heading, not a half turn.
        if rot1.abs() > std::f64::consts::FRAC_PI_2 {
            rot1 = normalize_angle(rot1 - std::f64::consts::PI);
            trans = -trans;
        }
        let rot2 = normalize_angle(t1 - t0 - rot1);
        let a = self.noise;
        let mut sample = |variance: f64| -> f64 {
            let n: f64 = self.rng.sample(StandardNormal);
            n * variance.sqrt()
        };
        let n_rot1 = rot1 - sample(a.alpha1 * rot1 * rot1 + a.alpha2 * trans * trans);
        let n_trans =
            trans - sample(a.alpha3 * trans * trans + a.alpha4 * (rot1 * rot1 + rot2 * rot2));
        let n_rot2 = rot2 - sample(a.alpha1 * rot2 * rot2 + a.alpha2 * trans * trans);
        self.estimate = self.estimate
            * pose(0.0, 0.0, n_rot1)
            * pose(n_trans, 0.0, 0.0)
            * pose(0.0, 0.0, n_rot2);
        self.estimate
    }

    /// The current odometry pose.
    pub fn pose(&self) -> Pose2 {
        self.estimate
    }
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
        let p = odo.update(&pose(2.0, 1.5, std::f64::consts::PI)); // backs up while turning
        let truth = start.inverse() * pose(2.0, 1.5, std::f64::consts::PI);
        assert!((p.translation.vector - truth.translation.vector).norm() < 1e-9);
        assert!((p.rotation.angle() - truth.rotation.angle()).abs() < 1e-9);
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
