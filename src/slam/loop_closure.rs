//! The SLAM back end: every scan a node of a pose graph, consecutive scans joined by what the
//! front end matched, the scans grouped into submaps (a few metres of travel each, frozen when
//! finished), and loop closures searched for each new scan against the finished submaps that are
//! near in the graph's estimate but far along the trajectory (Hess et al., "Real-time loop closure
//! in 2D LIDAR SLAM", ICRA 2016): a branch-and-bound correlative search over a wide window, a
//! Gauss–Newton refinement, a score bar. A closure's information is the match's own curvature, so
//! along a corridor, where the scan cannot say where it is, the closure says little. When a closure
//! asks for a correction, the graph is optimised and closures that contradict the rest are dropped.

use super::correlative::{CorrelativeMatcher, CorrelativeOptions, MotionPrior};
use super::field::LikelihoodField;
use super::gauss_newton::{GaussNewtonOptions, GaussNewtonRefiner, match_information};
use super::insert::{Beam, InsertOptions, ScanInserter};
use super::pose_graph::{Constraint, OptimizerOptions, PoseGraph};
use crate::grid::{GridGeometry, OccupancyGrid};
use crate::pose::{Pose2, pose, position};
use nalgebra::Point2;
use std::time::Instant;

/// What the back end is told.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopClosureOptions {
    /// A submap holds this much travel (m; a radian turned counts as `turn_weight` metres).
    /// Default 6 m.
    pub submap_travel_m: f64,
    /// Metres one radian of turning counts for in travel. Default 0.5.
    pub turn_weight: f64,
    /// The front end matches against the scans of the last one to two of these lengths of travel
    /// (m; `f64::INFINITY`: against the whole map, as without a back end). Default 6 m.
    pub local_map_travel_m: f64,
    /// Search for closures each time the robot has travelled this far (m). Default 0.5 m.
    pub search_every_m: f64,
    /// Only submaps that ended at least this much travel ago are searched (m): a closure joins
    /// places far apart along the trajectory. Default 8 m.
    pub min_loop_travel_m: f64,
    /// Only submaps whose centre lies within this distance of the scan's estimate are searched (m).
    /// Default 8 m.
    pub search_radius_m: f64,
    /// Submaps searched per scan at most (the nearest). Default 2.
    pub max_candidates: usize,
    /// Half-width of the closure search's translation window (m). Default 2 m.
    pub linear_window: f64,
    /// Half-width of its rotation window (rad). Default 15°.
    pub angular_window: f64,
    /// A closure needs at least this mean field value after refinement. Default 0.6.
    pub min_score: f64,
    /// Returns used by the search: the nearest this many metres. Default 15 m (8 m halves the
    /// search's rotations, as its angular step is what moves the farthest point by a cell, but
    /// lost Intel on one seed of three).
    pub search_range_m: f64,
    /// Points the search uses at most. Default 120.
    pub search_points: usize,
    /// How far the front end's placement of a scan relative to the one before may be off: its
    /// error grows with the step, as odometry's does.
    pub sequential: StepUncertainty,
    /// σ of a closure along its best-determined direction (m). Default 0.05 m.
    pub closure_sigma_m: f64,
    /// A new closure farther than this from satisfied (σ) makes the graph optimise now; closer
    /// ones wait for the next. Default 3.
    pub optimize_sigmas: f64,
    /// Optimise at least once per this many new closures. Default 20.
    pub optimize_every_closures: usize,
    /// After an optimisation, closures still farther than this from satisfied (σ) are dropped.
    /// Default 6.
    pub reject_sigmas: f64,
    /// A closure farther than this from the graph's estimate (σ) enters the graph only once a
    /// closure to another submap agrees with it ([`Agreement`]). Default ∞: every closure enters
    /// (on the logs, whose front end does drift, the corrections a return asks for come as runs of
    /// closures to one submap, and waiting for a second submap left Acapulco's loops open: seed 5
    /// at a quarter of the noise held 32 closures, confirmed 4, and ended 0.60 m off after the
    /// rigid fit instead of 0.16). [`Self::for_simulator`] sets 6.
    pub confirm_sigmas: f64,
    /// How closures waiting for another's agreement are compared, and how long they wait.
    pub agreement: Agreement,
    /// How much the front end's motion prior counts while this back end runs, in place of
    /// [`OdometryUncertainty::weight`](super::grid_slam::OdometryUncertainty::weight); `None`
    /// keeps that. Its local maps hold the last few metres' walls only, so a weaker prior cannot
    /// let a scan snap onto walls drawn before the drift, and along a corridor, where the prior
    /// decides what the walls leave open, the few features a scan sees then outvote odometry that
    /// errs by decimetres a step. Default 0.05 (half the front end's own): on the shared logs at
    /// the default noise, seeds 3–20 (126 runs), 72 runs end within 0.5 m instead of 59, the
    /// mean ATE after the rigid fit is 0.26 m instead of 0.32 and the RPE over 1 m 0.054 m instead
    /// of 0.062; at a quarter of the noise (seeds 3–14, 84 runs) about as before (60 runs within
    /// 0.5 m instead of 62, the mean after the rigid fit 0.168 m instead of 0.175). The front end
    /// alone, matching the whole map, keeps its own: on the real-map benchmark's pieces, mapped so
    /// at a quarter of the noise (seeds 1–8), 0.05 left 10 more of them broken.
    /// [`Self::for_simulator`]: `None`.
    pub front_end_prior_weight: Option<f64>,
    /// The optimiser.
    pub optimizer: OptimizerOptions,
}

