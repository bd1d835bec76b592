//! A trajectory judged by its own scans, with no reference.
//!
//! Across passes ([`cross_pass_consistency`]): where the robot passed a place twice, the walls its
//! two passes saw should lie on each other. Each return is compared with the nearest return of a
//! scan taken at least `min_travel_apart_m` of travel earlier or later (another pass); a crisp map
//! has them a centimetre or two apart, a bent or doubled one farther, or beyond the radius.
//!
//! Between neighbours ([`neighbour_fit`]): each scan's returns should lie on those of the scans
//! just before and after it; a pose off by a few centimetres shows there, whatever the rest of the
//! trajectory does.
//!
//! The same scans at the reference's poses give the reference's own figures, which say how far an
//! error against the reference can be trusted: the public "corrected" logs' poses are themselves a
//! SLAM's output.

use super::trajectory::travel_along;
use crate::pose::Pose2;
use crate::spatial::PointCells;
use nalgebra::Point2;
use serde::Serialize;

/// What counts as another pass and as agreeing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConsistencyOptions {
    /// Returns farther than this from the sensor are left out (m). Default 15 m.
    pub max_range_m: f64,
    /// Two scans are of different passes when this much travel lies between them (m). Default
    /// 30 m, twice the range: two scans that see one point within the range lie within twice the
    /// range of each other, so scans farther apart along the trajectory that see it came back.
    pub min_travel_apart_m: f64,
    /// A return with no other pass's return nearer than this (m) counts as seen once. Default
    /// 0.25 m: a doubled wall or a 1 m step's odometry error lies beyond it.
    pub radius_m: f64,
}

impl Default for ConsistencyOptions {
    fn default() -> Self {
        Self {
            max_range_m: 15.0,
            min_travel_apart_m: 30.0,
            radius_m: 0.25,
        }
    }
}

/// How well the passes agree.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Consistency {
    /// Returns compared.
    pub returns: usize,
    /// Share of them with another pass's return within the radius.
    pub revisited_share: f64,
    /// Mean distance to it, over those (m).
    pub mean_m: f64,
    /// Median distance to it, over those (m).
    pub median_m: f64,
}

/// `scans[i]` are scan i's returns in the frame of `poses[i]` (`max_range_m` counts from its
/// origin). `None` when no return has another
/// pass's return within the radius (a log that never comes back).
pub fn cross_pass_consistency(
    poses: &[Pose2],
    scans: &[Vec<Point2<f64>>],
    options: &ConsistencyOptions,
) -> Option<Consistency> {
    assert_eq!(poses.len(), scans.len(), "one pose per scan");
    let travel = travel_along(poses);
    let placed = placed_returns(poses, scans, options.max_range_m, |k| travel[k]);
    let grid = PointCells::new(&placed, options.radius_m);
    let mut nearest: Vec<f64> = placed
        .iter()
        .filter_map(|&(p, t)| {
            grid.nearest(&placed, p, options.radius_m, |u| {
                (t - u).abs() >= options.min_travel_apart_m
            })
            .map(|(_, d)| d)
        })
        .collect();
    if nearest.is_empty() {
        return None;
    }
    nearest.sort_by(f64::total_cmp);
    Some(Consistency {
        returns: placed.len(),
        revisited_share: nearest.len() as f64 / placed.len() as f64,
        mean_m: nearest.iter().sum::<f64>() / nearest.len() as f64,
        median_m: nearest[nearest.len() / 2],
    })
}

/// What counts as a scan's neighbour and as agreeing, for [`neighbour_fit`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NeighbourOptions {
    /// Returns farther than this from the sensor are left out (m). Default 15 m.
    pub max_range_m: f64,
    /// A scan's neighbours are the other scans within this much travel of it (m). Default 2 m:
    /// the two to four scans on either side of a logged scan, where the chain's own error is a
    /// centimetre or two and a pose's error shows as its own.
    pub within_travel_m: f64,
    /// A return with no neighbour's return nearer than this (m) is left out (it saw what they
    /// did not). Default 0.25 m.
    pub radius_m: f64,
    /// A scan with fewer returns near a neighbour's than this has no figure. Default 20.
    pub min_returns: usize,
}

impl Default for NeighbourOptions {
    fn default() -> Self {
        Self {
            max_range_m: 15.0,
            within_travel_m: 2.0,
            radius_m: 0.25,
            min_returns: 20,
        }
    }
}

