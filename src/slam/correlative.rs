//! Real-time correlative scan matching (E. Olson, "Real-time correlative scan matching", ICRA
//! 2009), in its multi-resolution form: an exhaustive search over a window of rotations and
//! translations around the prior, made fast by branch and bound over a pyramid of block maxima of
//! the likelihood field (as in Cartographer's fast correlative scan matcher, Hess et al. 2016).
//! The score of a pose is the mean field value at the scan's points; the result is the best pose
//! on the search lattice (one cell, one angular step), which Gauss–Newton then refines.

use super::field::LikelihoodField;
use super::shifted_sum::Cells;
use crate::grid::GridGeometry;
use crate::pose::{Pose2, pose, xy_theta};
use nalgebra::Point2;
use std::cell::OnceCell;

/// The search window and lattice.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CorrelativeOptions {
    /// Half-width of the translation window (m). Default 0.3 m.
    pub linear_window: f64,
    /// Half-width of the rotation window (rad). Default 15°.
    pub angular_window: f64,
    /// A match scoring below this mean field value is rejected. Default 0.3.
    pub min_score: f64,
    /// The rotation lattice's step at least (rad). The step is otherwise the turn that moves
    /// the farthest point by one cell, which over a whole map is a small fraction of a degree
    /// (a search whose rotations are already on a lattice of their own needs no finer one).
    /// Default 0.
    pub min_angular_step: f64,
}

/// How far from the prior the pose may plausibly be: a candidate's score is multiplied by
/// exp(−½ (|Δt| / σₜ)² − ½ (Δθ / σᵣ)²) (Olson's p(x | u); Cartographer's real-time matcher weighs
/// candidates the same way), so that where the scan alone cannot decide (along a corridor) the
/// odometry does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionPrior {
    /// σₜ (m).
    pub sigma_m: f64,
    /// σᵣ (rad).
    pub sigma_rad: f64,
}

impl Default for CorrelativeOptions {
    fn default() -> Self {
        Self {
            linear_window: 0.3,
            angular_window: 15f64.to_radians(),
            min_score: 0.3,
            min_angular_step: 0.0,
        }
    }
}

/// A match: the pose found and its score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Match {
    /// Pose of the scan origin in the map frame.
    pub pose: Pose2,
    /// Mean field value at the scan points (0…1), without the prior.
    pub score: f64,
}

/// The matcher.
#[derive(Debug, Clone)]
pub struct CorrelativeMatcher {
    options: CorrelativeOptions,
}

/// How many distinct leaves a search keeps, how far apart, and whether it skips the blocks that
/// [`suppressed`] says cannot change them (always, but for the test that shows it changes nothing).
#[derive(Clone, Copy)]
struct Search {
    keep: usize,
    separation: i32,
    skip_suppressed: bool,
    /// Whether a single best match's roots may be blocks of rotations (always, but for the test
    /// that shows the best is as good).
    block_rotations: bool,
}

#[derive(Clone, Copy)]
struct Candidate {
    /// The first rotation of the node's block of rotations.
    rotation: usize,
    /// How many rotations the node holds: 1 below the roots, more at a root of a search that
    /// branches over rotations too.
    rotations: usize,
    dx: i32,
    dy: i32,
    /// Fit times the prior: what the search maximises (an upper bound above the leaves).
    score: f32,
    /// Mean field value alone (an upper bound above the leaves).
    fit: f32,
}

impl CorrelativeMatcher {
    /// A matcher with `options`.
    pub fn new(options: CorrelativeOptions) -> Self {
        Self { options }
    }

    /// The options.
    pub fn options(&self) -> &CorrelativeOptions {
        &self.options
    }

    /// The best pose for `points` (scan frame) within the window around `prior`, or `None` when
    /// nothing in the window scores `min_score`.
    pub fn best_match(
        &self,
        field: &LikelihoodField,
        points: &[Point2<f64>],
        prior: &Pose2,
        uncertainty: &MotionPrior,
    ) -> Option<Match> {
        self.best_matches(field, points, prior, uncertainty, 1, 0)
            .into_iter()
            .next()
    }