impl Default for LoopClosureOptions {
    fn default() -> Self {
        Self {
            submap_travel_m: 6.0,
            turn_weight: 0.5,
            local_map_travel_m: 6.0,
            search_every_m: 0.5,
            min_loop_travel_m: 8.0,
            search_radius_m: 8.0,
            max_candidates: 2,
            linear_window: 2.0,
            angular_window: 15f64.to_radians(),
            min_score: 0.6,
            search_range_m: 15.0,
            search_points: 120,
            sequential: StepUncertainty::default(),
            closure_sigma_m: 0.05,
            optimize_sigmas: 3.0,
            optimize_every_closures: 20,
            reject_sigmas: 6.0,
            confirm_sigmas: f64::INFINITY,
            agreement: Agreement::default(),
            front_end_prior_weight: Some(0.05),
            optimizer: OptimizerOptions::default(),
        }
    }
}

impl LoopClosureOptions {
    /// The simulator's robots' back end: a closure far from the estimate waits for another
    /// submap's to agree. Their front end matches every 3 cm of travel and holds its chain far
    /// better than the steps' σ say (the σ of a still step, counted at 10 Hz, adds up to decimetres
    /// over a room), so a closure that asks for much is more likely an alias than drift, and a graph
    /// yields to one closure over so long a chain: on classroom-two robot_0's closure 0.56 m off (a
    /// desk's alias, 10.7 σ from the estimate) bent the graph from 0.020 to 0.150 m of ATE, and the
    /// right closures that followed were then refused.
    pub fn for_simulator() -> Self {
        Self {
            confirm_sigmas: 6.0,
            front_end_prior_weight: None,
            ..Self::default()
        }
    }
}

/// When two closures to different submaps agree: each places its scan in the graph's frame through
/// its submap's anchor, and carried along the trajectory from one scan to the other (a few metres,
/// where the chain is accurate) the two placements differ by at most these. An alias repeats with
/// its submap (one submap's desks aliased 0.56 m and 2 m, four and seven times in a row), so
/// closures to the same submap never confirm each other.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Agreement {
    /// Translation (m). Default 0.25 m.
    pub within_m: f64,
    /// Rotation (rad). Default 2°.
    pub within_rad: f64,
    /// A waiting closure is dropped after this much travel (m) unconfirmed. Default 12 m, two
    /// submaps.
    pub wait_m: f64,
}

impl Default for Agreement {
    fn default() -> Self {
        Self {
            within_m: 0.25,
            within_rad: 2f64.to_radians(),
            wait_m: 12.0,
        }
    }
}

/// The standard deviations of a consecutive match's error, growing with the step it measures.
///
/// Scans come 3 cm apart in the simulator at 10 Hz and 0.5–1 m apart in the corrected CARMEN logs,
/// so a σ per scan is wrong for one or the other: per scan, the 0.02 m and 0.5° that suit the logs'
/// steps let a chain of a thousand simulator scans bend by metres, and a wrong closure then pulls
/// it there (in `simple.world`'s cave, 79 of 473 closures lay 0.3 m or more off the truth, and the
/// trajectory ended 1.5 m off). The defaults give the logs' typical 0.7 m step about the old 0.02 m
/// and 0.5°, and the simulator's 3 cm step 0.003 m and 0.07°, near what its front end achieves (an
/// RPE over 1 m, about 30 scans, of 0.015 m and 0.17°).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepUncertainty {
    /// Translation σ of a step of no motion (m). Default 0.002 m.
    pub still_m: f64,
    /// Translation σ added per metre of the step. Default 0.025.
    pub per_metre_m: f64,
    /// Rotation σ of a step of no motion (rad). Default 0.05°.
    pub still_rad: f64,
    /// Rotation σ added per metre of the step (rad/m). Default 0.5°/m.
    pub per_metre_rad: f64,
    /// Rotation σ added per radian turned. Default 0.01.
    pub per_radian_rad: f64,
}

