//! Local refinement of a scan pose by Gauss–Newton on the bilinearly interpolated likelihood field,
//! as Hector SLAM does on its occupancy map (Kohlbrecher et al., "A flexible and scalable SLAM
//! system with full 3D motion estimation", SSRR 2011): minimise Σ (1 − F(T·pᵢ))² over T = (x, y, θ).
//! It starts from the correlative matcher's lattice pose and reaches sub-cell, sub-step precision.

use super::field::LikelihoodField;
use crate::pose::{Pose2, normalize_angle, pose, xy_theta};
use nalgebra::{Matrix2, Matrix3, Point2, Vector3};

/// Iteration limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaussNewtonOptions {
    /// Iterations at most. Default 10.
    pub iterations: usize,
    /// Stop when a step moves less than this (m, and rad × 1 m). Default 1e-4.
    pub tolerance: f64,
    /// The refined pose may move at most this far from the start (m); farther means the local
    /// minimum is not the one the search found, and the start is kept. Default 0.1 m.
    pub max_shift: f64,
    /// End at the iterate before a step that does not lower the cost. On a bilinear field a full
    /// step can overshoot the optimum, and the iterates then circle it without converging: every
    /// map-alignment refinement ran to its 30 iterations. (SLAM keeps its full iterations: on
    /// classroom-three stopping early cost robot_2 0.014 m of ATE.) Default false.
    pub stop_when_cost_rises: bool,
}

impl Default for GaussNewtonOptions {
    fn default() -> Self {
        Self {
            iterations: 10,
            tolerance: 1e-4,
            max_shift: 0.1,
            stop_when_cost_rises: false,
        }
    }
}

/// A Gaussian belief about a pose: its mean and the information (inverse covariance) of
/// (x, y, θ), in the cost's units (a residual of the field counts 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PosePrior {
    /// The pose believed.
    pub mean: Pose2,
    /// Information of (x, y, θ) about it.
    pub information: Matrix3<f64>,
}

/// The refiner.
#[derive(Debug, Clone)]
pub struct GaussNewtonRefiner {
    options: GaussNewtonOptions,
}

impl GaussNewtonRefiner {
    /// A refiner with `options`.
    pub fn new(options: GaussNewtonOptions) -> Self {
        Self { options }
    }

    /// The mean field value of `points` placed at `at` (interpolated).
    pub fn score(field: &LikelihoodField, points: &[Point2<f64>], at: &Pose2) -> f64 {
        let geo = field.geometry();
        let sum: f64 = points
            .iter()
            .map(|p| {
                let (u, v) = geo.to_cell_coords(&(at * p));
                field.interpolate(u, v).0
            })
            .sum();
        sum / points.len().max(1) as f64
    }

    /// The refined pose, never worse (by the interpolated score) than `start`.
    pub fn refine(&self, field: &LikelihoodField, points: &[Point2<f64>], start: &Pose2) -> Pose2 {
        self.refine_with_prior(field, points, start, None)
    }

    /// As [`Self::refine`], the cost adding `prior`'s quadratic pull towards its pose: the motion
    /// model's word on where the scan was taken, which a field's gradient along a wall does not
    /// otherwise hear.
    pub fn refine_with_prior(
        &self,
        field: &LikelihoodField,
        points: &[Point2<f64>],
        start: &Pose2,
        prior: Option<&PosePrior>,
    ) -> Pose2 {
        let geo = field.geometry();
        let inv_res = 1.0 / geo.resolution();
        let (x0, y0, th0) = xy_theta(start);
        let mut state = Vector3::new(x0, y0, th0);
        let start_score = Self::score(field, points, start);
        let mut last_cost = f64::INFINITY;
        let mut previous = state;
        for _ in 0..self.options.iterations {
            let (s, c) = state.z.sin_cos();
            let mut h = Matrix3::zeros();
            let mut g = Vector3::zeros();
            let mut cost = 0.0;
            for p in points {
                let w = Point2::new(state.x + c * p.x - s * p.y, state.y + s * p.x + c * p.y);
                let (u, v) = geo.to_cell_coords(&w);
                let (value, du, dv) = field.interpolate(u, v);
                // The map is axis aligned (SLAM maps are), so d(cell)/d(world) = 1/resolution.
                let (gx, gy) = (du * inv_res, dv * inv_res);
                let dth = gx * (-s * p.x - c * p.y) + gy * (c * p.x - s * p.y);
                let jac = Vector3::new(gx, gy, dth);
                let residual = 1.0 - value;
                h += jac * jac.transpose();
                g += jac * residual;
                cost += residual * residual;
            }
            if let Some(prior) = prior {
                let (mx, my, mth) = xy_theta(&prior.mean);
                let off = Vector3::new(mx - state.x, my - state.y, normalize_angle(mth - state.z));
                h += prior.information;
                g += prior.information * off;
                cost += off.dot(&(prior.information * off));
            }
            if self.options.stop_when_cost_rises && cost >= last_cost {
                state = previous;
                break;
            }
            (last_cost, previous) = (cost, state);
            // A little damping keeps flat directions (a corridor) where they are.
            let damping = 1e-6 * h.trace().max(1e-9);
            let Some(step) = (h + Matrix3::identity() * damping)
                .try_inverse()
                .map(|i| i * g)
            else {
                break;
            };
            state += step;
            if step.x.hypot(step.y) + step.z.abs() < self.options.tolerance {
                break;
            }
        }
        let refined = pose(state.x, state.y, state.z);
        let moved = (state.x - x0).hypot(state.y - y0);
        if moved <= self.options.max_shift && Self::score(field, points, &refined) >= start_score {
            refined
        } else {
            *start
        }
    }
}

