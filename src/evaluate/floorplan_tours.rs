//! The simulator's real-way partial maps: several robots on different tours of Stage's
//! floorplans, each mapping with its own SLAM from its own start and with its own odometry noise.
//!
//! Views cut from one map never contradict each other; these maps do, as two robots' maps do:
//! each is built from noisy odometry and ranges by a SLAM run that drifts its own way. Each
//! robot drives alone (its teammates are elsewhere in time), along a tour planned through the
//! floorplan's free space: from a random start and heading, legs of 3–15 m to random reachable
//! goals, kept clear of walls, until the tour's length is reached. The truth between two maps is
//! found as for the log pieces (a fit of each SLAM trajectory to the true poses near the shared
//! area, their exact headings included, refined on the walls), so both benchmarks report the
//! same way.

use super::log_pieces::{
    PieceMap, RealCase, ReferenceHeadings, cases_of_buildings, fit_frame, fnv1a,
};
use crate::error::{Error, Result};
use crate::grid::GridGeometry;
use crate::grid::distance::squared_distance_transform;
use crate::grid::map_server::read_gray_image;
use crate::merge::align::AlignOptions;
use crate::pose::{Pose2, pose};
use crate::scenario::{
    ExchangeSpec, OdometryNoise, RobotSpec, Scenario, ScriptStep, SlamSpec, WorldSpec,
};
use crate::sim::Simulation;
use crate::slam::{BeamLayout, GridSlam, SlamOptions};
use crate::world::World;
use nalgebra::Point2;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::path::{Path, PathBuf};

/// Stage's floorplans in the shared maps folder: name, file, metres per pixel (the size Stage's
/// worlds give them over the image's width).
pub const STAGE_FLOORPLANS: [(&str, &str, f64); 4] = [
    ("cave", "cave.png", 16.0 / 500.0),
    ("autolab", "autolab.png", 20.0 / 809.0),
    ("hospital", "hospital_section.png", 0.05),
    ("willow", "willow-full.pgm", 0.1),
];

/// How the benchmark is made.
#[derive(Debug, Clone)]
pub struct FloorplanBenchmarkOptions {
    /// Seed of the tours, the sensors' noise and the cell sizes.
    pub seed: u64,
    /// Robots (tours, maps) per floorplan.
    pub robots: usize,
    /// Each robot's odometry noise.
    pub odom_noise: OdometryNoise,
    /// Pairs of different buildings per floorplan.
    pub different_per_plan: usize,
    /// The merge engine's settings.
    pub align: AlignOptions,
}

/// A floorplan to tour.
#[derive(Debug, Clone)]
pub struct Floorplan {
    /// Its name in reports.
    pub name: String,
    /// The image.
    pub image: PathBuf,
    /// Metres per pixel.
    pub resolution: f64,
}

/// The Stage floorplans present in `dir`; an error naming the folder when none is.
pub fn floorplans_in(dir: &Path) -> Result<Vec<Floorplan>> {
    let found: Vec<Floorplan> = STAGE_FLOORPLANS
        .iter()
        .filter(|(_, file, _)| dir.join(file).is_file())
        .map(|(name, file, resolution)| Floorplan {
            name: name.to_string(),
            image: dir.join(file),
            resolution: *resolution,
        })
        .collect();
    if found.is_empty() {
        let names: Vec<&str> = STAGE_FLOORPLANS.iter().map(|f| f.1).collect();
        return Err(Error::bad_input(
            dir,
            format!("none of Stage's floorplans ({}) is here", names.join(", ")),
        ));
    }
    Ok(found)
}

/// How far (m) a planned path keeps from walls and unmapped space: the robot's radius (0.18 m)
/// and room for the waypoint controller to cut a corner.
const CLEARANCE_M: f32 = 0.45;
/// A leg's planned cost bounds (m, about its length): short legs turn the tour often, long ones
/// cross the building.
const LEG_M: (f32, f32) = (3.0, 15.0);
/// Longest straight segment between two waypoints (m).
const MAX_SEGMENT_M: f64 = 2.5;
/// Pixels at least this light are mapped free space (a SLAM map's unknown grey, 205, is not).
const KNOWN_FREE_LEVEL: u8 = 230;