impl Default for StepUncertainty {
    fn default() -> Self {
        Self {
            still_m: 0.002,
            per_metre_m: 0.025,
            still_rad: 0.05f64.to_radians(),
            per_metre_rad: 0.5f64.to_radians(),
            per_radian_rad: 0.01,
        }
    }
}

impl StepUncertainty {
    /// The σ of translation (m) and rotation (rad) of the step `relative`.
    pub fn sigmas(&self, relative: &Pose2) -> (f64, f64) {
        let metres = relative.translation.vector.norm();
        let turned = relative.rotation.angle().abs();
        (
            self.still_m + self.per_metre_m * metres,
            self.still_rad + self.per_metre_rad * metres + self.per_radian_rad * turned,
        )
    }
}

/// A loop closure kept in the graph: scan `scan` seen in the submap anchored at scan `anchor`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Closure {
    /// The scan that closed the loop.
    pub scan: usize,
    /// The first scan of the submap it matched.
    pub anchor: usize,
    /// The match's score (mean field value).
    pub score: f64,
}

/// What the back end did, for `slam.json`.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct BackEndStats {
    /// Submaps finished.
    pub submaps: usize,
    /// Scan-against-submap searches run.
    pub searches: usize,
    /// Matches that reached the score bar (closures proposed).
    pub closures_found: usize,
    /// Closures in the graph at the end.
    pub closures_accepted: usize,
    /// Closures dropped as contradicting the rest.
    pub closures_rejected: usize,
    /// Closures that asked for a large correction and waited for another submap's to agree.
    pub closures_held: usize,
    /// Of those, the ones that another closure confirmed (both then entered the graph).
    pub closures_confirmed: usize,
    /// Optimisations run.
    pub optimizations: usize,
    /// Seconds spent optimising.
    pub optimizer_seconds: f64,
    /// Seconds spent searching for closures.
    pub search_seconds: f64,
}

/// One scan as the back end keeps it: its beams in its own frame (to rebuild maps) and where it
/// is along the trajectory.
#[derive(Debug, Clone)]
struct ScanRecord {
    beams: Vec<Beam>,
    travel: f64,
}

/// A closure waiting for another submap's closure to agree with it.
#[derive(Debug, Clone)]
struct Held {
    constraint: Constraint,
    closure: Closure,
    travel: f64,
}

#[derive(Debug, Clone)]
struct Submap {
    anchor: usize,
    centre: Point2<f64>,
    end_travel: f64,
    field: LikelihoodField,
}

/// Pyramid levels of a submap's field: the search window is up to 2^6 cells a side per root.
const SUBMAP_FIELD_DEPTH: usize = 6;
/// Cells around a submap's beams.
const SUBMAP_MARGIN_M: f64 = 1.0;
/// Submaps whose fields hold their exact window maxima (the most recently searched): they make the
/// branch and bound ten times faster than the block pyramid's bounds (Intel: 39 s of search to
/// 3.3 s), but cost the field's memory once per level, too much to keep for every submap of a
/// building.
const FROZEN_SUBMAPS: usize = 8;

/// The back end of one robot's SLAM.
#[derive(Debug, Clone)]
pub struct BackEnd {
    options: LoopClosureOptions,
    resolution: f64,
    field_sigma_cells: f64,
    inserter: ScanInserter,
    matcher: CorrelativeMatcher,
    refiner: GaussNewtonRefiner,
    graph: PoseGraph,
    scans: Vec<ScanRecord>,
    submaps: Vec<Submap>,
    open_submap: usize,
    last_search_travel: f64,
    pending: usize,
    closures: Vec<Closure>,
    stats: BackEndStats,
    hits: Vec<usize>,
    /// The submaps whose fields are frozen, least recently searched first.
    frozen: Vec<usize>,
    /// Closures waiting for agreement, oldest first.
    held: Vec<Held>,
}