/// How well a trajectory's scans lie on their neighbours', over the scans that have a figure.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct NeighbourFit {
    /// Scans with a figure.
    pub scans: usize,
    /// Median over those scans of each one's median distance from its returns to the nearest
    /// return of a neighbour (m).
    pub median_m: f64,
    /// Their mean (m).
    pub mean_m: f64,
}

/// Each scan's median distance (m) from its returns to the nearest return of a neighbouring scan
/// (another scan within `within_travel_m` of travel), `None` for a scan with fewer than
/// `min_returns` returns near one: a local figure of a trajectory with no reference needed.
/// A pose's own error shows here, and an error against a reference's poses that the reference's
/// scans do not bear out is the reference's.
pub fn neighbour_fit(
    poses: &[Pose2],
    scans: &[Vec<Point2<f64>>],
    options: &NeighbourOptions,
) -> Vec<Option<f64>> {
    assert_eq!(poses.len(), scans.len(), "one pose per scan");
    let travel = travel_along(poses);
    let placed = placed_returns(poses, scans, options.max_range_m, |k| (travel[k], k));
    let grid = PointCells::new(&placed, options.radius_m);
    let mut per_scan: Vec<Vec<f64>> = vec![Vec::new(); poses.len()];
    for &(p, (t, k)) in &placed {
        let neighbour = |(u, j): (f64, usize)| j != k && (t - u).abs() <= options.within_travel_m;
        if let Some((_, d)) = grid.nearest(&placed, p, options.radius_m, neighbour) {
            per_scan[k].push(d);
        }
    }
    per_scan
        .into_iter()
        .map(|mut d| {
            (d.len() >= options.min_returns.max(1)).then(|| {
                d.sort_by(f64::total_cmp);
                d[d.len() / 2]
            })
        })
        .collect()
}

/// The figure of [`neighbour_fit`]'s scans, `None` when no scan has one.
pub fn summarise_neighbour_fit(per_scan: &[Option<f64>]) -> Option<NeighbourFit> {
    let mut d: Vec<f64> = per_scan.iter().flatten().copied().collect();
    if d.is_empty() {
        return None;
    }
    d.sort_by(f64::total_cmp);
    Some(NeighbourFit {
        scans: d.len(),
        median_m: d[d.len() / 2],
        mean_m: d.iter().sum::<f64>() / d.len() as f64,
    })
}