/// The information of a scan match: the curvature of Σ (1 − F(T·p))² at `at` (field gradients
/// through the pose's Jacobian), scaled so that the best-determined translation has σ = `sigma_m`.
/// Along a corridor, where the scan cannot say where it is, it says little. `None` when the match
/// determines no direction (an empty or featureless view).
pub fn match_information(
    field: &LikelihoodField,
    points: &[Point2<f64>],
    at: &Pose2,
    sigma_m: f64,
) -> Option<Matrix3<f64>> {
    let geo = field.geometry();
    let inv_res = 1.0 / geo.resolution();
    let (s, c) = at.rotation.angle().sin_cos();
    let mut h = Matrix3::zeros();
    for p in points {
        let (u, v) = geo.to_cell_coords(&(at * p));
        let (_, du, dv) = field.interpolate(u, v);
        let (gx, gy) = (du * inv_res, dv * inv_res);
        let j = Vector3::new(gx, gy, gx * (-s * p.x - c * p.y) + gy * (c * p.x - s * p.y));
        h += j * j.transpose();
    }
    let translation = Matrix2::new(h[(0, 0)], h[(0, 1)], h[(1, 0)], h[(1, 1)]);
    let strongest = translation.symmetric_eigenvalues().max();
    if !(strongest.is_finite() && strongest > 1e-9) {
        return None;
    }
    Some(h / (strongest * sigma_m * sigma_m))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{CellState, GridGeometry, OccupancyGrid};
    use crate::pose::angle_distance;
    use rand::{RngExt, SeedableRng};

    #[test]
    fn converges_to_sub_cell_precision_on_a_corner_room() {
        // Walls drawn at cell centres; points sampled on the walls' true lines.
        let geo = GridGeometry::new(0.05, pose(0.0, 0.0, 0.0), 120, 120).unwrap();
        let mut states = vec![CellState::Free; geo.len()];
        for i in 10..110 {
            for (c, r) in [(i, 10), (10, i), (i, 109), (109, i), (60, i / 2 + 30)] {
                states[geo.index(c, r)] = CellState::Occupied;
            }
        }
        let map = OccupancyGrid::from_states(geo, &states);
        let field = LikelihoodField::of_map(&map, 1.5, 0);
        let truth = pose(3.0, 2.8, 0.3);
        let points: Vec<Point2<f64>> = (0..geo.len())
            .filter(|i| states[*i] == CellState::Occupied)
            .map(|i| {
                let (c, r) = geo.col_row(i);
                truth.inverse_transform_point(&geo.cell_center(c, r))
            })
            .collect();
        let refiners = [false, true].map(|stop_when_cost_rises| {
            GaussNewtonRefiner::new(GaussNewtonOptions {
                stop_when_cost_rises,
                ..GaussNewtonOptions::default()
            })
        });
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        for _ in 0..20 {
            let start = pose(
                3.0 + rng.random_range(-0.04..0.04),
                2.8 + rng.random_range(-0.04..0.04),
                0.3 + rng.random_range(-0.01..0.01),
            );
            for refiner in &refiners {
                let r = refiner.refine(&field, &points, &start);
                let (x, y, th) = xy_theta(&r);
                assert!((x - 3.0).hypot(y - 2.8) < 0.005, "{r:?}");
                assert!(angle_distance(th, 0.3) < 0.002);
            }
        }
    }

    #[test]
    fn along_a_corridor_the_prior_decides_what_the_walls_cannot() {
        // Walls along x at y = 2 and y = 4, 6 m long; the scan sees 2 m of each from (3, 3).
        let geo = GridGeometry::new(0.05, pose(0.0, 0.0, 0.0), 120, 120).unwrap();
        let mut states = vec![CellState::Free; geo.len()];
        for c in 0..120 {
            for r in [40, 80] {
                states[geo.index(c, r)] = CellState::Occupied;
            }
        }
        let map = OccupancyGrid::from_states(geo, &states);
        let field = LikelihoodField::of_map(&map, 1.5, 0);
        let truth = pose(3.0, 3.0, 0.0);
        let points: Vec<Point2<f64>> = (0..geo.len())
            .filter(|i| states[*i] == CellState::Occupied)
            .map(|i| geo.col_row(i))
            .filter(|&(c, _)| (40..80).contains(&c))
            .map(|(c, r)| truth.inverse_transform_point(&geo.cell_center(c, r)))
            .collect();
        let refiner = GaussNewtonRefiner::new(GaussNewtonOptions::default());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        for _ in 0..10 {
            let along =
                rng.random_range(0.03..0.08) * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            let start = pose(3.0 + along, 3.0 + rng.random_range(-0.03..0.03), 0.0);
            // Alone, the walls fix y and leave x where it started.
            let (x, y, _) = xy_theta(&refiner.refine(&field, &points, &start));
            assert!((y - 3.0).abs() < 0.005 && (x - start.translation.x).abs() < 0.01);
            // Odometry believing the truth to 2 cm brings x back, and leaves y to the walls.
            let information = 0.5 * points.len() as f64 / 0.02f64.powi(2);
            let prior = PosePrior {
                mean: truth,
                information: Matrix3::from_diagonal(&Vector3::new(information, information, 1.0)),
            };
            let (x, y, _) =
                xy_theta(&refiner.refine_with_prior(&field, &points, &start, Some(&prior)));
            assert!(
                (x - 3.0).abs() < 0.005 && (y - 3.0).abs() < 0.005,
                "{x} {y} from {start:?}"
            );
        }
    }
}