impl BackEnd {
    /// A back end for maps of `resolution` whose fields use `field_sigma_cells`.
    pub fn new(
        options: LoopClosureOptions,
        resolution: f64,
        field_sigma_cells: f64,
        insert: InsertOptions,
    ) -> Self {
        Self {
            options,
            resolution,
            field_sigma_cells,
            inserter: ScanInserter::new(insert),
            matcher: CorrelativeMatcher::new(CorrelativeOptions {
                linear_window: options.linear_window,
                angular_window: options.angular_window,
                // The bar is applied after refinement; the search only skips hopeless branches.
                min_score: 0.9 * options.min_score,
                min_angular_step: 0.0,
            }),
            refiner: GaussNewtonRefiner::new(GaussNewtonOptions {
                max_shift: 0.2,
                ..GaussNewtonOptions::default()
            }),
            graph: PoseGraph::new(),
            scans: Vec::new(),
            submaps: Vec::new(),
            open_submap: 0,
            last_search_travel: 0.0,
            pending: 0,
            closures: Vec::new(),
            stats: BackEndStats::default(),
            hits: Vec::new(),
            frozen: Vec::new(),
            held: Vec::new(),
        }
    }

    /// The options.
    pub fn options(&self) -> &LoopClosureOptions {
        &self.options
    }

    /// What it did so far.
    pub fn stats(&self) -> BackEndStats {
        BackEndStats {
            closures_accepted: self.closures.len(),
            submaps: self.submaps.len(),
            ..self.stats
        }
    }

    /// The closures in the graph.
    pub fn closures(&self) -> &[Closure] {
        &self.closures
    }

    /// The graph's estimate of scan `i`.
    pub fn pose(&self, i: usize) -> Pose2 {
        self.graph.pose(i)
    }

    /// Scans held.
    pub fn len(&self) -> usize {
        self.scans.len()
    }

    /// Whether no scan is held.
    pub fn is_empty(&self) -> bool {
        self.scans.is_empty()
    }

    /// The beams of scan `i`, in its own frame.
    pub fn beams(&self, i: usize) -> &[Beam] {
        &self.scans[i].beams
    }

    /// Takes a scan the front end placed at `estimate` (its beams in the scan frame, its matching
    /// points), and returns true when an optimisation moved the graph's poses.
    pub fn add_scan(&mut self, estimate: &Pose2, beams: Vec<Beam>, points: &[Point2<f64>]) -> bool {
        let index = self.graph.add_node(estimate);
        let travel = match index.checked_sub(1) {
            None => 0.0,
            Some(prev) => {
                let relative = self.graph.pose(prev).inverse() * estimate;
                let (sigma_m, sigma_rad) = self.options.sequential.sigmas(&relative);
                self.graph.add_constraint(Constraint::with_sigmas(
                    prev, index, relative, sigma_m, sigma_rad, false,
                ));
                self.scans[prev].travel
                    + relative.translation.vector.norm()
                    + self.options.turn_weight * relative.rotation.angle().abs()
            }
        };
        self.scans.push(ScanRecord { beams, travel });
        if travel - self.scans[self.open_submap].travel >= self.options.submap_travel_m {
            self.finish_submap(index);
        }
        if travel - self.last_search_travel < self.options.search_every_m || self.submaps.is_empty()
        {
            return false;
        }
        self.last_search_travel = travel;
        let started = Instant::now();
        let urgent = self.search(index, points);
        self.stats.search_seconds += started.elapsed().as_secs_f64();
        if urgent || self.pending >= self.options.optimize_every_closures {
            self.optimize();
            return true;
        }
        false
    }

    /// Optimises the graph (dropping contradicting closures).
    pub fn optimize(&mut self) {
        let started = Instant::now();
        let (_, rejected) = self
            .graph
            .optimize_rejecting(&self.options.optimizer, self.options.reject_sigmas);
        for c in &rejected {
            self.closures
                .retain(|k| !(k.scan == c.to && k.anchor == c.from));
        }
        self.stats.closures_rejected += rejected.len();
        self.stats.optimizations += 1;
        self.pending = 0;
        self.stats.optimizer_seconds += started.elapsed().as_secs_f64();
    }

    /// Whether closures wait for an optimisation.
    pub fn has_pending(&self) -> bool {
        self.pending > 0
    }

