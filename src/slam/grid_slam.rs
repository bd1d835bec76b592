//! One robot's grid SLAM front end: odometry predicts each scan's pose, correlative search and
//! Gauss–Newton refinement against the map built so far correct it, and the scan is inserted at
//! the corrected pose. The map frame is the frame of the first odometry reading (for a simulated
//! robot, its start pose): the robot knows nothing of the world frame or of its teammates.

use super::correlative::{CorrelativeMatcher, CorrelativeOptions, MotionPrior};
use super::field::LikelihoodField;
use super::gauss_newton::{GaussNewtonOptions, GaussNewtonRefiner, PosePrior};
use super::insert::{Beam, InsertOptions, ScanInserter};
use super::loop_closure::{BackEnd, BackEndStats, Closure, LoopClosureOptions};
use crate::grid::{GridGeometry, OccupancyGrid};
use crate::pose::{Pose2, pose, position, xy_theta};
use nalgebra::{Matrix3, Point2, Vector3};
use std::sync::OnceLock;

/// How big the map is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MapSize {
    /// Starts around the first scan and grows (by whole cells, never moving old cells) as needed.
    Growing,
    /// A fixed number of cells, centred on the map frame's origin, as GMapping preallocates
    /// (the seed: 1248 × 1248 at 0.02 m, 544 × 544 at 0.04 m). Beams beyond it are clipped.
    Fixed {
        /// Cells along x.
        width: usize,
        /// Cells along y.
        height: usize,
    },
}

/// Where a laser's beams point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeamLayout {
    /// Bearing of the first beam (rad, relative to the robot's heading).
    pub first_bearing: f64,
    /// Angle between consecutive beams (rad).
    pub increment: f64,
    /// Readings at or beyond this are no return (m).
    pub max_range: f64,
    /// The laser's pose on the robot: beams start at its origin, along its heading.
    pub mount: Pose2,
}

impl BeamLayout {
    /// The layout of a simulated laser.
    pub fn of_lidar(spec: &crate::scenario::LidarSpec) -> Self {
        let (first_bearing, increment) = spec.beam_angles();
        Self {
            first_bearing,
            increment,
            max_range: spec.max_range,
            mount: spec.mount_pose(),
        }
    }

    /// A laser at the robot's centre looking ahead (a log's, whose poses are the laser's).
    pub fn centred(first_bearing: f64, increment: f64, max_range: f64) -> Self {
        Self {
            first_bearing,
            increment,
            max_range,
            mount: Pose2::identity(),
        }
    }

    /// Where the beams of a robot at `at` start.
    pub fn origin_at(&self, at: &Pose2) -> Point2<f64> {
        at * Point2::from(self.mount.translation.vector)
    }

    /// The bearing of beam `i` in the robot's frame (rad).
    pub fn bearing(&self, i: usize) -> f64 {
        self.mount.rotation.angle() + self.first_bearing + i as f64 * self.increment
    }
}

/// How uncertain odometry is, as GMapping's motion model states it (`srr`, `srt`, `str`, `stt`):
/// standard deviations proportional to the motion, plus a floor. They set the width of the
/// correlative matcher's motion prior for each scan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryUncertainty {
    /// Translation σ per metre travelled. Default 0.1 (GMapping's srr).
    pub m_per_m: f64,
    /// Translation σ per radian turned (m/rad). Default 0.1 (GMapping's str).
    pub m_per_rad: f64,
    /// Rotation σ per radian turned. Default 0.2 (GMapping's stt).
    pub rad_per_rad: f64,
    /// Rotation σ per metre travelled (rad/m). Default 0.2 (GMapping's srt).
    pub rad_per_m: f64,
    /// Translation σ with no motion (m). Default 0.05.
    pub floor_m: f64,
    /// Rotation σ with no motion (rad). Default 2°.
    pub floor_rad: f64,
    /// How much the prior counts against the scan (its exponent is multiplied by this): the mean
    /// field value stands for a whole scan, so a full-strength prior would outvote it. Default 0.1:
    /// a tie-breaker that holds a pose along a corridor, too weak to override a clear fit.
    pub weight: f64,
    /// Whether the Gauss–Newton refinement hears the prior too. Default false: where odometry
    /// drifts (classroom-two's robots, 0.5–0.8 m over the run), its pull at these widths cost
    /// robot_1 0.02 m of ATE and the merged map 0.12 of F1.
    pub refinement: bool,
}

impl Default for OdometryUncertainty {
    fn default() -> Self {
        Self {
            m_per_m: 0.1,
            m_per_rad: 0.1,
            rad_per_rad: 0.2,
            rad_per_m: 0.2,
            floor_m: 0.05,
            floor_rad: 2f64.to_radians(),
            weight: 0.1,
            refinement: false,
        }
    }
}

impl OdometryUncertainty {
    /// Odometry that reports the robot's pose exactly (Stage's `localization "gps"`): a narrow
    /// prior (1 mm and 0.05° for numerical sanity) that the refinement hears as well, so matching
    /// cannot slide the pose along a wall.
    pub fn exact() -> Self {
        Self {
            m_per_m: 0.0,
            m_per_rad: 0.0,
            rad_per_rad: 0.0,
            rad_per_m: 0.0,
            floor_m: 0.001,
            floor_rad: 0.05f64.to_radians(),
            refinement: true,
            ..Self::default()
        }
    }

    /// The refinement's pull towards `predicted`, for a scan of `points` points after the odometry
    /// motion `delta`: the search's prior as a cost. The search multiplies the mean fit by
    /// exp(−½ (d/σ)²); the refinement's cost sums a residual per point, so the prior counts once per
    /// point too.
    pub fn refinement_prior(predicted: &Pose2, widths: &MotionPrior, points: usize) -> PosePrior {
        let (it, ir) = (
            0.5 * points as f64 / widths.sigma_m.powi(2),
            0.5 * points as f64 / widths.sigma_rad.powi(2),
        );
        PosePrior {
            mean: *predicted,
            information: Matrix3::from_diagonal(&Vector3::new(it, it, ir)),
        }
    }