/// A robot's planned tour: where it starts, facing where, and the waypoints it drives through.
#[derive(Debug, Clone)]
pub struct Tour {
    /// The start pose in the world frame.
    pub start: Pose2,
    /// The waypoints, in order.
    pub waypoints: Vec<Point2<f64>>,
    /// The planned length (m).
    pub length_m: f64,
}

/// Plans tours through the free space of one floorplan.
pub struct TourPlanner {
    geometry: GridGeometry,
    /// Distance (m) from each cell to the nearest wall or unmapped cell.
    clearance: Vec<f32>,
    /// The cells of the largest connected clear region, where every tour runs.
    region: Vec<usize>,
}

const NEIGHBOURS: [(isize, isize, f32); 8] = [
    (1, 0, 1.0),
    (-1, 0, 1.0),
    (0, 1, 1.0),
    (0, -1, 1.0),
    (1, 1, std::f32::consts::SQRT_2),
    (1, -1, std::f32::consts::SQRT_2),
    (-1, 1, std::f32::consts::SQRT_2),
    (-1, -1, std::f32::consts::SQRT_2),
];

impl TourPlanner {
    /// A planner over `free` (row 0 at the bottom): true where a robot may be.
    pub fn new(geometry: GridGeometry, free: &[bool]) -> Self {
        let (w, h) = (geometry.width(), geometry.height());
        let blocked: Vec<bool> = free.iter().map(|f| !f).collect();
        let res = geometry.resolution() as f32;
        let clearance: Vec<f32> = squared_distance_transform(w, h, &blocked)
            .into_iter()
            .map(|d| d.sqrt() * res)
            .collect();
        let mut planner = Self {
            geometry,
            clearance,
            region: Vec::new(),
        };
        planner.region = planner.largest_clear_region();
        planner
    }

    /// The planner of a floorplan image read as the simulator reads it, bounded as Stage bounds
    /// it, with unmapped grey kept out of the tours.
    pub fn of_image(image: &Path, resolution: f64) -> Result<Self> {
        let img = read_gray_image(image)?;
        let geometry = GridGeometry::new(resolution, Pose2::identity(), img.width, img.height)
            .ok_or_else(|| Error::bad_input(image, format!("bad resolution {resolution}")))?;
        let mut free = vec![false; geometry.len()];
        for row in 0..img.height {
            for col in 0..img.width {
                let inside = row > 0 && col > 0 && row + 1 < img.height && col + 1 < img.width;
                free[row * img.width + col] = inside
                    && img.value[(img.height - 1 - row) * img.width + col] >= KNOWN_FREE_LEVEL;
            }
        }
        Ok(Self::new(geometry, &free))
    }

    fn clear(&self, i: usize) -> bool {
        self.clearance[i] >= CLEARANCE_M
    }