    /// Freezes the open submap (scans from its anchor to `last`) and opens the next.
    fn finish_submap(&mut self, last: usize) {
        let anchor = self.open_submap;
        let to_anchor = self.graph.pose(anchor).inverse();
        let placed: Vec<(Pose2, &ScanRecord)> = (anchor..=last)
            .map(|i| (to_anchor * self.graph.pose(i), &self.scans[i]))
            .collect();
        let (mut lo, mut hi) = (
            Point2::new(f64::MAX, f64::MAX),
            Point2::new(f64::MIN, f64::MIN),
        );
        let mut centre = Point2::origin();
        for (at, scan) in &placed {
            centre += position(at).coords;
            for b in &scan.beams {
                let p = at * b.end;
                lo = lo.inf(&p);
                hi = hi.sup(&p);
            }
        }
        centre /= placed.len() as f64;
        let res = self.resolution;
        let cells = |a: f64, b: f64| ((b - a + 2.0 * SUBMAP_MARGIN_M) / res).ceil() as usize;
        let geometry = GridGeometry::new(
            res,
            pose(lo.x - SUBMAP_MARGIN_M, lo.y - SUBMAP_MARGIN_M, 0.0),
            cells(lo.x, hi.x).max(1),
            cells(lo.y, hi.y).max(1),
        )
        .expect("a positive resolution and size");
        let mut grid = OccupancyGrid::new(geometry);
        let mut beams = Vec::new();
        for (at, scan) in &placed {
            beams.clear();
            beams.extend(scan.beams.iter().map(|b| b.placed(at)));
            self.inserter
                .insert(&mut grid, position(at), &beams, &mut self.hits);
        }
        let field = LikelihoodField::of_map(&grid, self.field_sigma_cells, SUBMAP_FIELD_DEPTH);
        self.submaps.push(Submap {
            anchor,
            centre,
            end_travel: self.scans[last].travel,
            field,
        });
        self.open_submap = last + 1;
    }

    /// Makes submap `k`'s field frozen for a search, thawing the least recently searched one when
    /// too many are. Frozen or not, the bounds are upper bounds, so the best score found is the
    /// same; only among equal scores can the pick differ.
    fn freeze_for_search(&mut self, k: usize) {
        if let Some(at) = self.frozen.iter().position(|&f| f == k) {
            self.frozen.remove(at);
        } else {
            self.submaps[k].field.freeze();
            if self.frozen.len() == FROZEN_SUBMAPS {
                let oldest = self.frozen.remove(0);
                self.submaps[oldest].field.thaw();
            }
        }
        self.frozen.push(k);
    }

    /// Searches the nearest eligible submaps for scan `index`; returns whether a closure found
    /// asks for a correction now.
    fn search(&mut self, index: usize, points: &[Point2<f64>]) -> bool {
        let here = self.graph.pose(index);
        let travel = self.scans[index].travel;
        let wait = self.options.agreement.wait_m;
        self.held.retain(|h| travel - h.travel <= wait);
        let reach2 = self.options.search_range_m.powi(2);
        let near: Vec<Point2<f64>> = points
            .iter()
            .filter(|p| p.coords.norm_squared() <= reach2)
            .copied()
            .collect();
        if near.len() < 20 {
            return false;
        }
        let stride = near.len().div_ceil(self.options.search_points.max(1));
        let sparse: Vec<Point2<f64>> = near.iter().step_by(stride).copied().collect();
        let mut candidates: Vec<(f64, usize)> = self
            .submaps
            .iter()
            .enumerate()
            .filter(|(_, s)| travel - s.end_travel >= self.options.min_loop_travel_m)
            .map(|(k, s)| {
                let centre = self.graph.pose(s.anchor) * s.centre;
                ((centre - position(&here)).norm(), k)
            })
            .filter(|&(d, _)| d <= self.options.search_radius_m)
            .collect();
        candidates.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        candidates.truncate(self.options.max_candidates);
        let flat = MotionPrior {
            sigma_m: 1e3,
            sigma_rad: 1e3,
        };
        let mut urgent = false;
        for (_, k) in candidates {
            self.stats.searches += 1;
            self.freeze_for_search(k);
            let submap = &self.submaps[k];
            let prior = self.graph.pose(submap.anchor).inverse() * here;
            let Some(m) = self
                .matcher
                .best_match(&submap.field, &sparse, &prior, &flat)
            else {
                continue;
            };
            let refined = self.refiner.refine(&submap.field, &near, &m.pose);
            let score = GaussNewtonRefiner::score(&submap.field, &near, &refined);
            if score < self.options.min_score {
                continue;
            }
            let Some(information) =
                match_information(&submap.field, &near, &refined, self.options.closure_sigma_m)
            else {
                continue;
            };
            self.stats.closures_found += 1;
            let constraint = Constraint {
                from: submap.anchor,
                to: index,
                measurement: refined,
                information,
                robust: true,
            };
            let closure = Closure {
                scan: index,
                anchor: submap.anchor,
                score,
            };
            let distance = self.graph.mahalanobis(&constraint);
            if distance <= self.options.confirm_sigmas {
                urgent |= distance > self.options.optimize_sigmas;
                self.admit(constraint, closure);
                continue;
            }
            self.stats.closures_held += 1;
            match self
                .held
                .iter()
                .position(|h| self.agree(&h.constraint, &constraint))
            {
                Some(at) => {
                    let held = self.held.remove(at);
                    self.stats.closures_confirmed += 2;
                    self.admit(held.constraint, held.closure);
                    self.admit(constraint, closure);
                    urgent = true;
                }
                None => self.held.push(Held {
                    constraint,
                    closure,
                    travel,
                }),
            }
        }
        urgent
    }