    /// The prior's widths for an odometry motion `delta`.
    pub fn prior_for(&self, delta: &Pose2) -> MotionPrior {
        let t = delta.translation.vector.norm();
        let r = delta.rotation.angle().abs();
        let temper = 1.0 / self.weight.max(1e-9).sqrt();
        MotionPrior {
            sigma_m: temper * (self.floor_m + self.m_per_m * t + self.m_per_rad * r),
            sigma_rad: temper * (self.floor_rad + self.rad_per_rad * r + self.rad_per_m * t),
        }
    }
}

/// Everything the SLAM front end can be told.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlamOptions {
    /// Cell size (m). Default 0.04 m (the seed's classroom maps).
    pub resolution: f64,
    /// Map size. Default growing.
    pub size: MapSize,
    /// Beam insertion.
    pub insert: InsertOptions,
    /// Correlative search window.
    pub correlative: CorrelativeOptions,
    /// Returns the correlative search uses at most (every k-th; the refinement uses them all).
    /// Default 180; 90 for recorded logs (as accurate on the shared logs, seeds 3–8, and a third
    /// faster).
    pub search_points: usize,
    /// Odometry uncertainty (the correlative search's motion prior).
    pub odometry: OdometryUncertainty,
    /// Local refinement.
    pub gauss_newton: GaussNewtonOptions,
    /// Width of the likelihood field's kernel (cells). Default 1.5 (1 fits simulated scans as well
    /// but loses real ones, whose walls are a cell or two thick).
    pub field_sigma_cells: f64,
    /// Renew the likelihood field every this many scans, as if made from scratch (stale stamps of
    /// cells that stopped being occupied go away). Default 50.
    pub field_rebuild_every: usize,
    /// A local (Gauss–Newton) match from the odometry prediction scoring at least this mean field
    /// value is taken without the correlative search. Default 0.7; 1 (or more) always searches.
    pub local_accept_score: f64,
    /// Returns nearer than this are ignored (m; the robot's own body). Default 0.1 m.
    pub min_range: f64,
    /// Returns farther than this are used only to clear space (m; far returns are sparse and
    /// angularly imprecise). Default 30 m.
    pub max_usable_range: f64,
    /// The back end that closes loops (a pose graph over the scans, closures against submaps,
    /// the front end matching against recent scans only); `None` is the front end alone, matching
    /// against the whole map. Default off; on for recorded logs ([`SlamOptions::for_logs`]),
    /// where it bounds the drift. In the simulator it is a scenario's choice (`loop_closure`):
    /// on the classroom it is worse than the front end alone, whose whole-map matching keeps a
    /// small room consistent by itself.
    pub loop_closure: Option<LoopClosureOptions>,
    /// A second search over a wider turn when the first one fits poorly; `None`: none. Default
    /// off; on for recorded logs.
    pub wide_search: Option<WideSearch>,
}

/// The front end's second chance: when the best match in the window scores under `below` (or
/// nothing in it scores), the search runs again over ±`angular_window` and ±`linear_window`, under
/// a motion prior at least as wide as `prior_sigma_rad` and `prior_sigma_m`, and its result is taken
/// when it scores `margin` more. A small move with a turn is where odometry errs by more than the
/// window: the motion model splits it into two large turns about a short translation, each with
/// its own error (on the shared logs at a quarter of the default noise, steps of 3–8 cm and 30°
/// turn with 30–45° of error), and the front end would otherwise keep the odometry's guess.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WideSearch {
    /// The score under which the wide search runs (mean field value). 0.55 is about the
    /// tenth percentile of the logs' matches.
    pub below: f64,
    /// Half-width of its rotation window (rad).
    pub angular_window: f64,
    /// How much better its match must score than the first one's.
    pub margin: f64,
    /// Half-width of its translation window at least (m).
    pub linear_window: f64,
    /// Its motion prior's rotation σ at least (rad): the odometry's widths, which were too narrow
    /// if this search runs at all, widened to this.
    pub prior_sigma_rad: f64,
    /// Its motion prior's translation σ at least (m).
    pub prior_sigma_m: f64,
}

impl Default for SlamOptions {
    fn default() -> Self {
        Self {
            resolution: 0.04,
            size: MapSize::Growing,
            insert: InsertOptions::default(),
            correlative: CorrelativeOptions::default(),
            search_points: 180,
            odometry: OdometryUncertainty::default(),
            gauss_newton: GaussNewtonOptions::default(),
            field_sigma_cells: 1.5,
            field_rebuild_every: 50,
            local_accept_score: 0.7,
            min_range: 0.1,
            max_usable_range: 30.0,
            loop_closure: None,
            wide_search: None,
        }
    }
}

/// A scan pose of the SLAM trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryPoint {
    /// Scan time (s).
    pub time: f64,
    /// Pose in the map frame.
    pub pose: Pose2,
    /// Score of the scan match (mean field value), `None` when the scan was not matched.
    pub score: Option<f64>,
}

/// Pyramid levels of the likelihood field: enough for windows of up to 2^4 cells a side.
const FIELD_DEPTH: usize = 4;
/// Odometry motion below which a scan is not matched (m, rad).
const STILL_M: f64 = 1e-4;
const STILL_RAD: f64 = 1e-4;
/// Cells added around the scan when a growing map has to grow.
const GROW_MARGIN_M: f64 = 2.0;