    /// The `keep` best poses, best first, no two within `separation` cells of each other in
    /// translation (the local maxima a map merger wants as distinct hypotheses).
    pub fn best_matches(
        &self,
        field: &LikelihoodField,
        points: &[Point2<f64>],
        prior: &Pose2,
        uncertainty: &MotionPrior,
        keep: usize,
        separation: i32,
    ) -> Vec<Match> {
        let search = Search {
            keep,
            separation,
            skip_suppressed: true,
            block_rotations: true,
        };
        self.search(field, points, prior, uncertainty, search)
    }

    fn search(
        &self,
        field: &LikelihoodField,
        points: &[Point2<f64>],
        prior: &Pose2,
        uncertainty: &MotionPrior,
        search: Search,
    ) -> Vec<Match> {
        let Search {
            keep,
            separation,
            skip_suppressed,
            block_rotations,
        } = search;
        if points.is_empty() || keep == 0 {
            return Vec::new();
        }
        let geometry = *field.geometry();
        let res = geometry.resolution();
        let reach = points
            .iter()
            .map(|p| p.coords.norm())
            .fold(0.0f64, f64::max)
            .max(res);
        // The rotation that moves the farthest point by one cell (Hess et al. 2016, eq. 7).
        let step = one_cell_turn(res, reach)
            .max(1e-4)
            .max(self.options.min_angular_step);
        let turns = (self.options.angular_window / step).ceil() as i32;
        let window = (self.options.linear_window / res).ceil() as i32;
        let (px, py, pth) = xy_theta(prior);
        // Points of each rotation, as integer cells of the prior's translation, made when first
        // read: the roots of blocks of rotations read their middle rotation's alone, and most
        // blocks are never split (turning every rotation's points was 7 % of a log's time).
        let scans: Vec<OnceCell<Cells>> = (-turns..=turns).map(|_| OnceCell::new()).collect();
        let cells = |rot: usize| -> &Cells {
            scans[rot].get_or_init(|| {
                let k = rot as i32 - turns;
                cells_at(&geometry, points, px, py, pth + k as f64 * step)
            })
        };
        let n = points.len() as f32;
        // The prior's factor for a rotation, and its largest value over a block of translations
        // (from the block's nearest point to the prior), which keeps the bounds upper bounds.
        let (ts, rs) = (res / uncertainty.sigma_m, step / uncertainty.sigma_rad);
        let rotation_prior: Vec<f32> = (0..scans.len())
            .map(|rot| {
                let k = (rot as i32 - turns) as f64 * rs;
                (-0.5 * k * k).exp() as f32
            })
            .collect();
        let translation_prior = |k: usize, dx: i32, dy: i32| -> f32 {
            let span = (1i32 << k) - 1;
            let nearest = |lo: i32| -> f64 {
                if lo > 0 {
                    lo as f64
                } else if lo + span < 0 {
                    (lo + span) as f64
                } else {
                    0.0
                }
            };
            let (x, y) = (nearest(dx) * ts, nearest(dy) * ts);
            (-0.5 * (x * x + y * y)).exp() as f32
        };
        let score_at = |rot: usize, k: usize, dx: i32, dy: i32| -> (f32, f32) {
            let fit = field.bound_sum(k, cells(rot), dx, dy) / n;
            (
                fit * rotation_prior[rot] * translation_prior(k, dx, dy),
                fit,
            )
        };
        let mut depth = field.depth().min((2 * window + 1).ilog2() as usize);
        // The roots of a search over many rotations are blocks of rotations (a wide search's
        // thousands of rotations bounded one by one were nine tenths of its sums), split into
        // single rotations when popped. Only for a single best match: which of two equal leaves
        // is found first could change the kept set of several.
        let blocks = (block_rotations && keep == 1 && scans.len() >= 64)
            .then(|| rotation_blocks(res, reach, step, depth))
            .flatten();
        let (block, spread) = match blocks {
            Some(blocks) => {
                depth -= 1;
                blocks
            }
            None => (1, 0),
        };
        let top = 1i32 << depth;
        let block_score_at = |first: usize, count: usize, k: usize, dx: i32, dy: i32| {
            let middle = cells(first + count / 2);
            let fit = block_fit_sum(field, middle, spread, k, dx, dy) / n;
            let prior = rotation_prior[first..first + count]
                .iter()
                .fold(0.0f32, |a, &b| a.max(b));
            (fit * prior * translation_prior(k, dx, dy), fit)
        };
        let mut stack: Vec<(usize, Candidate)> = Vec::new();
        let mut roots = Vec::new();
        let mut first = 0;
        while first < scans.len() {
            let count = block.min(scans.len() - first);
            let mut dx = -window;
            while dx <= window {
                let mut dy = -window;
                while dy <= window {
                    let (score, fit) = if count == 1 {
                        score_at(first, depth, dx, dy)
                    } else {
                        block_score_at(first, count, depth, dx, dy)
                    };
                    roots.push(Candidate {
                        rotation: first,
                        rotations: count,
                        dx,
                        dy,
                        score,
                        fit,
                    });
                    dy += top;
                }
                dx += top;
            }
            first += count;
        }
        // A root that fits below the minimum, or scores nothing, would be dropped when popped:
        // dropped before the sort instead (a wide search's roots are thousands).
        roots.retain(|c| c.score > 0.0 && c.fit >= self.options.min_score as f32);
        // Lowest first, so the best is popped first.
        roots.sort_by(|a, b| a.score.total_cmp(&b.score));
        stack.extend(roots.into_iter().map(|c| (depth, c)));
        // The kept leaves, best first; a node must beat the worst of them once they are full.
        let mut kept: Vec<Candidate> = Vec::with_capacity(keep + 1);
        while let Some((k, c)) = stack.pop() {
            let bar = if kept.len() == keep {
                kept[keep - 1].score
            } else {
                0.0
            };
            if c.score <= bar || c.fit < self.options.min_score as f32 {
                continue;
            }
            if c.rotations > 1 {
                let mut singles: Vec<(usize, Candidate)> = (c.rotation..c.rotation + c.rotations)
                    .map(|rotation| {
                        let (score, fit) = score_at(rotation, k, c.dx, c.dy);
                        let single = Candidate {
                            rotation,
                            rotations: 1,
                            score,
                            fit,
                            ..c
                        };
                        (k, single)
                    })
                    .collect();
                singles.sort_by(|a, b| a.1.score.total_cmp(&b.1.score));
                stack.extend(singles);
                continue;
            }
            if skip_suppressed
                && k > 0
                && separation > 0
                && suppressed(&kept, &c, (1i32 << k) - 1, separation)
            {
                continue;
            }
            if k == 0 {
                let near = kept.iter().position(|o| {
                    (o.dx - c.dx).abs() <= separation && (o.dy - c.dy).abs() <= separation
                });
                match near {
                    Some(i) if kept[i].score >= c.score => {}
                    Some(i) => {
                        kept.remove(i);
                        let at = kept.partition_point(|o| o.score >= c.score);
                        kept.insert(at, c);
                    }
                    None => {
                        let at = kept.partition_point(|o| o.score >= c.score);
                        kept.insert(at, c);
                        kept.truncate(keep);
                    }
                }
                continue;
            }
            let half = 1i32 << (k - 1);
            // At most four children, on the stack frame: a node is expanded per few bound sums.
            let mut children = [c; 4];
            let mut count = 0;
            for ox in [0, half] {
                for oy in [0, half] {
                    let (dx, dy) = (c.dx + ox, c.dy + oy);
                    if dx > window || dy > window {
                        continue;
                    }
                    let (score, fit) = score_at(c.rotation, k - 1, dx, dy);
                    children[count] = Candidate {
                        rotation: c.rotation,
                        rotations: 1,
                        dx,
                        dy,
                        score,
                        fit,
                    };
                    count += 1;
                }
            }
            let children = &mut children[..count];
            children.sort_by(|a, b| a.score.total_cmp(&b.score));
            stack.extend(children.iter().map(|&ch| (k - 1, ch)));
        }
        kept.into_iter()
            .map(|c| {
                let theta = pth + (c.rotation as i32 - turns) as f64 * step;
                Match {
                    pose: pose(px + c.dx as f64 * res, py + c.dy as f64 * res, theta),
                    score: c.fit as f64,
                }
            })
            .collect()
    }
}

