//! The real-map benchmarks' own refinement of a truth on the two maps' walls: trimmed
//! point-to-line ICP (Chen & Medioni 1992; Censi 2008, "An ICP variant using a point-to-line
//! metric"; trimmed as Chetverikov et al. 2002) between the maps' wall cells, each of A's wall
//! cells carrying the normal of the wall through it. A residual along a wall is no evidence (the
//! walls of two maps end where their runs stopped seeing them), so only the distance across it
//! counts. It shares nothing with the merge engine's refinement (a likelihood field and
//! Gauss–Newton), so that a benchmark's truth does not lean towards the optimum of the method it
//! judges: refined by the engine's own aligner, a truth coincided with every merge that landed in
//! its basin, to the micrometre.

use crate::grid::{CellState, OccupancyGrid};
use crate::pose::{Pose2, pose};
use crate::spatial::PointCells;
use nalgebra::{Point2, Vector2};

/// Pairs farther apart than this, first (m); each stage then halves it, down to
/// [`FINAL_REACH_CELLS`] cells of the coarser map. The start comes from the log's corrected poses,
/// fitted near the shared area: a few decimetres off at most, or the case is broken.
const FIRST_REACH_M: f64 = 0.4;
/// The last stage's pairing distance, in cells of the coarser map: two SLAM runs draw one wall
/// a cell apart, and a pair two cells apart is still that wall.
const FINAL_REACH_CELLS: f64 = 2.0;
/// The share of the pairs kept at each step, the nearest: doubled walls, doors open in one run,
/// and the overlap's edges give pairs that are no correspondence.
const KEPT_SHARE: f64 = 0.8;
/// Fewer pairs than this fix nothing (a short wall, a corner): no refinement.
const MIN_PAIRS: usize = 50;
/// Steps per stage at most.
const STEPS: usize = 40;
/// A wall cell's normal is that of the wall cells within this many cells of it.
const NORMAL_REACH_CELLS: f64 = 2.5;
/// Wall cells whose neighbours spread across the wall by more than this share of their spread
/// along it lie at a corner or in clutter: no normal, no pair.
const MAX_FLATNESS: f64 = 0.1;

/// `start` (the pose of B's frame in A's frame) moved to where B's walls lie closest to A's, or
/// `None` when too few of B's walls lie near A's to say.
pub fn refine_on_walls(a: &OccupancyGrid, b: &OccupancyGrid, start: &Pose2) -> Option<Pose2> {
    let cell = a.geometry().resolution().max(b.geometry().resolution());
    let normal_reach = NORMAL_REACH_CELLS * a.geometry().resolution();
    let targets = Lines::new(wall_cells(a), normal_reach, FIRST_REACH_M);
    let sources = wall_cells(b);
    let mut at = *start;
    let mut reach = FIRST_REACH_M;
    loop {
        for _ in 0..STEPS {
            let pairs = targets.pairs(&sources, &at, reach);
            if pairs.len() < MIN_PAIRS {
                return None;
            }
            let step = line_step(&pairs);
            at = step * at;
            if step.translation.vector.norm() < 1e-7 && step.rotation.angle().abs() < 1e-8 {
                break;
            }
        }
        let last = FINAL_REACH_CELLS * cell;
        if reach <= last {
            return Some(at);
        }
        reach = (reach / 2.0).max(last);
    }
}

/// The centres of a map's wall cells, in its frame.
fn wall_cells(map: &OccupancyGrid) -> Vec<Point2<f64>> {
    let g = map.geometry();
    (0..g.len())
        .filter(|&i| map.state(i) == CellState::Occupied)
        .map(|i| {
            let (c, r) = g.col_row(i);
            g.cell_center(c, r)
        })
        .collect()
}

/// A's wall cells, each with the normal of the wall through it (`None` at corners and clutter),
/// in cells for the searches.
struct Lines {
    walls: Vec<(Point2<f64>, Option<Vector2<f64>>)>,
    cells: PointCells,
}

