//! Trajectory metrics: the absolute trajectory error, and the relative pose error of Kümmerle et
//! al., "On measuring the accuracy of SLAM algorithms" (Autonomous Robots 2009), which compares
//! relative motions δᵢⱼ = xᵢ⁻¹·xⱼ of the estimate with those of the reference, so that an early
//! error does not count again at every later pose.

use crate::pose::{Pose2, xy_theta};
use serde::Serialize;

/// ATE: translation error of each estimated pose against the reference pose at the same index,
/// both in the same frame (no alignment: the frames are known to coincide).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AbsoluteError {
    /// Root mean square (m).
    pub rmse_m: f64,
    /// Mean (m).
    pub mean_m: f64,
    /// Largest (m).
    pub max_m: f64,
    /// Mean absolute heading error (degrees).
    pub mean_rotation_deg: f64,
    /// Poses compared.
    pub poses: usize,
}

/// The ATE after the rigid motion that best lays the estimated positions on the reference ones
/// (least squares, no scale: Umeyama's closed form in the plane), as the TUM benchmark (Sturm et
/// al., IROS 2012) and `evo --align` measure it: a heading error in the first metres turns a whole
/// building about its start, which the unaligned ATE charges at every later pose although the map
/// is only turned. `None` when empty.
pub fn aligned_absolute_error(estimate: &[Pose2], reference: &[Pose2]) -> Option<AbsoluteError> {
    let alignment = rigid_alignment(estimate, reference)?;
    let aligned: Vec<Pose2> = estimate.iter().map(|p| alignment * p).collect();
    absolute_error(&aligned, reference)
}

/// The rigid motion `a` minimising Σ |a·pᵢ − qᵢ|² over the positions of `estimate` (p) and
/// `reference` (q); `None` when empty.
pub fn rigid_alignment(estimate: &[Pose2], reference: &[Pose2]) -> Option<Pose2> {
    assert_eq!(estimate.len(), reference.len(), "one reference per pose");
    if estimate.is_empty() {
        return None;
    }
    let n = estimate.len() as f64;
    let mean = |poses: &[Pose2]| {
        poses
            .iter()
            .fold(nalgebra::Vector2::zeros(), |m, p| m + p.translation.vector)
            / n
    };
    let (mp, mq) = (mean(estimate), mean(reference));
    let (mut dot, mut cross) = (0.0, 0.0);
    for (e, r) in estimate.iter().zip(reference) {
        let (p, q) = (e.translation.vector - mp, r.translation.vector - mq);
        dot += p.x * q.x + p.y * q.y;
        cross += p.x * q.y - p.y * q.x;
    }
    // atan2(0, 0) is 0: positions that all coincide are not turned.
    let theta = cross.atan2(dot);
    let rotation = nalgebra::Rotation2::new(theta);
    let shift = mq - rotation * mp;
    Some(crate::pose::pose(shift.x, shift.y, theta))
}

/// RPE over pairs of poses about `spacing_m` of reference travel apart.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RelativeError {
    /// Travel between the poses of a pair along the reference (m).
    pub spacing_m: f64,
    /// Mean translation error of the relative motions (m).
    pub mean_translation_m: f64,
    /// Its standard deviation (m).
    pub std_translation_m: f64,
    /// Mean rotation error of the relative motions (degrees).
    pub mean_rotation_deg: f64,
    /// Pairs compared.
    pub pairs: usize,
}

/// Travel along `poses` up to each (m): the sums of the straight steps between them.
pub(crate) fn travel_along(poses: &[Pose2]) -> Vec<f64> {
    let mut travel = Vec::with_capacity(poses.len());
    let mut so_far = 0.0;
    for (i, pose) in poses.iter().enumerate() {
        if i > 0 {
            so_far += (pose.translation.vector - poses[i - 1].translation.vector).norm();
        }
        travel.push(so_far);
    }
    travel
}

