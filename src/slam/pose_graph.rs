//! A pose graph over SE(2) and its optimiser: Levenberg–Marquardt on the constraints' whitened
//! errors (Kümmerle et al., "g2o", ICRA 2011, for the error and its Jacobians), the normal
//! equations factored by faer's sparse Cholesky with its approximate-minimum-degree ordering.
//! Loop closures carry a Huber loss (iteratively reweighted), so one wrong closure pulls with a
//! bounded force instead of a quadratic one; closures the optimum still leaves far from satisfied
//! are reported so the caller can drop them.
//!
//! faer over nalgebra-sparse: on pose chains with closures like a building's (0.5 m steps, closures
//! between poses within 1 m), factoring and solving took 2.3 ms against 14 ms at 1000 nodes and
//! 23 ms against 9.5 s at 4000: without a fill-reducing ordering the closures fill the factor.

use crate::pose::{Pose2, normalize_angle, pose, xy_theta};
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMat, Triplet};
use nalgebra::{Matrix3, Vector3};
use std::collections::BTreeMap;

/// A measured relative pose between two nodes: where `to` lies in the frame of `from`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Constraint {
    /// The node the measurement is expressed in.
    pub from: usize,
    /// The node measured.
    pub to: usize,
    /// Pose of `to` in the frame of `from`.
    pub measurement: Pose2,
    /// Information matrix (inverse covariance) of the error (x, y, θ), in the frame of `from`.
    pub information: Matrix3<f64>,
    /// Under the robust (Huber) loss: loop closures, which may be wrong.
    pub robust: bool,
}

impl Constraint {
    /// A constraint with independent errors of standard deviations `sigma_m` (each axis) and
    /// `sigma_rad`.
    pub fn with_sigmas(
        from: usize,
        to: usize,
        measurement: Pose2,
        sigma_m: f64,
        sigma_rad: f64,
        robust: bool,
    ) -> Self {
        let (it, ir) = (1.0 / (sigma_m * sigma_m), 1.0 / (sigma_rad * sigma_rad));
        Self {
            from,
            to,
            measurement,
            information: Matrix3::from_diagonal(&Vector3::new(it, it, ir)),
            robust,
        }
    }
}

/// How the optimiser runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OptimizerOptions {
    /// Iterations at most. Default 30.
    pub iterations: usize,
    /// Stop when an iteration lowers the cost by less than this share of it. Default 1e-6.
    pub relative_tolerance: f64,
    /// The Huber loss's knee, in standard deviations (Mahalanobis distance): beyond it a robust
    /// constraint's pull stays constant. Default 2.
    pub huber_knee: f64,
}

impl Default for OptimizerOptions {
    fn default() -> Self {
        Self {
            iterations: 30,
            relative_tolerance: 1e-6,
            huber_knee: 2.0,
        }
    }
}

/// What an optimisation did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OptimizeSummary {
    /// Iterations run.
    pub iterations: usize,
    /// Robust cost before.
    pub initial_cost: f64,
    /// Robust cost after.
    pub final_cost: f64,
}

/// Nodes (poses) and the constraints between them. Node 0 is held fixed: it is the map frame.
#[derive(Debug, Clone, Default)]
pub struct PoseGraph {
    poses: Vec<Vector3<f64>>,
    constraints: Vec<Constraint>,
}

/// The error of `c` at poses `a` (from) and `b` (to), and its Jacobians with respect to them.
fn linearise(
    c: &Constraint,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
) -> (Vector3<f64>, Matrix3<f64>, Matrix3<f64>) {
    let (zx, zy, zt) = xy_theta(&c.measurement);
    let (dx, dy) = (b.x - a.x, b.y - a.y);
    let (s, co) = a.z.sin_cos();
    let error = Vector3::new(
        co * dx + s * dy - zx,
        -s * dx + co * dy - zy,
        normalize_angle(b.z - a.z - zt),
    );
    #[rustfmt::skip]
    let ja = Matrix3::new(
        -co, -s, -s * dx + co * dy,
        s, -co, -co * dx - s * dy,
        0.0, 0.0, -1.0,
    );
    #[rustfmt::skip]
    let jb = Matrix3::new(
        co, s, 0.0,
        -s, co, 0.0,
        0.0, 0.0, 1.0,
    );
    (error, ja, jb)
}

impl PoseGraph {
    /// An empty graph.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a node at `initial` and returns its index.
    pub fn add_node(&mut self, initial: &Pose2) -> usize {
        let (x, y, t) = xy_theta(initial);
        self.poses.push(Vector3::new(x, y, t));
        self.poses.len() - 1
    }

