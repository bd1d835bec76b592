//! Pose algebra: the one place where planar poses are built, read and compared.
//! Poses are `nalgebra::Isometry2<f64>`; angles are radians, normalised to (−π, π].

use nalgebra::{Isometry2, Point2, Vector2};

/// A planar rigid pose (x, y, θ).
pub type Pose2 = Isometry2<f64>;

/// The pose (x, y, θ).
pub fn pose(x: f64, y: f64, theta: f64) -> Pose2 {
    Isometry2::new(Vector2::new(x, y), theta)
}

/// (x, y, θ) of a pose, θ in (−π, π].
pub fn xy_theta(p: &Pose2) -> (f64, f64, f64) {
    (p.translation.x, p.translation.y, p.rotation.angle())
}

/// A pose in a JSON output: metres and radians.
#[derive(Debug, Clone, Copy, serde::Serialize, PartialEq)]
pub struct JsonPose {
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
    /// θ (rad).
    pub theta: f64,
}

impl From<&Pose2> for JsonPose {
    fn from(p: &Pose2) -> Self {
        let (x, y, theta) = xy_theta(p);
        Self { x, y, theta }
    }
}

/// Wraps an angle into (−π, π].
pub fn normalize_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut r = a.rem_euclid(two_pi);
    if r > std::f64::consts::PI {
        r -= two_pi;
    }
    r
}

/// The translation of a pose as a point.
pub fn position(p: &Pose2) -> Point2<f64> {
    Point2::new(p.translation.x, p.translation.y)
}

/// Absolute angular difference of two angles, in [0, π].
pub fn angle_distance(a: f64, b: f64) -> f64 {
    normalize_angle(a - b).abs()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn normalize_wraps_into_half_open_interval() {
        assert!((normalize_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((normalize_angle(-PI) - PI).abs() < 1e-12);
        assert!((normalize_angle(0.5) - 0.5).abs() < 1e-12);
        assert!((normalize_angle(-0.5 - 4.0 * PI) + 0.5).abs() < 1e-9);
    }

    #[test]
    fn composition_matches_hand_computation() {
        let a = pose(1.0, 2.0, PI / 2.0);
        let b = pose(1.0, 0.0, 0.0);
        let (x, y, t) = xy_theta(&(a * b));
        assert!((x - 1.0).abs() < 1e-12 && (y - 3.0).abs() < 1e-12 && (t - PI / 2.0).abs() < 1e-12);
    }
}