/// The ATE of `estimate` against `reference` (equal lengths), `None` when empty.
pub fn absolute_error(estimate: &[Pose2], reference: &[Pose2]) -> Option<AbsoluteError> {
    assert_eq!(estimate.len(), reference.len(), "one reference per pose");
    if estimate.is_empty() {
        return None;
    }
    let (mut sq, mut sum, mut max, mut rot) = (0.0, 0.0, 0.0f64, 0.0);
    for (e, r) in estimate.iter().zip(reference) {
        let d = (e.translation.vector - r.translation.vector).norm();
        sq += d * d;
        sum += d;
        max = max.max(d);
        rot += (e.rotation.inverse() * r.rotation).angle().abs();
    }
    let n = estimate.len() as f64;
    Some(AbsoluteError {
        rmse_m: (sq / n).sqrt(),
        mean_m: sum / n,
        max_m: max,
        mean_rotation_deg: (rot / n).to_degrees(),
        poses: estimate.len(),
    })
}

/// The RPE of `estimate` against `reference` (equal lengths) over pairs (i, j) where j is the
/// first pose at least `spacing_m` of reference travel after i; `None` if no pair exists.
pub fn relative_error(
    estimate: &[Pose2],
    reference: &[Pose2],
    spacing_m: f64,
) -> Option<RelativeError> {
    assert_eq!(estimate.len(), reference.len(), "one reference per pose");
    let travel = travel_along(reference);
    let mut errors = Vec::new();
    let mut rotations = 0.0;
    let mut j = 0;
    for i in 0..reference.len() {
        j = j.max(i + 1);
        while j < reference.len() && travel[j] - travel[i] < spacing_m {
            j += 1;
        }
        if j >= reference.len() {
            break;
        }
        let de = estimate[i].inverse() * estimate[j];
        let dr = reference[i].inverse() * reference[j];
        let err = dr.inverse() * de;
        let (x, y, th) = xy_theta(&err);
        errors.push(x.hypot(y));
        rotations += th.abs();
    }
    if errors.is_empty() {
        return None;
    }
    let n = errors.len() as f64;
    let mean = errors.iter().sum::<f64>() / n;
    let var = errors.iter().map(|e| (e - mean) * (e - mean)).sum::<f64>() / n;
    Some(RelativeError {
        spacing_m,
        mean_translation_m: mean,
        std_translation_m: var.sqrt(),
        mean_rotation_deg: (rotations / n).to_degrees(),
        pairs: errors.len(),
    })
}