/// The SLAM state of one robot.
#[derive(Debug, Clone)]
pub struct GridSlam {
    options: SlamOptions,
    layout: BeamLayout,
    bearings: Vec<(f64, f64)>,
    map: Option<OccupancyGrid>,
    /// Set when an optimisation moved the poses: `map` no longer takes scans, and the map is
    /// rebuilt from every scan at its optimised pose when someone asks for it (`rebuilt`), which
    /// then takes the scans again. A log's map is asked for once, at its end, while a building's
    /// graph is optimised a hundred times on the way.
    map_stale: bool,
    rebuilt: OnceLock<OccupancyGrid>,
    field: Option<LikelihoodField>,
    inserter: ScanInserter,
    matcher: CorrelativeMatcher,
    refiner: GaussNewtonRefiner,
    last_odometry: Option<Pose2>,
    pose: Pose2,
    trajectory: Vec<TrajectoryPoint>,
    since_rebuild: usize,
    points: Vec<Point2<f64>>,
    search_points: Vec<Point2<f64>>,
    /// The scan's beams in its own frame, then in the map frame.
    local_beams: Vec<Beam>,
    beams: Vec<Beam>,
    hits: Vec<usize>,
    back_end: Option<BackEnd>,
    /// With a back end: the maps of the most recent scans, oldest (fullest) first.
    local_maps: Vec<LocalMap>,
    /// Odometry travel so far (m, a radian counting `LOCAL_TURN_WEIGHT_M`).
    travel: f64,
}

/// A map of recent scans only, which the front end matches against when a back end closes loops
/// (Cartographer's two active submaps: a new one starts when the newest holds enough travel, and
/// the front end matches against the older, fuller one).
#[derive(Debug, Clone)]
struct LocalMap {
    map: OccupancyGrid,
    field: LikelihoodField,
    inserter: ScanInserter,
    first_scan: usize,
    start_travel: f64,
    since_rebuild: usize,
}

/// A match this far out in its window (of the half-width) counts as at the window's edge.
const EDGE_SHARE: f64 = 0.9;

/// Metres one radian of turning counts for in a local map's travel.
const LOCAL_TURN_WEIGHT_M: f64 = 0.5;

impl GridSlam {
    /// A SLAM front end for a laser with `layout`.
    pub fn new(options: SlamOptions, layout: BeamLayout) -> Self {
        Self {
            options,
            layout,
            bearings: Vec::new(),
            map: None,
            map_stale: false,
            rebuilt: OnceLock::new(),
            field: None,
            inserter: ScanInserter::new(options.insert),
            matcher: CorrelativeMatcher::new(options.correlative),
            refiner: GaussNewtonRefiner::new(options.gauss_newton),
            last_odometry: None,
            pose: Pose2::identity(),
            trajectory: Vec::new(),
            since_rebuild: 0,
            points: Vec::new(),
            search_points: Vec::new(),
            local_beams: Vec::new(),
            beams: Vec::new(),
            hits: Vec::new(),
            local_maps: Vec::new(),
            travel: 0.0,
            back_end: options.loop_closure.map(|lc| {
                BackEnd::new(
                    lc,
                    options.resolution,
                    options.field_sigma_cells,
                    options.insert,
                )
            }),
        }
    }

    /// What the back end did (`None` without loop closure).
    pub fn back_end_stats(&self) -> Option<BackEndStats> {
        self.back_end.as_ref().map(BackEnd::stats)
    }

    /// The loop closures in the graph: (closing scan, first scan of the submap it matched).
    pub fn closures(&self) -> &[Closure] {
        self.back_end.as_ref().map_or(&[], |b| b.closures())
    }

    /// Applies what closures still wait for: optimises the graph and rebuilds the map from the
    /// optimised poses (the end of a log; a robot's map before it is saved).
    pub fn finish(&mut self) {
        if let Some(back_end) = &mut self.back_end
            && back_end.has_pending()
        {
            back_end.optimize();
            self.apply_optimised_poses();
        }
        self.take_rebuilt_map();
    }

    /// The options.
    pub fn options(&self) -> &SlamOptions {
        &self.options
    }

    /// The map so far (`None` before the first scan).
    pub fn map(&self) -> Option<&OccupancyGrid> {
        if self.map_stale {
            return Some(self.rebuilt.get_or_init(|| self.rebuilt_map()));
        }
        self.map.as_ref()
    }

    /// The current pose estimate in the map frame.
    pub fn pose(&self) -> &Pose2 {
        &self.pose
    }

    /// One pose per scan processed.
    pub fn trajectory(&self) -> &[TrajectoryPoint] {
        &self.trajectory
    }