    fn neighbours(&self, i: usize) -> impl Iterator<Item = (usize, f32)> + '_ {
        let (w, h) = (self.geometry.width(), self.geometry.height());
        let (c, r) = ((i % w) as isize, (i / w) as isize);
        NEIGHBOURS.iter().filter_map(move |&(dc, dr, len)| {
            let (nc, nr) = (c + dc, r + dr);
            (nc >= 0 && nr >= 0 && (nc as usize) < w && (nr as usize) < h)
                .then(|| (nr as usize * w + nc as usize, len))
        })
    }

    fn largest_clear_region(&self) -> Vec<usize> {
        let mut label = vec![u32::MAX; self.clearance.len()];
        let mut best: Vec<usize> = Vec::new();
        for seed in 0..label.len() {
            if label[seed] != u32::MAX || !self.clear(seed) {
                continue;
            }
            let mut members = vec![seed];
            label[seed] = seed as u32;
            let mut next = 0;
            while next < members.len() {
                let i = members[next];
                next += 1;
                for (j, _) in self.neighbours(i) {
                    if label[j] == u32::MAX && self.clear(j) {
                        label[j] = seed as u32;
                        members.push(j);
                    }
                }
            }
            if members.len() > best.len() {
                best = members;
            }
        }
        best
    }

    /// Area (m²) of the region the tours run in.
    pub fn region_area_m2(&self) -> f64 {
        self.region.len() as f64 * self.geometry.resolution().powi(2)
    }

    /// Path costs (about metres, more near walls so that paths keep to the middle) from `from`
    /// to every clear cell within `max_cost`, and each reached cell's predecessor.
    fn paths_from(&self, from: usize, max_cost: f32) -> (Vec<f32>, Vec<u32>) {
        let res = self.geometry.resolution() as f32;
        let mut cost = vec![f32::INFINITY; self.clearance.len()];
        let mut parent = vec![u32::MAX; self.clearance.len()];
        let mut heap = BinaryHeap::new();
        cost[from] = 0.0;
        // Non-negative floats order as their bit patterns.
        heap.push(Reverse((0f32.to_bits(), from as u32)));
        while let Some(Reverse((bits, i))) = heap.pop() {
            let (d, i) = (f32::from_bits(bits), i as usize);
            if d > cost[i] {
                continue;
            }
            for (j, len) in self.neighbours(i) {
                if !self.clear(j) {
                    continue;
                }
                let step = len * res * (1.0 + 0.3 / self.clearance[j]);
                let nd = d + step;
                if nd < cost[j] && nd <= max_cost {
                    cost[j] = nd;
                    parent[j] = i as u32;
                    heap.push(Reverse((nd.to_bits(), j as u32)));
                }
            }
        }
        (cost, parent)
    }

    fn point(&self, i: usize) -> Point2<f64> {
        let (c, r) = self.geometry.col_row(i);
        self.geometry.cell_center(c, r)
    }

    /// Whether the straight segment between two cells keeps clear of walls (a little closer
    /// than a planned path may come: the path's own cells are clear).
    fn segment_clear(&self, a: usize, b: usize) -> bool {
        let (pa, pb) = (self.point(a), self.point(b));
        let steps = ((pb - pa).norm() / (0.5 * self.geometry.resolution())).ceil() as usize;
        (0..=steps).all(|k| {
            let p = pa + (pb - pa) * (k as f64 / steps.max(1) as f64);
            self.geometry.cell_of(&p).is_some_and(|(c, r)| {
                self.clearance[self.geometry.index(c, r)] >= 0.8 * CLEARANCE_M
            })
        })
    }

    /// A tour of about `length_m` metres, starting within 2 m of `near` when given (anywhere
    /// otherwise), or `None` when the floorplan has no clear region with room for a leg.
    pub fn tour(
        &self,
        length_m: f64,
        near: Option<Point2<f64>>,
        rng: &mut ChaCha8Rng,
    ) -> Option<Tour> {
        let close: Vec<usize> = match near {
            Some(p) => self
                .region
                .iter()
                .copied()
                .filter(|&i| (self.point(i) - p).norm() <= 2.0)
                .collect(),
            None => Vec::new(),
        };
        let pool = if close.is_empty() {
            &self.region
        } else {
            &close
        };
        if pool.is_empty() {
            return None;
        }
        let start = pool[rng.random_range(0..pool.len())];
        let heading = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        let mut cells = vec![start];
        let mut length = 0.0;
        while length < length_m {
            let here = *cells.last().expect("the start");
            let (cost, parent) = self.paths_from(here, LEG_M.1);
            let goals: Vec<usize> = (0..cost.len())
                .filter(|&i| cost[i] >= LEG_M.0 && cost[i] <= LEG_M.1)
                .collect();
            if goals.is_empty() {
                break;
            }
            let goal = goals[rng.random_range(0..goals.len())];
            let mut leg = vec![goal];
            while let Some(&i) = leg.last()
                && parent[i] != u32::MAX
            {
                leg.push(parent[i] as usize);
            }
            leg.pop(); // `here`, already in the tour
            leg.reverse();
            length += leg
                .iter()
                .zip(std::iter::once(&here).chain(leg.iter()))
                .map(|(b, a)| (self.point(*b) - self.point(*a)).norm())
                .sum::<f64>();
            cells.extend(leg);
        }
        let waypoints = self.simplified(&cells);
        // A region with no goal a leg away is too small to tour.
        (!waypoints.is_empty()).then(|| Tour {
            start: pose(self.point(start).x, self.point(start).y, heading),
            waypoints,
            length_m: length,
        })
    }

    /// The path's cells as few waypoints: from each waypoint, the farthest later cell in clear
    /// sight and within [`MAX_SEGMENT_M`].
    fn simplified(&self, cells: &[usize]) -> Vec<Point2<f64>> {
        let mut out = Vec::new();
        let mut i = 0;
        while i + 1 < cells.len() {
            let mut j = i + 1;
            for k in i + 2..cells.len() {
                if (self.point(cells[k]) - self.point(cells[i])).norm() > MAX_SEGMENT_M
                    || !self.segment_clear(cells[i], cells[k])
                {
                    break;
                }
                j = k;
            }
            out.push(self.point(cells[j]));
            i = j;
        }
        out
    }
}