/// How far a found transform is from the true one: (rotation error in degrees, translation error
/// in metres), the translation compared in the common (first) frame.
pub fn transform_error(found: &Pose2, truth: &Pose2) -> (f64, f64) {
    let (fx, fy, ft) = xy_theta(found);
    let (tx, ty, tt) = xy_theta(truth);
    (
        crate::pose::angle_distance(ft, tt).to_degrees(),
        (fx - tx).hypot(fy - ty),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::pose;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn square_path() -> Vec<Pose2> {
        (0..40)
            .map(|k| {
                let side = k / 10;
                let t = (k % 10) as f64 * 0.2;
                match side {
                    0 => pose(t, 0.0, 0.0),
                    1 => pose(2.0, t, FRAC_PI_2),
                    2 => pose(2.0 - t, 2.0, PI),
                    _ => pose(0.0, 2.0 - t, -FRAC_PI_2),
                }
            })
            .collect()
    }

    /// `path` with every pose from `first` on turned by `angle` about pose `first`.
    fn turned_from(path: &[Pose2], first: usize, angle: f64) -> Vec<Pose2> {
        let pivot = path[first];
        let twist = pivot * pose(0.0, 0.0, angle) * pivot.inverse();
        path.iter()
            .enumerate()
            .map(|(k, q)| if k >= first { twist * q } else { *q })
            .collect()
    }

    #[test]
    fn identical_trajectories_have_no_error() {
        let p = square_path();
        let a = absolute_error(&p, &p).unwrap();
        assert_eq!(a.rmse_m, 0.0);
        let r = relative_error(&p, &p, 1.0).unwrap();
        assert!(r.mean_translation_m < 1e-12);
        // 40 poses 0.2 m apart: pairs 5 steps apart, the last one starting at pose 34.
        assert_eq!(r.pairs, 35);
    }

    #[test]
    fn a_constant_offset_counts_in_ate_but_not_in_rpe() {
        let p = square_path();
        let shifted: Vec<Pose2> = p.iter().map(|q| pose(0.3, -0.4, 0.0) * q).collect();
        let a = absolute_error(&shifted, &p).unwrap();
        assert!((a.rmse_m - 0.5).abs() < 1e-9 && (a.max_m - 0.5).abs() < 1e-9);
        let r = relative_error(&shifted, &p, 1.0).unwrap();
        assert!(r.mean_translation_m < 1e-9);
    }

    #[test]
    fn the_aligned_ate_forgives_a_turn_of_the_whole_trajectory_and_nothing_else() {
        let p = square_path();
        let turned: Vec<Pose2> = p.iter().map(|q| pose(0.7, -0.2, 0.4) * q).collect();
        assert!(absolute_error(&turned, &p).unwrap().rmse_m > 0.5);
        let a = aligned_absolute_error(&turned, &p).unwrap();
        assert!(a.rmse_m < 1e-9 && a.mean_rotation_deg < 1e-6, "{a:?}");
        // A bend in the middle is not a rigid motion: it stays, though smaller than unaligned.
        let bent = turned_from(&p, 20, 0.2);
        let (raw, aligned) = (
            absolute_error(&bent, &p).unwrap().rmse_m,
            aligned_absolute_error(&bent, &p).unwrap().rmse_m,
        );
        assert!(aligned > 0.05 && aligned < raw, "{raw} {aligned}");
        // The fit is the least-squares one: no small turn or shift of it does better.
        let best = rigid_alignment(&bent, &p).unwrap();
        let cost = |a: &Pose2| -> f64 {
            bent.iter()
                .zip(&p)
                .map(|(e, r)| ((a * e).translation.vector - r.translation.vector).norm_squared())
                .sum()
        };
        for nudge in [
            pose(0.01, 0.0, 0.0),
            pose(0.0, -0.01, 0.0),
            pose(0.0, 0.0, 0.005),
        ] {
            assert!(cost(&best) < cost(&(nudge * best)));
            assert!(cost(&best) < cost(&(nudge.inverse() * best)));
        }
    }

    #[test]
    fn one_heading_error_shows_in_the_pairs_that_span_it() {
        let p = square_path();
        // A 0.1 rad heading error from pose 20 on, applied about pose 20: later poses swing.
        let e = turned_from(&p, 20, 0.1);
        let r = relative_error(&e, &p, 1.0).unwrap();
        // Only the pairs spanning pose 20 (i in 15..20, j = i + 5) see the turn, each by the chord
        // 2 sin(0.05) · |x_j − x_20|, with |x_j − x_20| = 0, 0.2, …, 0.8 m.
        let expected = 2.0 * 0.05f64.sin() * (0.2 + 0.4 + 0.6 + 0.8) / 35.0;
        assert!((r.mean_translation_m - expected).abs() < 1e-9, "{r:?}");
        assert!((r.mean_rotation_deg - 0.1f64.to_degrees() * 5.0 / 35.0).abs() < 1e-6);
    }

    #[test]
    fn transform_error_is_rotation_in_degrees_and_translation_in_metres() {
        let (r, t) = transform_error(&pose(1.0, 2.0, 3.1), &pose(1.3, 1.6, -3.1));
        assert!((r - (2.0 * PI - 6.2).to_degrees()).abs() < 1e-9);
        assert!((t - 0.5).abs() < 1e-12);
    }
}