    /// Processes one scan taken at `time` with the robot's `odometry` reading. `ignore[i]` leaves
    /// beam i out of both matching and mapping (a beam that hit a teammate). Returns the pose.
    pub fn process(
        &mut self,
        time: f64,
        odometry: &Pose2,
        ranges: &[f32],
        ignore: Option<&[bool]>,
    ) -> Pose2 {
        let delta = self
            .last_odometry
            .map_or(Pose2::identity(), |last| last.inverse() * odometry);
        let predicted = match self.last_odometry {
            None => *odometry,
            Some(_) => self.pose * delta,
        };
        let weight = self
            .back_end
            .as_ref()
            .and_then(|back_end| back_end.options().front_end_prior_weight)
            .unwrap_or(self.options.odometry.weight);
        let prior = OdometryUncertainty {
            weight,
            ..self.options.odometry
        }
        .prior_for(&delta);
        self.last_odometry = Some(*odometry);
        self.collect_points(ranges, ignore);
        let pull =
            self.options.odometry.refinement.then(|| {
                OdometryUncertainty::refinement_prior(&predicted, &prior, self.points.len())
            });
        if self.map.is_none() {
            self.map = Some(self.initial_map(&predicted));
        }
        let mut score = None;
        let mut estimate = predicted;
        // Odometry noise grows with motion (the motion model): a robot whose odometry did not move
        // has not moved, and matching could only add jitter (a teammate driving past, say).
        let still =
            delta.translation.vector.norm() < STILL_M && delta.rotation.angle().abs() < STILL_RAD;
        // With a back end, the front end matches against its recent scans only: places seen long
        // ago come back through loop closures, not by snapping onto walls drawn before the drift.
        // The local map matched against holds its field's exact window maxima, kept up by each
        // stamp: they bound the search far more tightly than the block pyramid. Made when it
        // becomes the one matched, or after it was rebuilt (the newer one pays nothing meanwhile).
        if let Some(local) = self.local_maps.first_mut()
            && !local.field.is_frozen()
        {
            local.field.freeze();
        }
        let field = match self.local_maps.first() {
            Some(local) => Some(&local.field),
            None => self.field.as_ref(),
        };
        if let Some(field) = field
            && self.points.len() >= 10
            && !still
        {
            // Hector's way first: a local refinement from the odometry prediction. Only when that
            // does not fit well does the (much dearer) correlative search look further.
            let local =
                self.refiner
                    .refine_with_prior(field, &self.points, &predicted, pull.as_ref());
            let local_score = GaussNewtonRefiner::score(field, &self.points, &local);
            if local_score >= self.options.local_accept_score {
                (estimate, score) = (local, Some(local_score));
            } else if let Some(m) = {
                fill_search_points(
                    &self.points,
                    self.options.search_points,
                    &mut self.search_points,
                );
                self.matcher
                    .best_match(field, &self.search_points, &predicted, &prior)
            } {
                let refined =
                    self.refiner
                        .refine_with_prior(field, &self.points, &m.pose, pull.as_ref());
                let refined_score = GaussNewtonRefiner::score(field, &self.points, &refined);
                (estimate, score) = if refined_score >= local_score {
                    (refined, Some(refined_score))
                } else {
                    (local, Some(local_score))
                };
            }
            if let Some(wide) = &self.options.wide_search
                && (score.is_none_or(|s| s < wide.below)
                    || at_window_edge(&self.options.correlative, &predicted, &estimate))
            {
                let matcher = CorrelativeMatcher::new(CorrelativeOptions {
                    angular_window: wide.angular_window,
                    linear_window: self
                        .options
                        .correlative
                        .linear_window
                        .max(wide.linear_window),
                    ..self.options.correlative
                });
                fill_search_points(
                    &self.points,
                    self.options.search_points,
                    &mut self.search_points,
                );
                // The odometry's own widths would bring back the error this search is for: a turn
                // the odometry under-reports gets a narrow rotation prior, and at Intel's default
                // noise the true pose (fit 0.86, 25° from the prediction, σ 10°) scored 0.05 under
                // it, below a wrong pose's 0.32. A step it misjudges by 0.6 m fares the same.
                let wide_prior = MotionPrior {
                    sigma_rad: prior.sigma_rad.max(wide.prior_sigma_rad),
                    sigma_m: prior.sigma_m.max(wide.prior_sigma_m),
                };
                if let Some(m) =
                    matcher.best_match(field, &self.search_points, &predicted, &wide_prior)
                {
                    let refined =
                        self.refiner
                            .refine_with_prior(field, &self.points, &m.pose, pull.as_ref());
                    let refined_score = GaussNewtonRefiner::score(field, &self.points, &refined);
                    if score.is_none_or(|s| refined_score >= s + wide.margin) {
                        (estimate, score) = (refined, Some(refined_score));
                    }
                }
            }
        }
        self.pose = estimate;
        self.trajectory.push(TrajectoryPoint {
            time,
            pose: estimate,
            score,
        });
        self.insert(ranges, ignore);
        if self.back_end.is_some() {
            self.travel += delta.translation.vector.norm()
                + LOCAL_TURN_WEIGHT_M * delta.rotation.angle().abs();
            self.insert_local();
        }
        if let Some(back_end) = &mut self.back_end
            && back_end.add_scan(&estimate, self.local_beams.clone(), &self.points)
        {
            self.apply_optimised_poses();
        }
        self.pose
    }

    /// Takes the graph's poses into the trajectory and, when they moved by more than half a cell
    /// somewhere, rebuilds the map from every scan at its optimised pose.
    fn apply_optimised_poses(&mut self) {
        let Some(back_end) = &self.back_end else {
            return;
        };
        // A heading error moves a wall at 5 m by 5 m per radian.
        const LEVER_M: f64 = 5.0;
        let mut moved = 0.0f64;
        for (i, point) in self.trajectory.iter_mut().enumerate() {
            let optimised = back_end.pose(i);
            let delta = point.pose.inverse() * optimised;
            moved =
                moved.max(delta.translation.vector.norm() + LEVER_M * delta.rotation.angle().abs());
            point.pose = optimised;
        }
        if let Some(last) = self.trajectory.last() {
            self.pose = last.pose;
        }
        if moved > 0.5 * self.options.resolution {
            self.map_stale = true;
            self.rebuilt = OnceLock::new();
            self.rebuild_local_maps();
        }
    }

    /// Inserts the scan (its map-frame beams at the current pose) into the local maps, starting a
    /// new one when the newest holds enough travel and dropping the oldest of three.
    fn insert_local(&mut self) {
        let Some(back_end) = &self.back_end else {
            return;
        };
        let length = back_end.options().local_map_travel_m;
        let scan = self.trajectory.len() - 1;
        if self
            .local_maps
            .last()
            .is_none_or(|newest| self.travel - newest.start_travel >= length)
        {
            let map = seed_grid(self.options.resolution, &self.pose);
            self.local_maps.push(LocalMap {
                field: local_field(*map.geometry(), self.options.field_sigma_cells),
                map,
                inserter: ScanInserter::new(self.options.insert),
                first_scan: scan,
                start_travel: self.travel,
                since_rebuild: 0,
            });
            if self.local_maps.len() > 2 {
                self.local_maps.remove(0);
            }
        }
        let robot = self.layout.origin_at(&self.pose);
        for local in &mut self.local_maps {
            local.add(&self.beams, robot, &self.options, &mut self.hits);
        }
    }