impl Lines {
    /// `walls`' normals from their neighbours within `normal_reach`, in cells for searches within
    /// `reach` at most (and that).
    fn new(walls: Vec<Point2<f64>>, normal_reach: f64, reach: f64) -> Self {
        let mut walls: Vec<(Point2<f64>, Option<Vector2<f64>>)> =
            walls.into_iter().map(|p| (p, None)).collect();
        let cells = PointCells::new(&walls, reach.max(normal_reach));
        let normals: Vec<Option<Vector2<f64>>> = walls
            .iter()
            .map(|&(p, _)| {
                let near: Vec<Vector2<f64>> = cells
                    .within(&walls, p, normal_reach)
                    .map(|j| walls[j].0.coords)
                    .collect();
                if near.len() < 3 {
                    return None;
                }
                let mean = near.iter().sum::<Vector2<f64>>() / near.len() as f64;
                let spread = near
                    .iter()
                    .map(|q| (q - mean) * (q - mean).transpose())
                    .sum::<nalgebra::Matrix2<f64>>();
                let eigen = spread.symmetric_eigen();
                let (small, large) = if eigen.eigenvalues[0] <= eigen.eigenvalues[1] {
                    (0, 1)
                } else {
                    (1, 0)
                };
                (eigen.eigenvalues[small] <= MAX_FLATNESS * eigen.eigenvalues[large])
                    .then(|| eigen.eigenvectors.column(small).into_owned())
            })
            .collect();
        for (wall, normal) in walls.iter_mut().zip(normals) {
            wall.1 = normal;
        }
        Self { walls, cells }
    }

    /// Each source point (B's frame) that, placed at `at`, has a wall cell within `reach` and
    /// that cell a normal: the placed point, the cell and its normal, the nearest [`KEPT_SHARE`]
    /// of them by their distance across the wall.
    fn pairs(&self, sources: &[Point2<f64>], at: &Pose2, reach: f64) -> Vec<Pair> {
        let mut found: Vec<(f64, Pair)> = sources
            .iter()
            .filter_map(|s| {
                let placed = at * s;
                let (k, _) = self.cells.nearest(&self.walls, placed, reach, |_| true)?;
                let (target, normal) = self.walls[k];
                let normal = normal?;
                let across = normal.dot(&(placed - target));
                Some((
                    across.abs(),
                    Pair {
                        placed,
                        target,
                        normal,
                    },
                ))
            })
            .collect();
        found.sort_by(|x, y| x.0.total_cmp(&y.0));
        found.truncate((found.len() as f64 * KEPT_SHARE).ceil() as usize);
        found.into_iter().map(|(_, p)| p).collect()
    }
}

/// A source point placed in A's frame, paired with one of A's wall cells and its normal.
struct Pair {
    placed: Point2<f64>,
    target: Point2<f64>,
    normal: Vector2<f64>,
}