    /// Puts a closure into the graph, to be optimised.
    fn admit(&mut self, constraint: Constraint, closure: Closure) {
        self.closures.push(closure);
        self.graph.add_constraint(constraint);
        self.pending += 1;
    }

    /// Whether closures `a` and `b` (to different submaps) place their scans alike ([`Agreement`]).
    fn agree(&self, a: &Constraint, b: &Constraint) -> bool {
        if a.from == b.from {
            return false;
        }
        let placed_a = self.graph.pose(a.from) * a.measurement;
        let placed_b = self.graph.pose(b.from) * b.measurement;
        let along = self.graph.pose(a.to).inverse() * self.graph.pose(b.to);
        let apart = (placed_a * along).inverse() * placed_b;
        apart.translation.vector.norm() <= self.options.agreement.within_m
            && apart.rotation.angle().abs() <= self.options.agreement.within_rad
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::CellState;
    use crate::scenario::LidarSpec;
    use crate::sim::lidar::Lidar;
    use crate::world::{RayCaster, World, drawing::Canvas};

    /// A ring corridor 3 m wide around a 14 × 8 m block, boxes and pillars along its walls.
    fn ring() -> World {
        let mut c = Canvas::new(20.0, 14.0, 0.05);
        c.border(0.1);
        c.rect(3.0, 3.0, 17.0, 11.0);
        for (x, y) in [
            (1.0, 6.0),
            (8.0, 0.5),
            (14.0, 13.3),
            (19.3, 4.0),
            (5.0, 13.3),
        ] {
            c.disc(x, y, 0.35);
        }
        c.rect(10.0, 0.1, 10.6, 0.9).rect(0.1, 9.0, 0.8, 9.8);
        c.into_world()
    }

    /// Poses around the corridor's middle line, `laps` times, 0.25 m apart.
    fn lap_poses(laps: f64) -> Vec<Pose2> {
        let corners: [(f64, f64); 4] = [(1.5, 1.5), (18.5, 1.5), (18.5, 12.5), (1.5, 12.5)];
        let mut poses = Vec::new();
        let total = (laps * 4.0).ceil() as usize;
        for side in 0..total {
            let (a, b) = (corners[side % 4], corners[(side + 1) % 4]);
            let length = (b.0 - a.0).hypot(b.1 - a.1);
            let heading = (b.1 - a.1).atan2(b.0 - a.0);
            let steps = (length / 0.25).round() as usize;
            for k in 0..steps {
                let t = k as f64 / steps as f64;
                poses.push(pose(a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1), heading));
            }
        }
        poses
    }

    /// Feeds the back end scans taken at `truth`, each placed where a front end whose heading drifts
    /// by `drift_rad` per scan would put it, going on from the back end's last pose (as
    /// `GridSlam` does). Returns the poses the back end ends with.
    fn feed(back_end: &mut BackEnd, world: &World, truth: &[Pose2], drift_rad: f64) -> Vec<Pose2> {
        let caster = RayCaster::new(world);
        let spec = LidarSpec {
            beams: 360,
            fov: std::f64::consts::TAU,
            ..LidarSpec::default()
        };
        let (first, increment) = spec.beam_angles();
        let lidar = Lidar::new(spec, 1, 0);
        let mut estimates: Vec<Pose2> = Vec::new();
        for (k, t) in truth.iter().enumerate() {
            let estimate = match k {
                0 => *t,
                _ => {
                    back_end.pose(k - 1) * (truth[k - 1].inverse() * t) * pose(0.0, 0.0, drift_rad)
                }
            };
            let ranges = lidar.exact_ranges(&caster, t, &[]);
            let mut beams = Vec::new();
            for (i, &r) in ranges.iter().enumerate() {
                let r = r as f64;
                if r.is_finite() && r < spec.max_range {
                    let (s, c) = (first + i as f64 * increment).sin_cos();
                    beams.push(Beam {
                        end: Point2::new(c * r, s * r),
                        hit: true,
                    });
                }
            }
            let points: Vec<Point2<f64>> = beams.iter().map(|b| b.end).collect();
            back_end.add_scan(&estimate, beams, &points);
            estimates.push(estimate);
        }
        if back_end.has_pending() {
            back_end.optimize();
        }
        (0..truth.len()).map(|i| back_end.pose(i)).collect()
    }