/// The rotation that moves a point `reach` metres out by one cell of `res` (Hess et al. 2016,
/// eq. 7).
fn one_cell_turn(res: f64, reach: f64) -> f64 {
    (1.0 - res * res / (2.0 * reach * reach)).acos()
}

/// `points` (scan frame) turned by `theta` and moved to (px, py), as cells of `geometry`.
fn cells_at(
    geometry: &GridGeometry,
    points: &[Point2<f64>],
    px: f64,
    py: f64,
    theta: f64,
) -> Cells {
    let (s, c) = theta.sin_cos();
    Cells::of_points(points, |p| {
        geometry.to_cell_coords(&Point2::new(px + c * p.x - s * p.y, py + s * p.x + c * p.y))
    })
}

/// Blocks of rotations `step` apart, for roots one level below `depth`: how many rotations a
/// block holds and `spread`, how many cells its middle rotation's points lie at most from the
/// others' (a step moves the farthest point, `reach` metres out, by its chord). A block's bound
/// is read at `depth` over its translation block widened by `spread` on each side, which holds
/// while `spread` ≤ 2^(depth − 2). `None` when blocks of fewer than five rotations would result:
/// roots one level down are four times as many per rotation, which those would not pay for.
fn rotation_blocks(res: f64, reach: f64, step: f64, depth: usize) -> Option<(usize, i32)> {
    let cells_per_step = 2.0 * reach * (0.5 * step).sin() / res;
    if depth < 2 || cells_per_step <= 0.0 {
        return None;
    }
    // With a margin for rounding, on both sides of the bound.
    let half = (1i32 << (depth - 2)) as f64;
    let half_width = ((half - 1e-6) / (cells_per_step * (1.0 + 1e-9))).floor() as usize;
    let spread = (half_width as f64 * cells_per_step * (1.0 + 1e-9) + 1e-9).ceil() as i32;
    (half_width >= 2).then_some((2 * half_width + 1, spread))
}