    /// The local maps again from their scans at the trajectory's (optimised) poses.
    fn rebuild_local_maps(&mut self) {
        let Some(back_end) = &self.back_end else {
            return;
        };
        let mut beams = Vec::new();
        for local in &mut self.local_maps {
            local.map = seed_grid(
                self.options.resolution,
                &self.trajectory[local.first_scan].pose,
            );
            local.field = local_field(*local.map.geometry(), self.options.field_sigma_cells);
            for i in local.first_scan..back_end.len() {
                let at = self.trajectory[i].pose;
                beams.clear();
                beams.extend(back_end.beams(i).iter().map(|b| b.placed(&at)));
                let origin = self.layout.origin_at(&at);
                local.add(&beams, origin, &self.options, &mut self.hits);
            }
        }
    }

    /// The map again from nothing, every scan at its trajectory pose.
    fn rebuilt_map(&self) -> OccupancyGrid {
        let old = self
            .map
            .as_ref()
            .expect("a map exists after the first scan");
        let back_end = self.back_end.as_ref().expect("only a back end moves poses");
        let mut map = OccupancyGrid::new(*old.geometry());
        map.set_thresholds(old.thresholds());
        let mut inserter = ScanInserter::new(self.options.insert);
        let (mut beams, mut hits) = (Vec::new(), Vec::new());
        for i in 0..back_end.len() {
            let at = self.trajectory[i].pose;
            beams.clear();
            beams.extend(back_end.beams(i).iter().map(|b| b.placed(&at)));
            if let Some(grown) = self.grown(&map, &beams, &at) {
                map = grown;
            }
            inserter.insert(&mut map, self.layout.origin_at(&at), &beams, &mut hits);
        }
        map
    }

    /// `map` grown to hold beams cast from `at`, when the map grows and they do not fit.
    fn grown(&self, map: &OccupancyGrid, beams: &[Beam], at: &Pose2) -> Option<OccupancyGrid> {
        if self.options.size == MapSize::Growing {
            grown_to_fit(map, beams, position(at))
        } else {
            None
        }
    }

    /// Takes the rebuilt map as the map when the poses moved since it was last built (building
    /// it first if nobody asked for it), so that scans go into it again.
    fn take_rebuilt_map(&mut self) {
        if self.map_stale {
            let map = self.rebuilt.take().unwrap_or_else(|| self.rebuilt_map());
            self.map = Some(map);
            self.map_stale = false;
        }
    }

    fn beam_direction(&mut self, i: usize) -> (f64, f64) {
        if self.bearings.len() <= i {
            let layout = self.layout;
            self.bearings.extend((self.bearings.len()..=i).map(|k| {
                let (s, c) = layout.bearing(k).sin_cos();
                (c, s)
            }));
        }
        self.bearings[i]
    }

    fn collect_points(&mut self, ranges: &[f32], ignore: Option<&[bool]>) {
        self.points.clear();
        for (i, &r) in ranges.iter().enumerate() {
            if ignore.is_some_and(|m| m.get(i).copied().unwrap_or(false)) {
                continue;
            }
            if self.options.uses_return(&self.layout, r) {
                let (c, s) = self.beam_direction(i);
                let o = self.layout.mount.translation.vector;
                self.points
                    .push(Point2::new(o.x + c * r as f64, o.y + s * r as f64));
            }
        }
    }

    fn insert(&mut self, ranges: &[f32], ignore: Option<&[bool]>) {
        let clear = self.options.insert.no_return_clear_range;
        self.local_beams.clear();
        for (i, &r) in ranges.iter().enumerate() {
            if ignore.is_some_and(|m| m.get(i).copied().unwrap_or(false)) {
                continue;
            }
            let (hit, length) = if self.options.uses_return(&self.layout, r) {
                (true, r as f64)
            } else if r.is_nan() || (r as f64) < self.options.min_range {
                continue;
            } else {
                let length = (r as f64).min(clear).min(self.options.max_usable_range);
                if length <= 0.0 {
                    continue;
                }
                (false, length)
            };
            let (c, s) = self.beam_direction(i);
            let o = self.layout.mount.translation.vector;
            self.local_beams.push(Beam {
                end: Point2::new(o.x + c * length, o.y + s * length),
                hit,
            });
        }
        let at = self.pose;
        self.beams.clear();
        self.beams
            .extend(self.local_beams.iter().map(|b| b.placed(&at)));
        if self.map_stale {
            if self.rebuilt.get().is_none() {
                // The rebuild will place this scan with the rest.
                return;
            }
            self.take_rebuilt_map();
        }
        let grew = self.grow_to_fit(&at);
        let map = self
            .map
            .as_mut()
            .expect("a map exists after the first scan");
        self.inserter.insert(
            map,
            self.layout.origin_at(&self.pose),
            &self.beams,
            &mut self.hits,
        );
        // With a back end the front end matches against the local maps only: a field of the
        // whole map would be kept up for nothing (on a building, its rebuilds cost more than the
        // matching).
        if self.back_end.is_some() {
            return;
        }
        match &mut self.field {
            Some(field) => keep_up(
                field,
                &mut self.since_rebuild,
                map,
                &self.hits,
                grew,
                &self.options,
            ),
            None => {
                self.field = Some(LikelihoodField::of_map(
                    map,
                    self.options.field_sigma_cells,
                    FIELD_DEPTH,
                ));
                self.since_rebuild = 0;
            }
        }
    }