    fn back_end(options: LoopClosureOptions) -> BackEnd {
        BackEnd::new(options, 0.05, 1.5, InsertOptions::default())
    }

    /// Options under which no match is ever good enough: the front end's drift alone.
    fn never_closing() -> LoopClosureOptions {
        LoopClosureOptions {
            min_score: 2.0,
            ..LoopClosureOptions::default()
        }
    }

    /// The poses of a front end drifting by `drift_rad` per scan along `truth`, alone and with a
    /// back end of `options`, and that back end.
    fn drifted_and_closed(
        world: &World,
        truth: &[Pose2],
        drift_rad: f64,
        options: LoopClosureOptions,
    ) -> (Vec<Pose2>, Vec<Pose2>, BackEnd) {
        let drifted = feed(&mut back_end(never_closing()), world, truth, drift_rad);
        let mut closing = back_end(options);
        let closed = feed(&mut closing, world, truth, drift_rad);
        (drifted, closed, closing)
    }

    fn rmse(estimates: impl Iterator<Item = Pose2>, truth: &[Pose2]) -> f64 {
        let squares: Vec<f64> = estimates
            .zip(truth)
            .map(|(e, t)| (e.translation.vector - t.translation.vector).norm_squared())
            .collect();
        (squares.iter().sum::<f64>() / squares.len() as f64).sqrt()
    }

    /// The share of a map's walls, built from the back end's beams at `poses`, that lie within a
    /// cell of a wall of the world.
    fn wall_precision(back_end: &BackEnd, poses: &[Pose2], world: &World) -> f64 {
        let geometry = *world.geometry();
        let mut grid = OccupancyGrid::new(geometry);
        let mut inserter = ScanInserter::new(InsertOptions::default());
        let mut hits = Vec::new();
        for (i, at) in poses.iter().enumerate() {
            let beams: Vec<Beam> = back_end.beams(i).iter().map(|b| b.placed(at)).collect();
            inserter.insert(&mut grid, position(at), &beams, &mut hits);
        }
        let (w, h) = (geometry.width() as i64, geometry.height() as i64);
        let near_wall = |c: i64, r: i64| {
            (-1..=1).any(|dr| {
                (-1..=1).any(|dc| {
                    let (cc, rr) = (c + dc, r + dr);
                    cc >= 0
                        && rr >= 0
                        && cc < w
                        && rr < h
                        && world.is_wall(cc as usize, rr as usize)
                })
            })
        };
        let walls: Vec<(i64, i64)> = (0..geometry.len())
            .filter(|&i| grid.state(i) == CellState::Occupied)
            .map(|i| {
                let (c, r) = geometry.col_row(i);
                (c as i64, r as i64)
            })
            .collect();
        walls.iter().filter(|&&(c, r)| near_wall(c, r)).count() as f64 / walls.len() as f64
    }

    /// How one drifted lap of the ring came out, alone and with a back end.
    struct Lap {
        drift_deg: f64,
        ate_before: f64,
        ate_after: f64,
        walls_before: f64,
        walls_after: f64,
        stats: BackEndStats,
    }

    /// 1.3 laps of the ring at three drifts, each closed by a back end with `options`.
    fn drifted_laps(options: LoopClosureOptions) -> Vec<Lap> {
        let world = ring();
        let truth = lap_poses(1.3);
        [0.03f64, -0.05, 0.07]
            .into_iter()
            .map(|drift_deg| {
                let (drifted, optimised, back_end) =
                    drifted_and_closed(&world, &truth, drift_deg.to_radians(), options);
                Lap {
                    drift_deg,
                    ate_before: rmse(drifted.iter().copied(), &truth),
                    ate_after: rmse(optimised.iter().copied(), &truth),
                    walls_before: wall_precision(&back_end, &drifted, &world),
                    walls_after: wall_precision(&back_end, &optimised, &world),
                    stats: back_end.stats(),
                }
            })
            .collect()
    }