/// An upper bound, over every rotation of a block from [`rotation_blocks`] and every
/// translation of the block of 2^k cells at (dx, dy), of the sum of the field at the points:
/// the `middle` rotation's points read one level up, over the block widened by `spread`.
fn block_fit_sum(
    field: &LikelihoodField,
    middle: &Cells,
    spread: i32,
    k: usize,
    dx: i32,
    dy: i32,
) -> f32 {
    field.bound_sum(k + 1, middle, dx - spread, dy - spread)
}

/// Whether no leaf of `node`'s block (`span` cells past its corner on each axis) can change the
/// kept leaves: every leaf of it lies within `separation` of a kept one, and every kept leaf
/// within `separation` of any part of it scores at least the node's bound. Each such leaf would
/// be compared with the first kept leaf near it and lose, so the block is skipped unvisited, with
/// the same result. Around a strong maximum most of the search's nodes are such blocks: they
/// bound high, yet can only lose to the maximum they surround.
fn suppressed(kept: &[Candidate], node: &Candidate, span: i32, separation: i32) -> bool {
    let (x0, x1, y0, y1) = (node.dx, node.dx + span, node.dy, node.dy + span);
    let covers = |o: &Candidate| {
        o.dx - separation <= x0
            && x1 <= o.dx + separation
            && o.dy - separation <= y0
            && y1 <= o.dy + separation
    };
    let touches = |o: &Candidate| {
        o.dx - separation <= x1
            && x0 <= o.dx + separation
            && o.dy - separation <= y1
            && y0 <= o.dy + separation
    };
    kept.iter().any(covers)
        && kept
            .iter()
            .filter(|o| touches(o))
            .all(|o| o.score >= node.score)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{CellState, OccupancyGrid};
    use crate::pose::angle_distance;
    use rand::{RngExt, SeedableRng};

    const LOOSE: MotionPrior = MotionPrior {
        sigma_m: 1.0,
        sigma_rad: 1.0,
    };

    /// A room with a few boxes, its occupied cells, and the scan points seen from `at`.
    fn room() -> OccupancyGrid {
        let geo = GridGeometry::new(0.05, pose(-5.0, -5.0, 0.0), 200, 200).unwrap();
        let mut states = vec![CellState::Free; geo.len()];
        let mut wall = |c: usize, r: usize| states[geo.index(c, r)] = CellState::Occupied;
        for i in 20..180 {
            wall(i, 20);
            wall(i, 179);
            wall(20, i);
            wall(179, i);
        }
        for i in 60..90 {
            wall(i, 120);
            wall(130, i);
        }
        for i in 0..25 {
            wall(100 + i, 40 + i);
        }
        OccupancyGrid::from_states(geo, &states)
    }

    /// A pose well inside [`room`], at any heading.
    fn room_pose(rng: &mut rand_chacha::ChaCha8Rng) -> Pose2 {
        pose(
            rng.random_range(-1.5..1.5),
            rng.random_range(-1.5..1.5),
            rng.random_range(-3.0..3.0),
        )
    }

    fn points_seen(map: &OccupancyGrid, at: &Pose2) -> Vec<Point2<f64>> {
        let geo = map.geometry();
        (0..map.geometry().len())
            .filter(|i| map.state(*i) == CellState::Occupied)
            .map(|i| {
                let (c, r) = geo.col_row(i);
                at.inverse_transform_point(&geo.cell_center(c, r))
            })
            .step_by(3)
            .collect()
    }

    #[test]
    fn finds_the_true_pose_from_offset_priors() {
        let map = room();
        let field = LikelihoodField::of_map(&map, 1.0, 4);
        let matcher = CorrelativeMatcher::new(CorrelativeOptions::default());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(42);
        for _ in 0..20 {
            let truth = pose(
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
                rng.random_range(-3.0..3.0),
            );
            let (x, y, th) = xy_theta(&truth);
            let prior = pose(
                x + rng.random_range(-0.25..0.25),
                y + rng.random_range(-0.25..0.25),
                th + rng.random_range(-0.2..0.2),
            );
            let points = points_seen(&map, &truth);
            let m = matcher
                .best_match(&field, &points, &prior, &LOOSE)
                .expect("a match");
            let (mx, my, mth) = xy_theta(&m.pose);
            assert!((mx - x).hypot(my - y) < 0.05, "{:?} vs {:?}", m.pose, truth);
            assert!(angle_distance(mth, th) < 0.02);
            assert!(m.score > 0.8);
        }
    }

    #[test]
    fn branch_and_bound_equals_exhaustive_search() {
        let map = room();
        let field = LikelihoodField::of_map(&map, 1.0, 3);
        let flat = LikelihoodField::of_map(&map, 1.0, 0);
        let options = CorrelativeOptions {
            linear_window: 0.2,
            angular_window: 0.05,
            min_score: 0.0,
            min_angular_step: 0.0,
        };
        let matcher = CorrelativeMatcher::new(options);
        let truth = pose(0.3, -0.2, 0.4);
        let points = points_seen(&map, &truth);
        let prior = pose(0.38, -0.13, 0.43);
        let fast = matcher.best_match(&field, &points, &prior, &LOOSE).unwrap();
        let slow = matcher.best_match(&flat, &points, &prior, &LOOSE).unwrap();
        assert!((fast.score - slow.score).abs() < 1e-6);
    }

    #[test]
    fn refuses_when_nothing_fits() {
        let map = room();
        let field = LikelihoodField::of_map(&map, 1.0, 4);
        let matcher = CorrelativeMatcher::new(CorrelativeOptions::default());
        // Points on a circle far from any wall.
        let points: Vec<Point2<f64>> = (0..100)
            .map(|i| {
                let a = i as f64 * 0.0628;
                Point2::new(0.3 * a.cos(), 0.3 * a.sin())
            })
            .collect();
        assert!(
            matcher
                .best_match(&field, &points, &pose(0.0, 0.0, 0.0), &LOOSE)
                .is_none()
        );
    }

    #[test]
    fn skipping_the_blocks_a_kept_maximum_suppresses_changes_no_kept_match() {
        let map = room();
        let mut field = LikelihoodField::of_map(&map, 1.0, 5);
        field.freeze();
        let matcher = CorrelativeMatcher::new(CorrelativeOptions {
            linear_window: 1.2,
            angular_window: 0.1,
            min_score: 0.0,
            min_angular_step: 0.0,
        });
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(23);
        for case in 0..12 {
            let truth = room_pose(&mut rng);
            let points = points_seen(&map, &truth);
            let prior = truth * pose(rng.random_range(-0.5..0.5), 0.3, 0.05);
            let (keep, separation) = ([1, 4, 12][case % 3], [2, 5, 8][case % 3]);
            let run = |skip_suppressed| {
                let search = Search {
                    keep,
                    separation,
                    skip_suppressed,
                    block_rotations: true,
                };
                matcher.search(&field, &points, &prior, &LOOSE, search)
            };
            let (fast, full) = (run(true), run(false));
            assert_eq!(
                full.len(),
                keep,
                "case {case}: the window holds that many maxima"
            );
            assert_eq!(fast, full, "case {case}");
        }
    }

    /// The room's field frozen (exact window maxima) and as a block pyramid: the search bounds
    /// with either.
    fn room_fields(map: &OccupancyGrid) -> (LikelihoodField, LikelihoodField) {
        let mut frozen = LikelihoodField::of_map(map, 1.5, 4);
        frozen.freeze();
        (frozen, LikelihoodField::of_map(map, 1.5, 4))
    }

    /// What a search maximises at a match: its fit times the motion prior's factor there.
    fn weighted(m: &Match, prior: &Pose2, uncertainty: &MotionPrior) -> f64 {
        let turn = (prior.rotation.inverse() * m.pose.rotation).angle() / uncertainty.sigma_rad;
        let shift =
            (m.pose.translation.vector - prior.translation.vector).norm() / uncertainty.sigma_m;
        m.score * (-0.5 * (turn * turn + shift * shift)).exp()
    }

    #[test]
    fn rotations_branched_in_blocks_find_as_good_a_match_as_each_rotation_bounded_alone() {
        let map = room();
        let (frozen, pyramid) = room_fields(&map);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(31);
        for case in 0..24 {
            let truth = room_pose(&mut rng);
            let points = points_seen(&map, &truth);
            // Priors up to a half turn off, searched over windows of 20° to the whole circle.
            let prior = truth
                * pose(
                    rng.random_range(-0.4..0.4),
                    rng.random_range(-0.4..0.4),
                    rng.random_range(-3.0..3.0),
                );
            let matcher = CorrelativeMatcher::new(CorrelativeOptions {
                linear_window: rng.random_range(0.3..1.0),
                angular_window: rng.random_range(0.35..std::f64::consts::PI),
                min_score: 0.0,
                min_angular_step: 0.0,
            });
            let uncertainty = MotionPrior {
                sigma_m: rng.random_range(0.1..2.0),
                sigma_rad: rng.random_range(0.1..2.0),
            };
            let field = if case % 2 == 0 { &frozen } else { &pyramid };
            let run = |block_rotations| {
                let search = Search {
                    keep: 1,
                    separation: 0,
                    skip_suppressed: true,
                    block_rotations,
                };
                matcher.search(field, &points, &prior, &uncertainty, search)[0]
            };
            let (blocked, alone) = (run(true), run(false));
            let (b, a) = (
                weighted(&blocked, &prior, &uncertainty),
                weighted(&alone, &prior, &uncertainty),
            );
            assert!(
                (b - a).abs() <= 1e-5 * a.max(1e-3),
                "case {case}: {b} against {a}"
            );
        }
    }

    #[test]
    fn a_block_of_rotations_bounds_each_of_its_rotations_at_each_of_its_translations() {
        let map = room();
        let (frozen, pyramid) = room_fields(&map);
        let geometry = *map.geometry();
        let res = geometry.resolution();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(47);
        for case in 0..200 {
            let at = room_pose(&mut rng);
            // One or two wall points, so that the bound is a window's maximum and not a sum
            // that many points make loose.
            let seen = points_seen(&map, &at);
            let points: Vec<Point2<f64>> = (0..rng.random_range(1..3))
                .map(|_| seen[rng.random_range(0..seen.len())])
                .collect();
            let reach = points.iter().map(|p| p.coords.norm()).fold(res, f64::max);
            // The search's own lattice: the turn that moves the farthest point by a cell.
            let step = one_cell_turn(res, reach);
            let (block, spread) = rotation_blocks(res, reach, step, 4).expect("blocks");
            let (px, py, pth) = xy_theta(&at);
            let first = rng.random_range(-40.0..40.0);
            let scans: Vec<Cells> = (0..block)
                .map(|j| cells_at(&geometry, &points, px, py, pth + (first + j as f64) * step))
                .collect();
            let field = if case % 2 == 0 { &frozen } else { &pyramid };
            let (dx, dy) = (rng.random_range(-12..4), rng.random_range(-12..4));
            let bound = block_fit_sum(field, &scans[scans.len() / 2], spread, 3, dx, dy);
            for scan in &scans {
                for x in dx..dx + 8 {
                    for y in dy..dy + 8 {
                        let fit = field.bound_sum(0, scan, x, y);
                        assert!(fit <= bound + 1e-3, "case {case}: {fit} above {bound}");
                    }
                }
            }
        }
    }
}