/// The small rigid motion (in A's frame) that most shortens the pairs' distances across their
/// walls (one Gauss–Newton step, rotating about the pairs' centroid). A direction that no wall
/// fixes (down a corridor) is damped, not moved along.
fn line_step(pairs: &[Pair]) -> Pose2 {
    let centre = pairs.iter().map(|p| p.placed.coords).sum::<Vector2<f64>>() / pairs.len() as f64;
    let mut h = nalgebra::Matrix3::<f64>::zeros();
    let mut g = nalgebra::Vector3::<f64>::zeros();
    for p in pairs {
        let arm = p.placed.coords - centre;
        let j = nalgebra::Vector3::new(
            p.normal.x,
            p.normal.y,
            p.normal.x * -arm.y + p.normal.y * arm.x,
        );
        let r = p.normal.dot(&(p.placed - p.target));
        h += j * j.transpose();
        g += j * r;
    }
    let damping = 1e-6 * h.trace().max(1e-12);
    let Some(delta) = (h + nalgebra::Matrix3::identity() * damping)
        .cholesky()
        .map(|c| c.solve(&-g))
    else {
        return Pose2::identity();
    };
    let about = pose(centre.x, centre.y, 0.0);
    about * pose(delta.x, delta.y, delta.z) * about.inverse()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::GridGeometry;
    use crate::pose::xy_theta;
    use rand::{RngExt, SeedableRng};

    /// A floor of rooms: wall segments (x0, y0, x1, y1) in the building's frame.
    fn building(rng: &mut rand_chacha::ChaCha8Rng) -> Vec<[f64; 4]> {
        let mut walls = vec![
            [0.0, 0.0, 16.0, 0.0],
            [16.0, 0.0, 16.0, 10.0],
            [16.0, 10.0, 0.0, 10.0],
            [0.0, 10.0, 0.0, 0.0],
            // A partition across the middle, so that the shared part fixes the transform.
            [8.0, 0.0, 8.0, 4.0],
        ];
        for _ in 0..6 {
            let x = rng.random_range(1.5..14.5);
            let y = rng.random_range(1.5..8.5);
            let w = rng.random_range(1.0..3.0);
            let h = rng.random_range(1.0..3.0);
            walls.push([x, y, x + w, y]);
            walls.push([x + w, y, x + w, y + h]);
            walls.push([x, y, x, y + h]);
        }
        walls
    }

    /// The walls within `keep` (a box of the building's frame) drawn into a map whose frame lies at
    /// `frame` in the building, at `res`.
    fn drawn(walls: &[[f64; 4]], frame: &Pose2, keep: [f64; 4], res: f64) -> OccupancyGrid {
        let to_map = frame.inverse();
        let g = GridGeometry::new(
            res,
            pose(-25.0, -25.0, 0.0),
            (50.0 / res) as usize,
            (50.0 / res) as usize,
        )
        .unwrap();
        let mut states = vec![CellState::Unknown; g.len()];
        for w in walls {
            let length = (w[2] - w[0]).hypot(w[3] - w[1]);
            let n = (length / (res / 4.0)).ceil() as usize;
            for k in 0..=n {
                let t = k as f64 / n as f64;
                let p = Point2::new(w[0] + t * (w[2] - w[0]), w[1] + t * (w[3] - w[1]));
                if p.x < keep[0] || p.y < keep[1] || p.x > keep[2] || p.y > keep[3] {
                    continue;
                }
                if let Some((c, r)) = g.cell_of(&(to_map * p)) {
                    states[g.index(c, r)] = CellState::Occupied;
                }
            }
        }
        OccupancyGrid::from_states(g, &states)
    }

    #[test]
    fn recovers_a_perturbed_transform_between_two_partial_maps() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for case in 0..12 {
            let walls = building(&mut rng);
            let res = [0.05, 0.1][case % 2];
            let frame_a = pose(
                rng.random_range(2.0..5.0),
                rng.random_range(2.0..5.0),
                rng.random_range(-3.0..3.0),
            );
            let frame_b = pose(
                rng.random_range(9.0..13.0),
                rng.random_range(4.0..7.0),
                rng.random_range(-3.0..3.0),
            );
            // A knows the west of the floor, B the east; they share the middle.
            let a = drawn(&walls, &frame_a, [-1.0, -1.0, 10.0, 11.0], res);
            let b = drawn(&walls, &frame_b, [6.0, -1.0, 17.0, 11.0], 0.05);
            let truth = frame_a.inverse() * frame_b;
            let nudge = pose(
                rng.random_range(-0.2..0.2),
                rng.random_range(-0.2..0.2),
                rng.random_range(-1.5f64..1.5).to_radians(),
            );
            let refined = refine_on_walls(&a, &b, &(truth * nudge)).expect("shared walls");
            let error = truth.inverse() * refined;
            assert!(
                error.translation.vector.norm() < 0.6 * res
                    && error.rotation.angle().abs() < 0.5f64.to_radians(),
                "case {case}: {:?} off",
                xy_theta(&error)
            );
        }
    }

    #[test]
    fn a_doubled_wall_does_not_pull_the_transform_off() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for case in 0..6 {
            let walls = building(&mut rng);
            let frame_b = pose(8.0, 5.0, rng.random_range(-3.0..3.0));
            let a = drawn(&walls, &Pose2::identity(), [-1.0, -1.0, 11.0, 11.0], 0.05);
            // B's run drew the floor's south wall twice, 0.25 m apart, over 8 m.
            let mut doubled = walls.clone();
            doubled.push([6.0, 0.25, 14.0, 0.25]);
            let b = drawn(&doubled, &frame_b, [5.0, -1.0, 17.0, 11.0], 0.05);
            let refined =
                refine_on_walls(&a, &b, &(frame_b * pose(0.1, -0.1, 0.01))).expect("shared walls");
            let error = frame_b.inverse() * refined;
            let single = drawn(&walls, &frame_b, [5.0, -1.0, 17.0, 11.0], 0.05);
            let plain = refine_on_walls(&a, &single, &(frame_b * pose(0.1, -0.1, 0.01)))
                .expect("shared walls");
            // Drawn at 5 cm in two frames, the walls themselves leave half a cell of doubt; the
            // doubled wall must add next to nothing to it.
            let pulled = plain.inverse() * refined;
            assert!(
                error.translation.vector.norm() < 0.03
                    && error.rotation.angle().abs() < 0.25f64.to_radians(),
                "case {case}: {:?} off",
                xy_theta(&error)
            );
            assert!(
                pulled.translation.vector.norm() < 0.01
                    && pulled.rotation.angle().abs() < 0.05f64.to_radians(),
                "case {case}: the doubled wall moved it by {:?}",
                xy_theta(&pulled)
            );
        }
    }

    #[test]
    fn maps_that_share_no_walls_give_no_refinement() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let walls = building(&mut rng);
        let a = drawn(&walls, &Pose2::identity(), [-1.0, -1.0, 4.0, 11.0], 0.05);
        let b = drawn(&walls, &Pose2::identity(), [12.0, -1.0, 17.0, 11.0], 0.05);
        assert!(refine_on_walls(&a, &b, &Pose2::identity()).is_none());
    }
}