/// Every return of `scans` within `max_range_m` of its sensor, placed by its scan's pose, with
/// what `tag` says of its scan (by index).
fn placed_returns<K>(
    poses: &[Pose2],
    scans: &[Vec<Point2<f64>>],
    max_range_m: f64,
    tag: impl Fn(usize) -> K,
) -> Vec<(Point2<f64>, K)> {
    let tag = &tag;
    poses
        .iter()
        .zip(scans)
        .enumerate()
        .flat_map(|(k, (pose, points))| {
            points
                .iter()
                .filter(move |p| p.coords.norm() <= max_range_m)
                .map(move |p| (pose * p, tag(k)))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::pose;
    use rand::{Rng, RngExt, SeedableRng};

    /// The returns of a square room's walls (a 6 m square about the origin) seen from `at`, every
    /// 2° all round, with range noise of 1 cm; in the frame of `at`.
    fn room_scan(at: &Pose2, rng: &mut impl Rng) -> Vec<Point2<f64>> {
        let half = 3.0;
        let origin = at.translation.vector;
        (0..180)
            .map(|k| {
                let bearing = at.rotation.angle() + (2.0 * k as f64).to_radians();
                let (s, c) = bearing.sin_cos();
                // The nearest of the four walls along the beam.
                let range = [
                    (c > 1e-9).then(|| (half - origin.x) / c),
                    (c < -1e-9).then(|| (-half - origin.x) / c),
                    (s > 1e-9).then(|| (half - origin.y) / s),
                    (s < -1e-9).then(|| (-half - origin.y) / s),
                ]
                .into_iter()
                .flatten()
                .fold(f64::INFINITY, f64::min);
                let range = range + rng.random_range(-0.01..0.01);
                let world = Point2::new(origin.x + c * range, origin.y + s * range);
                at.inverse() * world
            })
            .collect()
    }

    /// Two laps round a circle of 1.5 m radius in the room, 64 scans (9.4 m) a lap.
    fn laps() -> Vec<Pose2> {
        (0..2 * 64)
            .map(|k| {
                let a = (k % 64) as f64 / 64.0 * std::f64::consts::TAU;
                pose(1.5 * a.cos(), 1.5 * a.sin(), a + 0.3 * (k as f64).sin())
            })
            .collect()
    }

    #[test]
    fn a_second_lap_that_lies_on_the_first_is_crisp_and_one_moved_by_a_decimetre_is_not() {
        for seed in 0..5 {
            let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
            let truth = laps();
            let scans: Vec<_> = truth.iter().map(|p| room_scan(p, &mut rng)).collect();
            // Laps of 9.4 m: another pass is a lap later.
            let options = ConsistencyOptions {
                min_travel_apart_m: 8.0,
                ..ConsistencyOptions::default()
            };
            let right = cross_pass_consistency(&truth, &scans, &options).unwrap();
            assert!(right.revisited_share > 0.9, "{right:?}");
            assert!(right.mean_m < 0.02, "{right:?}");
            // The second lap 0.1 m off along x and 1° turned, as a drift would leave it.
            let shift = pose(0.1, 0.0, 1f64.to_radians());
            let drifted: Vec<Pose2> = truth
                .iter()
                .enumerate()
                .map(|(k, p)| if k >= 64 { shift * p } else { *p })
                .collect();
            let wrong = cross_pass_consistency(&drifted, &scans, &options).unwrap();
            assert!(
                wrong.mean_m > 2.0 * right.mean_m,
                "{wrong:?} against {right:?}"
            );
            assert!(wrong.median_m > right.median_m);
        }
    }

    #[test]
    fn scans_at_their_true_poses_lie_closer_on_their_neighbours_than_at_jittered_ones() {
        for seed in 0..5 {
            let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
            // A walk across the room, scans 0.3 m apart (neighbours within 2 m: six or so a side).
            let truth: Vec<Pose2> = (0..15)
                .map(|k| {
                    pose(
                        -2.1 + 0.3 * k as f64,
                        0.4 * (k as f64 * 0.5).sin(),
                        0.1 * k as f64,
                    )
                })
                .collect();
            let scans: Vec<_> = truth.iter().map(|p| room_scan(p, &mut rng)).collect();
            // Every pose off by 3 cm and 0.5° in a random direction, as a noisy reference is.
            let jittered: Vec<Pose2> = truth
                .iter()
                .map(|p| {
                    let a = rng.random_range(0.0..std::f64::consts::TAU);
                    let turn = if rng.random_bool(0.5) { 0.5f64 } else { -0.5 };
                    p * pose(0.03 * a.cos(), 0.03 * a.sin(), turn.to_radians())
                })
                .collect();
            let options = NeighbourOptions::default();
            let right = neighbour_fit(&truth, &scans, &options);
            let wrong = neighbour_fit(&jittered, &scans, &options);
            assert!(right.iter().all(Option::is_some), "{right:?}");
            let closer = right
                .iter()
                .zip(&wrong)
                .filter(|(r, w)| r.unwrap() < w.unwrap())
                .count();
            assert!(closer >= 13, "seed {seed}: {closer} of 15 closer");
            let (r, w) = (
                summarise_neighbour_fit(&right).unwrap(),
                summarise_neighbour_fit(&wrong).unwrap(),
            );
            // The walls' own noise (±1 cm) is what is left at the true poses.
            assert!(r.median_m < 0.01, "{r:?}");
            assert!(w.median_m > 2.0 * r.median_m, "{w:?} against {r:?}");
        }
    }

    #[test]
    fn a_scan_that_sees_nothing_its_neighbours_see_has_no_neighbour_figure() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        let poses = [pose(0.0, 0.0, 0.0), pose(10.0, 0.0, 0.0)];
        let scans: Vec<_> = poses.iter().map(|p| room_scan(p, &mut rng)).collect();
        // 10 m of travel apart: no neighbours at all.
        let fit = neighbour_fit(&poses, &scans, &NeighbourOptions::default());
        assert_eq!(fit, vec![None, None]);
        assert_eq!(summarise_neighbour_fit(&fit), None);
        assert!(neighbour_fit(&[], &[], &NeighbourOptions::default()).is_empty());
    }

    #[test]
    fn a_trajectory_that_never_comes_back_has_no_figure() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        let poses: Vec<Pose2> = (0..20).map(|k| pose(0.1 * k as f64, 0.0, 0.0)).collect();
        let scans: Vec<_> = poses.iter().map(|p| room_scan(p, &mut rng)).collect();
        assert_eq!(
            cross_pass_consistency(&poses, &scans, &ConsistencyOptions::default()),
            None
        );
        assert_eq!(
            cross_pass_consistency(&[], &[], &ConsistencyOptions::default()),
            None
        );
    }
}