    fn initial_map(&self, at: &Pose2) -> OccupancyGrid {
        let res = self.options.resolution;
        let geometry = match self.options.size {
            MapSize::Fixed { width, height } => GridGeometry::new(
                res,
                pose(
                    -(width as f64) * res / 2.0,
                    -(height as f64) * res / 2.0,
                    0.0,
                ),
                width,
                height,
            ),
            MapSize::Growing => return seed_grid(res, at),
        }
        .expect("positive resolution and size are checked with the options");
        OccupancyGrid::new(geometry)
    }

    /// Grows a growing map so that the robot (at `at`) and every beam end lie inside it; whether
    /// it grew.
    fn grow_to_fit(&mut self, at: &Pose2) -> bool {
        let map = self.map.as_ref().expect("a map exists");
        let grown = self.grown(map, &self.beams, at);
        let grew = grown.is_some();
        if let Some(grown) = grown {
            self.map = Some(grown);
        }
        grew
    }
}

impl LocalMap {
    /// Inserts beams (map frame) cast from `robot`, growing the map and keeping the field current.
    fn add(
        &mut self,
        beams: &[Beam],
        robot: Point2<f64>,
        options: &SlamOptions,
        hits: &mut Vec<usize>,
    ) {
        let grown = grown_to_fit(&self.map, beams, robot);
        let regrown = grown.is_some();
        if let Some(grown) = grown {
            self.map = grown;
        }
        self.inserter.insert(&mut self.map, robot, beams, hits);
        keep_up(
            &mut self.field,
            &mut self.since_rebuild,
            &self.map,
            hits,
            regrown,
            options,
        );
    }
}

/// Brings `field` up to `map` after an insertion that gave `hits` (and grew the map, if `grew`):
/// stamps the new walls, or, on a grown map and every `field_rebuild_every` insertions, renews
/// the field, which also takes out the stamps of cells that stopped being walls. A renewal
/// carries the field over ([`LikelihoodField::carried_onto`]): the same field as one made anew, at
/// a fraction of the cost.
fn keep_up(
    field: &mut LikelihoodField,
    since_rebuild: &mut usize,
    map: &OccupancyGrid,
    hits: &[usize],
    grew: bool,
    options: &SlamOptions,
) {
    *since_rebuild += 1;
    if !grew && *since_rebuild < options.field_rebuild_every {
        field.update(map, hits);
        return;
    }
    *since_rebuild = 0;
    match field.carried_onto(map) {
        Some(carried) => {
            *field = carried;
            field.update(map, hits);
        }
        None => *field = LikelihoodField::of_map(map, options.field_sigma_cells, FIELD_DEPTH),
    }
}

/// Whether `found` lies at the edge of the search window about `predicted`. A match there is no
/// maximum of the pose space, only of the window: the truth may lie beyond it (Intel at the default
/// noise: a turn misjudged by 59° found a wrong pose at −30° that fitted 0.6 and then slid 35°
/// from the truth).
fn at_window_edge(window: &CorrelativeOptions, predicted: &Pose2, found: &Pose2) -> bool {
    let offset = found.translation.vector - predicted.translation.vector;
    (predicted.rotation.inverse() * found.rotation)
        .angle()
        .abs()
        >= EDGE_SHARE * window.angular_window
        || offset.x.abs().max(offset.y.abs()) >= EDGE_SHARE * window.linear_window
}

/// The search's cost grows with the points; an even subset keeps the scan's shape, and the
/// refinement uses them all.
fn fill_search_points(points: &[Point2<f64>], at_most: usize, search: &mut Vec<Point2<f64>>) {
    let stride = points.len().div_ceil(at_most.max(1));
    search.clear();
    search.extend(points.iter().step_by(stride).copied());
}

/// An empty field for a local map.
fn local_field(geometry: GridGeometry, sigma_cells: f64) -> LikelihoodField {
    LikelihoodField::new(geometry, sigma_cells, FIELD_DEPTH)
}

/// A small growing grid around `at`.
fn seed_grid(resolution: f64, at: &Pose2) -> OccupancyGrid {
    let (x, y, _) = xy_theta(at);
    let side = (2.0 * GROW_MARGIN_M / resolution).ceil() as usize;
    let cx = ((x - GROW_MARGIN_M) / resolution).floor() * resolution;
    let cy = ((y - GROW_MARGIN_M) / resolution).floor() * resolution;
    OccupancyGrid::new(
        GridGeometry::new(resolution, pose(cx, cy, 0.0), side, side)
            .expect("a positive resolution is checked with the options"),
    )
}

/// `map` grown so that `robot` and every beam end lie inside it, or `None` when they already do.
/// Old cells keep their world position (the origin moves by whole cells).
fn grown_to_fit(map: &OccupancyGrid, beams: &[Beam], robot: Point2<f64>) -> Option<OccupancyGrid> {
    let geo = *map.geometry();
    let res = geo.resolution();
    let (ox, oy, _) = xy_theta(geo.origin());
    let (mut min_c, mut min_r) = (0i64, 0i64);
    let (mut max_c, mut max_r) = (geo.width() as i64 - 1, geo.height() as i64 - 1);
    let mut outside = false;
    for p in beams.iter().map(|b| b.end).chain(std::iter::once(robot)) {
        let (u, v) = geo.to_cell_coords(&p);
        let (c, r) = (u.floor() as i64, v.floor() as i64);
        if c < min_c || r < min_r || c > max_c || r > max_r {
            outside = true;
        }
        min_c = min_c.min(c);
        min_r = min_r.min(r);
        max_c = max_c.max(c);
        max_r = max_r.max(r);
    }
    if !outside {
        return None;
    }
    let margin = (GROW_MARGIN_M / res).ceil() as i64;
    let grow = |lo: i64, hi: i64, size: i64| {
        let lo = if lo < 0 { lo - margin } else { 0 };
        let hi = if hi >= size { hi + margin } else { size - 1 };
        (lo, hi)
    };
    let (c0, c1) = grow(min_c, max_c, geo.width() as i64);
    let (r0, r1) = grow(min_r, max_r, geo.height() as i64);
    let (w, h) = ((c1 - c0 + 1) as usize, (r1 - r0 + 1) as usize);
    let new_geo = GridGeometry::new(
        res,
        pose(ox + c0 as f64 * res, oy + r0 as f64 * res, 0.0),
        w,
        h,
    )
    .expect("a larger grid of the same resolution");
    let mut grown = OccupancyGrid::new(new_geo);
    grown.set_thresholds(map.thresholds());
    let src = map.log_odds();
    let dst = grown.log_odds_mut();
    for r in 0..geo.height() {
        let from = r * geo.width();
        let to = (r as i64 - r0) as usize * w + (-c0) as usize;
        dst[to..to + geo.width()].copy_from_slice(&src[from..from + geo.width()]);
    }
    Some(grown)
}