    #[test]
    fn a_drifted_lap_closes_and_its_map_gets_better() {
        for lap in drifted_laps(LoopClosureOptions::default()) {
            let (drift_deg, before, after, stats) =
                (lap.drift_deg, lap.ate_before, lap.ate_after, &lap.stats);
            assert!(stats.closures_accepted >= 3, "{drift_deg}°: {stats:?}");
            assert!(before > 0.5, "{drift_deg}°: the drift is {before} m");
            assert!(
                after < before / 4.0,
                "{drift_deg}°: ATE {before} m → {after} m ({stats:?})"
            );
            assert!(
                lap.walls_after > lap.walls_before + 0.2,
                "{drift_deg}°: walls within a cell of the truth {} → {}",
                lap.walls_before,
                lap.walls_after
            );
        }
    }

    #[test]
    fn the_simulators_back_end_closes_a_drifted_lap_once_two_submaps_agree() {
        for lap in drifted_laps(LoopClosureOptions::for_simulator()) {
            let (drift_deg, before, after, stats) =
                (lap.drift_deg, lap.ate_before, lap.ate_after, &lap.stats);
            // The return asks for a large correction: its closures wait, and enter once the
            // lap's first two submaps agree on where the robot is.
            assert!(
                stats.closures_held > 0 && stats.closures_confirmed >= 2,
                "{drift_deg}°: {stats:?}"
            );
            assert!(
                after < before / 4.0,
                "{drift_deg}°: ATE {before} m → {after} m ({stats:?})"
            );
            assert!(
                lap.walls_after > lap.walls_before + 0.1,
                "{drift_deg}°: {stats:?}"
            );
        }
    }

    /// A straight chain of `steps` steps of `step_m`, each weighted by `sigmas`, and one closure
    /// from its first node to its last that puts the last `offset_m` farther along. Returns how
    /// far the optimum moved the last node and whether the closure was dropped.
    fn stretched_chain(
        steps: usize,
        step_m: f64,
        offset_m: f64,
        sigmas: impl Fn(&Pose2) -> (f64, f64),
    ) -> (f64, bool) {
        let mut graph = PoseGraph::new();
        let step = pose(step_m, 0.0, 0.0);
        let (sigma_m, sigma_rad) = sigmas(&step);
        graph.add_node(&Pose2::identity());
        for i in 1..=steps {
            graph.add_node(&pose(i as f64 * step_m, 0.0, 0.0));
            graph.add_constraint(Constraint::with_sigmas(
                i - 1,
                i,
                step,
                sigma_m,
                sigma_rad,
                false,
            ));
        }
        let claimed = pose(steps as f64 * step_m + offset_m, 0.0, 0.0);
        graph.add_constraint(Constraint::with_sigmas(
            0,
            steps,
            claimed,
            0.05,
            0.5f64.to_radians(),
            true,
        ));
        let options = LoopClosureOptions::default();
        let (_, rejected) = graph.optimize_rejecting(&options.optimizer, options.reject_sigmas);
        let moved = position(&graph.pose(steps)).x - steps as f64 * step_m;
        (moved, !rejected.is_empty())
    }

    #[test]
    fn a_long_chain_of_short_steps_holds_against_a_closure_metres_off() {
        let model = StepUncertainty::default();
        let per_step = |s: &Pose2| model.sigmas(s);
        // 30 m in the simulator's 3 cm steps, and a closure that slides the scan 2.6 m along a
        // wall, as in the cave.
        let (moved, dropped) = stretched_chain(1000, 0.03, 2.6, per_step);
        assert!(dropped && moved.abs() < 0.01, "moved {moved} m");
        // A σ per scan, whatever the step, lets the same chain give way.
        let (moved, dropped) = stretched_chain(1000, 0.03, 2.6, |_| (0.02, 0.5f64.to_radians()));
        assert!(!dropped && moved > 2.0, "per scan: moved {moved} m");
        // Drift a front end does make over 30 m is corrected, in short steps or long ones.
        for (steps, step_m, offset_m) in [(1000, 0.03, 0.1), (40, 0.75, 0.3), (60, 0.5, -0.25)] {
            let (moved, dropped) = stretched_chain(steps, step_m, offset_m, per_step);
            assert!(
                !dropped && moved / offset_m > 0.6,
                "{steps} steps of {step_m} m, closure {offset_m} m off: moved {moved} m"
            );
        }
    }

    #[test]
    fn a_corridor_never_revisited_maps_without_closures() {
        let world = ring();
        // Half a lap: no place is seen twice from far along the trajectory.
        let truth = lap_poses(0.5);
        let (drifted, poses, closing) =
            drifted_and_closed(&world, &truth, 0.001, LoopClosureOptions::default());
        let stats = closing.stats();
        assert_eq!(stats.closures_found, 0, "{stats:?}");
        assert!(stats.submaps >= 2);
        assert_eq!(poses, drifted);
    }
}