    /// Adds a constraint between existing nodes.
    pub fn add_constraint(&mut self, constraint: Constraint) {
        assert!(
            constraint.from < self.poses.len() && constraint.to < self.poses.len(),
            "a constraint joins existing nodes"
        );
        self.constraints.push(constraint);
    }

    /// Removes the constraints for which `drop` holds.
    pub fn remove_constraints(&mut self, mut drop: impl FnMut(&Constraint) -> bool) {
        self.constraints.retain(|c| !drop(c));
    }

    /// Nodes.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// Whether there is no node.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// The current estimate of node `i`.
    pub fn pose(&self, i: usize) -> Pose2 {
        let p = &self.poses[i];
        pose(p.x, p.y, p.z)
    }

    /// The constraints.
    pub fn constraints(&self) -> &[Constraint] {
        &self.constraints
    }

    /// How far `c` is from satisfied at the current estimate, in standard deviations.
    pub fn mahalanobis(&self, c: &Constraint) -> f64 {
        let (e, _, _) = linearise(c, &self.poses[c.from], &self.poses[c.to]);
        (e.transpose() * c.information * e)[(0, 0)].max(0.0).sqrt()
    }

    fn cost(&self, poses: &[Vector3<f64>], knee: f64) -> f64 {
        self.constraints
            .iter()
            .map(|c| {
                let (e, _, _) = linearise(c, &poses[c.from], &poses[c.to]);
                let s2 = (e.transpose() * c.information * e)[(0, 0)].max(0.0);
                huber(s2, knee, c.robust)
            })
            .sum()
    }

    /// Minimises the constraints' robust cost over every node but node 0.
    pub fn optimize(&mut self, options: &OptimizerOptions) -> OptimizeSummary {
        let knee = options.huber_knee;
        let initial_cost = self.cost(&self.poses, knee);
        let mut summary = OptimizeSummary {
            iterations: 0,
            initial_cost,
            final_cost: initial_cost,
        };
        let free = self.poses.len().saturating_sub(1);
        if free == 0 || self.constraints.is_empty() {
            return summary;
        }
        let mut cost = initial_cost;
        let mut lambda = 1e-4;
        // The system's pattern is the constraints', the same at every iteration: its ordering
        // and symbolic factorisation are computed once.
        let mut pattern = None;
        for _ in 0..options.iterations {
            summary.iterations += 1;
            let (diagonal, off, gradient) = self.normal_equations(knee);
            let mut improved = false;
            // Levenberg–Marquardt: damp until a step lowers the cost (a few tries at most).
            for _ in 0..8 {
                let Some(step) = solve(&diagonal, &off, &gradient, lambda, &mut pattern) else {
                    lambda *= 10.0;
                    continue;
                };
                let mut trial = self.poses.clone();
                for (i, p) in trial.iter_mut().enumerate().skip(1) {
                    let d = step.fixed_rows::<3>(3 * (i - 1));
                    *p -= d;
                    p.z = normalize_angle(p.z);
                }
                let trial_cost = self.cost(&trial, knee);
                if trial_cost <= cost {
                    self.poses = trial;
                    let gain = cost - trial_cost;
                    cost = trial_cost;
                    lambda = (lambda / 10.0).max(1e-9);
                    improved = gain > options.relative_tolerance * cost.max(1e-12);
                    break;
                }
                lambda *= 10.0;
            }
            if !improved {
                break;
            }
        }
        summary.final_cost = cost;
        summary
    }

    /// Optimises, then drops the robust constraint the optimum leaves farthest from satisfied if it
    /// is more than `reject_sigmas` off, and optimises again, until none is: a closure that
    /// contradicts the rest is removed, not applied. Returns the last summary and what was dropped.
    pub fn optimize_rejecting(
        &mut self,
        options: &OptimizerOptions,
        reject_sigmas: f64,
    ) -> (OptimizeSummary, Vec<Constraint>) {
        let mut rejected = Vec::new();
        let mut summary = self.optimize(options);
        let initial_cost = summary.initial_cost;
        loop {
            let worst = self
                .constraints
                .iter()
                .enumerate()
                .filter(|(_, c)| c.robust)
                .map(|(i, c)| (i, self.mahalanobis(c)))
                .filter(|&(_, s)| s > reject_sigmas)
                .max_by(|a, b| a.1.total_cmp(&b.1));
            let Some((index, _)) = worst else {
                break;
            };
            rejected.push(self.constraints.remove(index));
            let again = self.optimize(options);
            summary.iterations += again.iterations;
            summary.final_cost = again.final_cost;
        }
        summary.initial_cost = initial_cost;
        (summary, rejected)
    }