impl SlamOptions {
    /// The defaults for recorded logs, whose scans are sparse (the public CARMEN logs keep one every
    /// half metre or so): every scan is searched, over ±0.5 m and ±30°, and loops are closed.
    pub fn for_logs() -> Self {
        let defaults = Self::default();
        Self {
            resolution: 0.05,
            loop_closure: Some(LoopClosureOptions::default()),
            wide_search: Some(WideSearch {
                below: 0.55,
                angular_window: std::f64::consts::PI,
                margin: 0.1,
                linear_window: 1.0,
                prior_sigma_rad: std::f64::consts::FRAC_PI_2,
                prior_sigma_m: 1.0,
            }),
            local_accept_score: f64::INFINITY,
            search_points: 90,
            correlative: CorrelativeOptions {
                linear_window: 0.5,
                angular_window: 30f64.to_radians(),
                ..defaults.correlative
            },
            ..defaults
        }
    }

    /// Whether `r` is a return the SLAM matches and maps as a wall (any other reading at most
    /// clears space).
    pub fn uses_return(&self, layout: &BeamLayout, r: f32) -> bool {
        let r = r as f64;
        r.is_finite() && r >= self.min_range && r < layout.max_range && r <= self.max_usable_range
    }

    /// These options told what the robot's odometry is declared to be: odometry declared free of
    /// noise (a Stage robot's `localization "gps"`) is [`OdometryUncertainty::exact`]; any other
    /// keeps the default widths, which are GMapping's and wider than any declared noise.
    pub fn with_declared_odometry(self, noise: &crate::scenario::OdometryNoise) -> Self {
        let exact = [noise.alpha1, noise.alpha2, noise.alpha3, noise.alpha4] == [0.0; 4];
        Self {
            odometry: if exact {
                OdometryUncertainty::exact()
            } else {
                self.odometry
            },
            ..self
        }
    }