/// The tour as a teleop script of waypoints, each with time to spare.
fn script_of(tour: &Tour, v_max: f64) -> Vec<ScriptStep> {
    let mut from = Point2::from(tour.start.translation.vector);
    tour.waypoints
        .iter()
        .map(|p| {
            let leg = (p - from).norm();
            from = *p;
            ScriptStep::Goto {
                x: p.x,
                y: p.y,
                tolerance: 0.1,
                timeout: 10.0 + 3.0 * leg / v_max,
            }
        })
        .collect()
}

/// One robot's drive of `tour` in `world`, alone, mapped by its own SLAM at `resolution` with
/// its own noise (`seed`).
fn drive(
    plan: &Floorplan,
    world: &World,
    tour: &Tour,
    index: usize,
    resolution: f64,
    options: &FloorplanBenchmarkOptions,
    seed: u64,
) -> Result<PieceMap> {
    let slam_spec = SlamSpec {
        resolution,
        ..SlamSpec::default()
    };
    let limits = crate::scenario::DriveLimits::default();
    let robot = RobotSpec {
        name: format!("robot_{index}"),
        start: tour.start,
        radius: 0.18,
        limits,
        lidar: Default::default(),
        odometry: options.odom_noise,
        slam: slam_spec,
        fiducial: None,
        script: script_of(tour, limits.v_max),
    };
    let scenario = Scenario {
        path: plan.image.clone(),
        name: plan.name.clone(),
        world: WorldSpec {
            image: plan.image.clone(),
            resolution: plan.resolution,
            origin: [0.0, 0.0],
            stage_floorplan: None,
            boxes: Vec::new(),
        },
        dt: 0.1,
        duration: None,
        seed,
        robots: vec![robot.clone()],
        builtin: false,
        global_resolution: resolution,
        exchange: ExchangeSpec::default(),
    };
    let end = scenario.script_end();
    let mut sim = Simulation::new(&scenario, world)?;
    let mut slam = GridSlam::new(
        SlamOptions::from_spec(&slam_spec),
        BeamLayout::of_lidar(&robot.lidar),
    );
    let (mut trajectory, mut reference) = (Vec::new(), Vec::new());
    while !sim.scripts_finished() && sim.time() < end {
        let truth = sim.truth(0).pose;
        for reading in sim.step() {
            trajectory.push(slam.process(reading.time, &reading.odometry, &reading.ranges, None));
            reference.push(truth);
        }
    }
    let map = slam
        .map()
        .ok_or_else(|| Error::bad_input(&plan.image, "a tour took no scan"))?
        .cropped(1);
    let (frame_in_log, fit_residual_m) =
        fit_frame(&trajectory, &reference, ReferenceHeadings::Exact, None);
    Ok(PieceMap {
        building: plan.name.clone(),
        index,
        scans: (0, trajectory.len()),
        map,
        trajectory,
        reference,
        frame_in_log,
        fit_residual_m,
    })
}

/// The maps of `options.robots` robots on tours of `plan`.
pub fn maps_of(plan: &Floorplan, options: &FloorplanBenchmarkOptions) -> Result<Vec<PieceMap>> {
    let world = World::load(&plan.image, plan.resolution, [0.0, 0.0])?.with_boundary();
    let planner = TourPlanner::of_image(&plan.image, plan.resolution)?;
    // Seeded by the floorplan's name: another floorplan in the folder changes no tour.
    let mut rng =
        ChaCha8Rng::seed_from_u64(options.seed.wrapping_mul(7_000_003) ^ fnv1a(&plan.name));
    // A tour covers 1.5 to 3 times the side of a square of the region's area: in a 16 m cave
    // 20-40 m, in Willow Garage's floor 60-120 m, so that tours overlap more or less by chance.
    let side = planner.region_area_m2().sqrt();
    let mut specs: Vec<(usize, Tour, f64, u64)> = Vec::new();
    for index in 0..options.robots {
        let length = rng.random_range(1.5..3.0) * side;
        // Half the robots set out from somewhere a teammate passed, so that some pairs share
        // much and others little.
        let near = (index > 0 && rng.random_bool(0.5)).then(|| {
            let earlier = &specs[rng.random_range(0..specs.len())].1;
            earlier.waypoints[rng.random_range(0..earlier.waypoints.len())]
        });
        let tour = planner
            .tour(length, near, &mut rng)
            .ok_or_else(|| Error::bad_input(&plan.image, "no free space clear enough to tour"))?;
        let resolution = if rng.random_bool(0.6) { 0.05 } else { 0.1 };
        specs.push((index, tour, resolution, rng.random::<u64>()));
    }
    crate::parallel::map(&specs, |(index, tour, resolution, seed)| {
        drive(plan, &world, tour, *index, *resolution, options, *seed)
    })
    .into_iter()
    .collect()
}