    /// The Gauss–Newton normal equations over nodes 1…n − 1: the diagonal 3 × 3 blocks, the
    /// off-diagonal ones (lower node first), and the gradient.
    #[allow(clippy::type_complexity)]
    fn normal_equations(
        &self,
        knee: f64,
    ) -> (
        Vec<Matrix3<f64>>,
        BTreeMap<(usize, usize), Matrix3<f64>>,
        Vec<Vector3<f64>>,
    ) {
        let free = self.poses.len() - 1;
        let mut diagonal = vec![Matrix3::zeros(); free];
        let mut gradient = vec![Vector3::zeros(); free];
        let mut off: BTreeMap<(usize, usize), Matrix3<f64>> = BTreeMap::new();
        for c in &self.constraints {
            let (e, ja, jb) = linearise(c, &self.poses[c.from], &self.poses[c.to]);
            let s2 = (e.transpose() * c.information * e)[(0, 0)].max(0.0);
            let weight = if c.robust && s2 > knee * knee {
                knee / s2.sqrt()
            } else {
                1.0
            };
            let omega = c.information * weight;
            // Node 0 is fixed: its variables are not in the system.
            let slot = |node: usize| node.checked_sub(1);
            let (sa, sb) = (slot(c.from), slot(c.to));
            if let Some(a) = sa {
                diagonal[a] += ja.transpose() * omega * ja;
                gradient[a] += ja.transpose() * omega * e;
            }
            if let Some(b) = sb {
                diagonal[b] += jb.transpose() * omega * jb;
                gradient[b] += jb.transpose() * omega * e;
            }
            if let (Some(a), Some(b)) = (sa, sb)
                && a != b
            {
                let (lo, hi, block) = if a < b {
                    (a, b, ja.transpose() * omega * jb)
                } else {
                    (b, a, jb.transpose() * omega * ja)
                };
                *off.entry((lo, hi)).or_insert_with(Matrix3::zeros) += block;
            }
        }
        (diagonal, off, gradient)
    }
}

/// Huber's cost of a squared Mahalanobis distance (the plain square for non-robust constraints).
fn huber(s2: f64, knee: f64, robust: bool) -> f64 {
    if !robust || s2 <= knee * knee {
        0.5 * s2
    } else {
        knee * (s2.sqrt() - 0.5 * knee)
    }
}