    /// The options a scenario's `[robots.slam]` table asks for (everything else at its default).
    pub fn from_spec(spec: &crate::scenario::SlamSpec) -> Self {
        let defaults = Self::default();
        Self {
            resolution: spec.resolution,
            size: match spec.size_cells {
                Some([width, height]) => MapSize::Fixed { width, height },
                None => MapSize::Growing,
            },
            insert: InsertOptions {
                no_return_clear_range: spec.no_return_clear_range,
                ..defaults.insert
            },
            correlative: CorrelativeOptions {
                linear_window: spec.search_window_m,
                angular_window: spec.search_window_deg.to_radians(),
                ..defaults.correlative
            },
            field_sigma_cells: spec.field_sigma_cells,
            loop_closure: spec.loop_closure.then(LoopClosureOptions::for_simulator),
            ..defaults
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::CellState;
    use crate::scenario::LidarSpec;
    use crate::sim::lidar::Lidar;
    use crate::world::{RayCaster, drawing::Canvas};

    /// A 12 × 6 m hall with pillars, a 360° laser, and scans along a straight drive.
    fn drive(
        slam: &mut GridSlam,
        ignore: Option<&dyn Fn(usize, f64) -> bool>,
    ) -> (Vec<Pose2>, crate::world::World) {
        let mut c = Canvas::new(12.0, 6.0, 0.02);
        c.border(0.1);
        for k in 0..5 {
            c.rect(1.5 + 2.0 * k as f64, 2.8, 1.8 + 2.0 * k as f64, 3.2);
        }
        let world = c.into_world();
        let caster = RayCaster::new(&world);
        let lidar = Lidar::new(full_circle(), 1, 0);
        let start = pose(1.0, 1.5, 0.0);
        let mut truths = Vec::new();
        for k in 0..100 {
            let truth = pose(1.0 + 0.1 * k as f64, 1.5, 0.0);
            let ranges = lidar.exact_ranges(&caster, &truth, &[]);
            let mask: Option<Vec<bool>> =
                ignore.map(|f| (0..ranges.len()).map(|i| f(i, ranges[i] as f64)).collect());
            // Odometry exact: the map frame is the start pose.
            let odometry = start.inverse() * truth;
            slam.process(k as f64 * 0.1, &odometry, &ranges, mask.as_deref());
            truths.push(odometry);
        }
        (truths, world)
    }

    /// A 360-beam laser all round.
    fn full_circle() -> LidarSpec {
        LidarSpec {
            beams: 360,
            fov: std::f64::consts::TAU,
            ..LidarSpec::default()
        }
    }

    fn layout() -> BeamLayout {
        BeamLayout::of_lidar(&full_circle())
    }

    #[test]
    fn a_growing_map_grows_without_moving_old_cells() {
        let mut slam = GridSlam::new(SlamOptions::default(), layout());
        let (truths, _) = drive(&mut slam, None);
        let map = slam.map().unwrap();
        let (ex, ey) = map.geometry().extent();
        // The hall is 12 × 6 m; the robot starts 1 m from the left wall, so the map reaches at
        // least 11 m to the right of it.
        assert!(ex >= 12.0 && ey >= 6.0, "{ex} × {ey}");
        let (ox, _, _) = xy_theta(map.geometry().origin());
        assert!(ox <= -1.0);
        // The origin moved by whole cells.
        let cells = ox / map.geometry().resolution();
        assert!((cells - cells.round()).abs() < 1e-6);
        for (p, t) in slam.trajectory().iter().zip(&truths) {
            assert!((p.pose.translation.vector - t.translation.vector).norm() < 0.03);
        }
    }

    #[test]
    fn with_a_back_end_the_drive_still_tracks_and_the_map_is_rebuilt_consistently() {
        let options = SlamOptions {
            loop_closure: Some(LoopClosureOptions::default()),
            ..SlamOptions::default()
        };
        let mut slam = GridSlam::new(options, layout());
        let (truths, _) = drive(&mut slam, None);
        slam.finish();
        for (p, t) in slam.trajectory().iter().zip(&truths) {
            assert!((p.pose.translation.vector - t.translation.vector).norm() < 0.03);
        }
        // The same drive without the back end maps the same hall: the two maps agree on walls.
        let mut plain = GridSlam::new(SlamOptions::default(), layout());
        drive(&mut plain, None);
        let walls = |s: &GridSlam| {
            let m = s.map().unwrap();
            let g = m.geometry();
            (0..g.len())
                .filter(|&i| m.state(i) == CellState::Occupied)
                .map(|i| {
                    let (c, r) = g.col_row(i);
                    let p = g.cell_center(c, r);
                    ((p.x / 0.04).round() as i64, (p.y / 0.04).round() as i64)
                })
                .collect::<std::collections::BTreeSet<_>>()
        };
        let (a, b) = (walls(&slam), walls(&plain));
        let shared = a.intersection(&b).count() as f64;
        assert!(
            shared / a.len().max(b.len()) as f64 > 0.9,
            "{} vs {} walls, {shared} shared",
            a.len(),
            b.len()
        );
        assert!(slam.back_end_stats().is_some_and(|s| s.submaps >= 1));
    }

    #[test]
    fn a_turn_the_odometry_misjudges_by_more_than_the_window_is_found_by_the_wide_search() {
        let mut c = Canvas::new(12.0, 6.0, 0.02);
        c.border(0.1);
        c.rect(3.0, 0.1, 3.4, 2.0)
            .rect(7.0, 3.5, 9.0, 3.9)
            .disc(5.0, 4.5, 0.3);
        let world = c.into_world();
        let caster = RayCaster::new(&world);
        let lidar = Lidar::new(full_circle(), 1, 0);
        // A drive along the hall, 0.3 m between scans as in a log, turning by 50° in the middle.
        let truths: Vec<Pose2> = (0..24)
            .map(|k| pose(1.0 + 0.3 * k as f64, 3.0, if k < 12 { 0.0 } else { 0.9 }))
            .collect();
        for error_deg in [50.0f64, -60.0, 75.0] {
            let run = |wide: bool| {
                let options = SlamOptions {
                    loop_closure: None,
                    wide_search: if wide {
                        SlamOptions::for_logs().wide_search
                    } else {
                        None
                    },
                    ..SlamOptions::for_logs()
                };
                let mut slam = GridSlam::new(options, layout());
                let mut odometry = truths[0];
                for (k, truth) in truths.iter().enumerate() {
                    if k > 0 {
                        // The turning step's odometry errs by `error_deg`; every other is exact.
                        // (On these noise-free scans the refinement pulls a match at the ±30°
                        // window's edge in by some 10° more, so the errors lie beyond that.)
                        let extra = if k == 12 { error_deg.to_radians() } else { 0.0 };
                        odometry =
                            odometry * (truths[k - 1].inverse() * truth) * pose(0.0, 0.0, extra);
                    }
                    let ranges = lidar.exact_ranges(&caster, truth, &[]);
                    slam.process(k as f64, &(truths[0].inverse() * odometry), &ranges, None);
                }
                let last = slam.trajectory().last().unwrap().pose;
                let truth = truths[0].inverse() * truths[truths.len() - 1];
                (
                    (last.translation.vector - truth.translation.vector).norm(),
                    (last.rotation.inverse() * truth.rotation)
                        .angle()
                        .abs()
                        .to_degrees(),
                )
            };
            let (without_m, without_deg) = run(false);
            assert!(
                without_deg > 5.0 || without_m > 0.3,
                "{error_deg}°: the ±30° window alone ends {without_m} m, {without_deg}° off"
            );
            let (with_m, with_deg) = run(true);
            assert!(
                with_m < 0.05 && with_deg < 1.0,
                "{error_deg}°: with the wide search {with_m} m, {with_deg}° off"
            );
        }
    }

    #[test]
    fn masked_beams_leave_no_trace() {
        let options = SlamOptions {
            size: MapSize::Fixed {
                width: 400,
                height: 400,
            },
            ..SlamOptions::default()
        };
        let mut full = GridSlam::new(options, layout());
        drive(&mut full, None);
        let mut masked = GridSlam::new(options, layout());
        // Leave out every beam pointing into the upper half (bearings 0…π).
        let upper = |i: usize, _r: f64| i >= 180;
        drive(&mut masked, Some(&upper));
        let occupied_above = |s: &GridSlam| {
            let m = s.map().unwrap();
            let g = m.geometry();
            (0..g.len())
                .filter(|&i| m.state(i) == CellState::Occupied)
                .filter(|&i| {
                    let (c, r) = g.col_row(i);
                    g.cell_center(c, r).y > 0.3
                })
                .count()
        };
        assert!(occupied_above(&full) > 300);
        assert_eq!(occupied_above(&masked), 0);
        let g = full.map().unwrap().geometry();
        assert_eq!((g.width(), g.height()), (400, 400));
    }
}