/// Every robot's map of every floorplan and every case: the pairs of each floorplan's maps, and
/// `different_per_plan` pairs of maps of a floorplan and of another.
pub fn build(
    plans: &[Floorplan],
    options: &FloorplanBenchmarkOptions,
) -> Result<(Vec<PieceMap>, Vec<RealCase>)> {
    let floorplans = plans
        .iter()
        .map(|plan| maps_of(plan, options))
        .collect::<Result<Vec<_>>>()?;
    Ok(cases_of_buildings(
        floorplans,
        ReferenceHeadings::Exact,
        options.different_per_plan,
        options.seed,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 20 × 10 m floor of two rooms joined by a 1.2 m door, at 0.05 m.
    fn two_rooms() -> (GridGeometry, Vec<bool>) {
        let g = GridGeometry::new(0.05, Pose2::identity(), 400, 200).unwrap();
        let mut free = vec![false; g.len()];
        for row in 2..198 {
            for col in 2..398 {
                let door = (88..112).contains(&row);
                free[g.index(col, row)] = !(199..201).contains(&col) || door;
            }
        }
        (g, free)
    }

    #[test]
    fn tours_keep_clear_of_walls_and_reach_both_rooms() {
        let (g, free) = two_rooms();
        let planner = TourPlanner::new(g, &free);
        let mut rooms_seen = [0usize; 2];
        for seed in 0..8 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let tour = planner.tour(60.0, None, &mut rng).expect("a clear region");
            assert!(tour.length_m >= 60.0, "seed {seed}: {} m", tour.length_m);
            let mut from = Point2::from(tour.start.translation.vector);
            for p in &tour.waypoints {
                assert!((p - from).norm() <= MAX_SEGMENT_M + 0.1);
                // Every point of every segment keeps 0.3 m from the walls.
                for k in 0..=50 {
                    let q = from + (p - from) * (k as f64 / 50.0);
                    let (c, r) = g.cell_of(&q).unwrap();
                    let near_wall = (-7..=7).any(|dc: isize| {
                        (-7..=7).any(|dr: isize| {
                            let (cc, rr) = ((c as isize + dc) as usize, (r as isize + dr) as usize);
                            (g.cell_center(cc, rr) - q).norm() < 0.3 && !free[g.index(cc, rr)]
                        })
                    });
                    assert!(
                        !near_wall,
                        "seed {seed}: ({:.2}, {:.2}) near a wall",
                        q.x, q.y
                    );
                }
                rooms_seen[usize::from(p.x > 10.0)] += 1;
                from = *p;
            }
        }
        assert!(rooms_seen.iter().all(|&n| n > 0), "{rooms_seen:?}");
    }

    #[test]
    fn unmapped_space_is_not_toured_and_a_floor_without_room_has_no_tour() {
        let (g, free) = two_rooms();
        let no_tour = |free: &[bool]| {
            TourPlanner::new(g, free)
                .tour(10.0, None, &mut ChaCha8Rng::seed_from_u64(1))
                .is_none()
        };
        // 0.4 m high: nowhere 0.45 m from its edges.
        let narrow: Vec<bool> = (0..g.len())
            .map(|i| free[i] && g.col_row(i).1 < 10)
            .collect();
        assert!(no_tour(&narrow));
        // Clear, but 2 m across: no goal lies a leg (3 m) away.
        let closet: Vec<bool> = (0..g.len())
            .map(|i| {
                let (c, r) = g.col_row(i);
                (60..100).contains(&c) && (60..100).contains(&r)
            })
            .collect();
        assert!(TourPlanner::new(g, &closet).region_area_m2() > 0.5);
        assert!(no_tour(&closet));
    }
}