/// Solves (H + λ·(diag H + ε)) δ = g by sparse Cholesky; `None` when the factorisation fails.
/// `pattern` is the symbolic factorisation of the system's pattern, made on the first call.
fn solve(
    diagonal: &[Matrix3<f64>],
    off: &BTreeMap<(usize, usize), Matrix3<f64>>,
    gradient: &[Vector3<f64>],
    lambda: f64,
    pattern: &mut Option<SymbolicLlt<usize>>,
) -> Option<nalgebra::DVector<f64>> {
    let n = 3 * diagonal.len();
    let mut triplets = Vec::with_capacity(6 * diagonal.len() + 9 * off.len());
    for (i, block) in diagonal.iter().enumerate() {
        for r in 0..3 {
            for c in 0..=r {
                let mut v = block[(r, c)];
                if r == c {
                    // The small floor keeps a node that nothing constrains in a direction solvable.
                    v += lambda * v + 1e-9;
                }
                triplets.push(Triplet::new(3 * i + r, 3 * i + c, v));
            }
        }
    }
    for (&(lo, hi), block) in off {
        // The lower triangle holds row hi, column lo: the transpose of the (lo, hi) block.
        for r in 0..3 {
            for c in 0..3 {
                triplets.push(Triplet::new(3 * hi + r, 3 * lo + c, block[(c, r)]));
            }
        }
    }
    let matrix = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &triplets).ok()?;
    let symbolic = match pattern {
        Some(symbolic) => symbolic.clone(),
        None => pattern
            .insert(SymbolicLlt::try_new(matrix.symbolic(), faer::Side::Lower).ok()?)
            .clone(),
    };
    let llt = Llt::try_new_with_symbolic(symbolic, matrix.as_ref(), faer::Side::Lower).ok()?;
    let mut rhs = faer::Mat::<f64>::from_fn(n, 1, |i, _| gradient[i / 3][i % 3]);
    faer::linalg::solvers::SolveCore::solve_in_place_with_conj(&llt, faer::Conj::No, rhs.as_mut());
    let step = nalgebra::DVector::from_fn(n, |i, _| rhs[(i, 0)]);
    step.iter().all(|v| v.is_finite()).then_some(step)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::angle_distance;
    use rand::{RngExt, SeedableRng};

    /// A square loop of `n` poses a side, 0.5 m apart.
    fn square(n: usize) -> Vec<Pose2> {
        let mut poses = vec![Pose2::identity()];
        let step = pose(0.5, 0.0, 0.0);
        let turn = pose(0.5, 0.0, std::f64::consts::FRAC_PI_2);
        for k in 1..4 * n {
            let last = *poses.last().unwrap();
            poses.push(last * if k % n == 0 { turn } else { step });
        }
        poses
    }

    fn worst_error(graph: &PoseGraph, truth: &[Pose2]) -> (f64, f64) {
        truth.iter().enumerate().fold((0.0, 0.0), |(m, a), (i, t)| {
            let p = graph.pose(i);
            (
                f64::max(m, (p.translation.vector - t.translation.vector).norm()),
                f64::max(a, angle_distance(p.rotation.angle(), t.rotation.angle())),
            )
        })
    }

    /// The square's odometry with drift, its true relative poses as chain constraints measured with
    /// noise, and closures from each pose of the last side to the first side's matching pose.
    fn drifted_loop(seed: u64) -> (PoseGraph, Vec<Pose2>) {
        let truth = square(20);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut graph = PoseGraph::new();
        let mut estimate = truth[0];
        graph.add_node(&estimate);
        for k in 1..truth.len() {
            let rel = truth[k - 1].inverse() * truth[k];
            let (x, y, t) = xy_theta(&rel);
            let noisy = pose(
                x + rng.random_range(-0.01..0.01),
                y + rng.random_range(-0.01..0.01),
                t + 0.004 + rng.random_range(-0.002..0.002),
            );
            estimate *= noisy;
            graph.add_node(&estimate);
            graph.add_constraint(Constraint::with_sigmas(k - 1, k, noisy, 0.02, 0.01, false));
        }
        for k in 0..5 {
            let (a, closing) = (k, truth.len() - 1 - k);
            let rel = truth[a].inverse() * truth[closing];
            graph.add_constraint(Constraint::with_sigmas(a, closing, rel, 0.02, 0.01, true));
        }
        (graph, truth)
    }

    #[test]
    fn recovers_a_drifted_loop_on_many_seeds() {
        for seed in 0..8 {
            let (mut graph, truth) = drifted_loop(seed);
            let (before, _) = worst_error(&graph, &truth);
            let summary = graph.optimize(&OptimizerOptions::default());
            let (after, angle) = worst_error(&graph, &truth);
            assert!(before > 0.8, "seed {seed}: the drift is {before} m");
            assert!(
                after < 0.2 && angle < 0.02,
                "seed {seed}: {before} m → {after} m, {angle} rad"
            );
            assert!(summary.final_cost < summary.initial_cost);
        }
    }

    #[test]
    fn a_wrong_closure_pulls_little_and_stands_out() {
        for seed in 0..8 {
            let (mut graph, truth) = drifted_loop(seed);
            // The first pose "seen" 3 m and 20° from where it is, from the middle of side three.
            let wrong = Constraint::with_sigmas(0, 50, pose(3.0, 14.0, 0.3), 0.02, 0.01, true);
            graph.add_constraint(wrong);
            let mut plain = graph.clone();
            plain.optimize(&OptimizerOptions::default());
            // The Huber loss bounds the pull: the loop is bent, not folded onto the wrong pose.
            let (bent, _) = worst_error(&plain, &truth);
            assert!(bent < 2.0, "seed {seed}: {bent} m");
            assert!(plain.mahalanobis(&wrong) > 20.0, "seed {seed}");
            let (_, rejected) = graph.optimize_rejecting(&OptimizerOptions::default(), 10.0);
            assert_eq!(rejected, vec![wrong], "seed {seed}");
            let (after, _) = worst_error(&graph, &truth);
            assert!(after < 0.2, "seed {seed}: {after} m after the rejection");
        }
    }

    #[test]
    fn a_graph_that_never_moves_or_has_one_node_is_left_as_it_is() {
        let mut graph = PoseGraph::new();
        graph.add_node(&Pose2::identity());
        assert_eq!(graph.optimize(&OptimizerOptions::default()).iterations, 0);
        for k in 1..20 {
            graph.add_node(&Pose2::identity());
            graph.add_constraint(Constraint::with_sigmas(
                k - 1,
                k,
                Pose2::identity(),
                0.02,
                0.01,
                false,
            ));
        }
        graph.optimize(&OptimizerOptions::default());
        for k in 0..20 {
            let (x, y, t) = xy_theta(&graph.pose(k));
            assert!(x.abs() + y.abs() + t.abs() < 1e-9);
        }
    }
}
