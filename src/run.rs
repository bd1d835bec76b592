//! The headless run: a scenario simulated to its end, with every output written atomically into
//! the output directory (truth map, trajectories, scan log, report).

use crate::error::{Error, Result};
use crate::grid::{MapServerMap, OccupancyGrid};
use crate::io::atomic::{StagedDir, write_json};
use crate::io::scan_log::{self, LogLidar};
use crate::io::trajectory_csv;
use crate::pose::{Pose2, xy_theta};
use crate::scenario::{Scenario, builtin};
use crate::score::{
    AbsoluteError, MapScore, RelativeError, absolute_error, relative_error, score_map,
};
use crate::sim::Simulation;
use crate::slam::{BeamLayout, GridSlam, SlamOptions};
use serde::Serialize;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::time::Instant;

/// How to run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Output directory (replaced at the end of a successful run).
    pub out: PathBuf,
    /// Overrides the scenario's seed.
    pub seed: Option<u64>,
    /// Overrides the scenario's duration (s).
    pub duration: Option<f64>,
    /// Draw a progress bar on stderr.
    pub progress: bool,
}

/// A pose in a JSON output: metres and radians.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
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

/// Per-robot lines of the report.
#[derive(Debug, Clone, Serialize)]
pub struct RobotReport {
    /// Name.
    pub name: String,
    /// True start pose in the world frame (the pose of the robot's odometry and map frame).
    pub start_pose_world: JsonPose,
    /// True final pose in the world frame.
    pub final_pose_world: JsonPose,
    /// Final odometry pose in the robot's odometry frame.
    pub final_pose_odometry: JsonPose,
    /// Distance travelled (m).
    pub distance_m: f64,
    /// Contacts with walls or robots.
    pub collisions: u32,
    /// Scans taken.
    pub scans: u64,
    /// The robot's own map (`robots/<name>/map.yaml`) against the truth, placed by the true start pose.
    pub map: MapScore,
    /// Its SLAM trajectory against the truth.
    pub slam: SlamReport,
}

/// How well a robot's SLAM tracked its pose (all in the robot's map frame).
#[derive(Debug, Clone, Serialize)]
pub struct SlamReport {
    /// ATE of the SLAM poses.
    pub ate: Option<AbsoluteError>,
    /// ATE of odometry alone, for comparison.
    pub odometry_ate: Option<AbsoluteError>,
    /// RPE (Kümmerle et al. 2009) over 1 m of travel.
    pub rpe_1m: Option<RelativeError>,
    /// Share of scans whose match was accepted.
    pub matched_share: f64,
    /// Map size in cells.
    pub map_width: usize,
    /// Map size in cells.
    pub map_height: usize,
    /// Map cell size (m).
    pub map_resolution: f64,
}

/// The world's lines of the report.
#[derive(Debug, Clone, Serialize)]
pub struct WorldReport {
    /// The image it was read from.
    pub image: String,
    /// Metres per pixel.
    pub resolution: f64,
    /// Pixels.
    pub width: usize,
    /// Pixels.
    pub height: usize,
}

/// `report.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// Scenario name.
    pub scenario: String,
    /// Scenario file.
    pub scenario_file: String,
    /// Seed used.
    pub seed: u64,
    /// Time step (s).
    pub dt: f64,
    /// Steps simulated.
    pub steps: u64,
    /// Simulated seconds.
    pub sim_seconds: f64,
    /// Wall-clock seconds of the simulation loop.
    pub wall_seconds: f64,
    /// sim_seconds / wall_seconds.
    pub realtime_factor: f64,
    /// Wall-clock seconds spent in SLAM (part of wall_seconds).
    pub slam_seconds: f64,
    /// The world.
    pub world: WorldReport,
    /// The robots.
    pub robots: Vec<RobotReport>,
    /// The global map (`global.yaml`): every robot's final map merged by the merge engine, in
    /// the first robot's map frame.
    pub global: GlobalReport,
    /// Every pair of robots' final maps: what the merge engine found, against the truth.
    pub merges: Vec<MergeLine>,
}

/// The global map's lines of the report.
#[derive(Debug, Clone, Serialize)]
pub struct GlobalReport {
    /// The robots whose maps joined.
    pub merged: Vec<String>,
    /// Cell size (m).
    pub resolution: f64,
    /// Cells.
    pub width: usize,
    /// Cells.
    pub height: usize,
    /// Against the truth, placed by the first robot's true start pose.
    pub map: MapScore,
}

/// One pair of robots' maps.
#[derive(Debug, Clone, Serialize)]
pub struct MergeLine {
    /// First robot (the reference frame of the pair).
    pub a: String,
    /// Second robot.
    pub b: String,
    /// `aligned`, `ambiguous` or `rejected`.
    pub status: crate::merge::AlignStatus,
    /// In a sentence.
    pub reason: String,
    /// The transform found (pose of b's map frame in a's), if aligned.
    pub found: Option<JsonPose>,
    /// The true transform (from the true start poses).
    pub truth: JsonPose,
    /// Rotation error of the transform found (degrees).
    pub rotation_error_deg: Option<f64>,
    /// Translation error (m).
    pub translation_error_m: Option<f64>,
    /// Acceptance index of the best hypothesis.
    pub acceptance: Option<f64>,
    /// Cells known in both.
    pub overlap_cells: Option<usize>,
    /// Alignment time (ms).
    pub millis: f64,
}

/// Runs `scenario` to its end and writes its outputs; returns the report.
pub fn run(mut scenario: Scenario, opts: &RunOptions) -> Result<Report> {
    if let Some(seed) = opts.seed {
        scenario.seed = seed;
    }
    if let Some(d) = opts.duration {
        if !(d.is_finite() && d > 0.0) {
            return Err(Error::bad_input(
                "--duration",
                format!("must be a positive number of seconds, found {d}"),
            ));
        }
        scenario.duration = Some(d);
    }
    let world = builtin::load_world(&scenario)?;
    let mut sim = Simulation::new(&scenario, &world)?;
    let (end, stop_when_scripts_end) = match scenario.duration {
        Some(d) => (d, false),
        None => {
            let end = scenario.script_end();
            if end <= 0.0 {
                return Err(Error::bad_input(
                    &scenario.path,
                    "duration: no robot has a script, so the run needs a `duration` (or --duration)",
                ));
            }
            (end, true)
        }
    };
    let total_steps = (end / scenario.dt).round().max(1.0) as u64;

    let staged = StagedDir::new(&opts.out, "report.json")?;
    let out = |name: &str| -> Result<(PathBuf, BufWriter<std::fs::File>)> {
        let p = staged.path(name)?;
        let f = std::fs::File::create(&p).map_err(|e| Error::output(&p, e))?;
        Ok((p, BufWriter::with_capacity(1 << 20, f)))
    };
    let (traj_path, mut traj) = out("trajectories.csv")?;
    let (scan_path, mut scans) = out("scans.log")?;
    let io_err = |p: &PathBuf| {
        let p = p.clone();
        move |e: std::io::Error| Error::output(&p, e)
    };
    writeln!(
        traj,
        "time,robot,true_x,true_y,true_theta,odom_x,odom_y,odom_theta"
    )
    .map_err(io_err(&traj_path))?;
    let names: Vec<String> = scenario.robots.iter().map(|r| r.name.clone()).collect();
    let lidars: Vec<LogLidar> = scenario
        .robots
        .iter()
        .map(|r| {
            let (first_bearing, increment) = r.lidar.beam_angles();
            LogLidar {
                robot: r.name.clone(),
                beams: r.lidar.beams,
                first_bearing,
                increment,
                max_range: r.lidar.max_range,
            }
        })
        .collect();
    scan_log::write_header(&mut scans, &lidars).map_err(io_err(&scan_path))?;

    let mut slams: Vec<GridSlam> = scenario
        .robots
        .iter()
        .map(|r| {
            let (first_bearing, increment) = r.lidar.beam_angles();
            GridSlam::new(
                SlamOptions::from_spec(&r.slam),
                BeamLayout {
                    first_bearing,
                    increment,
                    max_range: r.lidar.max_range,
                },
            )
        })
        .collect();
    // True and odometry poses at each scan, in the robot's map frame (its start pose).
    let mut truth_at_scans: Vec<Vec<Pose2>> = vec![Vec::new(); names.len()];
    let mut odometry_at_scans: Vec<Vec<Pose2>> = vec![Vec::new(); names.len()];
    let mut slam_seconds = 0.0;
    let mut true_paths: Vec<Vec<Pose2>> = vec![Vec::new(); names.len()];

    let bar = progress_bar(opts.progress, total_steps);
    let mut scan_counts = vec![0u64; names.len()];
    let started = Instant::now();
    write_truth_rows(&mut traj, &sim).map_err(io_err(&traj_path))?;
    for step in 0..total_steps {
        // Scans are taken at the start of a step: the truth they are scored against is this one.
        let truth_now: Vec<Pose2> = (0..sim.robot_count()).map(|i| sim.truth(i).pose).collect();
        for reading in sim.step() {
            let i = reading.robot;
            scan_counts[i] += 1;
            scan_log::write_scan(&mut scans, &names[i], &reading).map_err(io_err(&scan_path))?;
            let start = sim.robot_spec(i).start;
            truth_at_scans[i].push(start.inverse() * truth_now[i]);
            true_paths[i].push(truth_now[i]);
            odometry_at_scans[i].push(reading.odometry);
            let t = Instant::now();
            slams[i].process(reading.time, &reading.odometry, &reading.ranges, None);
            slam_seconds += t.elapsed().as_secs_f64();
        }
        write_truth_rows(&mut traj, &sim).map_err(io_err(&traj_path))?;
        if step % 64 == 0 {
            bar.set_position(step);
        }
        if stop_when_scripts_end && sim.scripts_finished() {
            break;
        }
    }
    let wall_seconds = started.elapsed().as_secs_f64();
    bar.finish_and_clear();
    traj.flush().map_err(io_err(&traj_path))?;
    scans.flush().map_err(io_err(&scan_path))?;

    let truth = world.to_map();
    truth.save(&staged.path("truth.yaml")?, None)?;
    let truth_grid = truth.to_occupancy();
    let mut robot_maps = Vec::with_capacity(slams.len());
    for (i, slam) in slams.iter().enumerate() {
        let dir = format!("robots/{}", names[i]);
        std::fs::create_dir_all(staged.path(&dir)?)
            .map_err(|e| Error::output(staged.path(&dir).unwrap_or_default(), e))?;
        let map = match slam.map() {
            Some(m) => m.clone(),
            None => OccupancyGrid::new(
                crate::grid::GridGeometry::new(slam.options().resolution, Pose2::identity(), 1, 1)
                    .expect("a positive resolution"),
            ),
        };
        MapServerMap::from_occupancy(&map).save(&staged.path(format!("{dir}/map.yaml"))?, None)?;
        trajectory_csv::write(
            &staged.path(format!("{dir}/trajectory.csv"))?,
            slam.trajectory(),
        )?;
        robot_maps.push(map);
    }
    write_pictures(
        &staged,
        &names,
        &slams,
        &robot_maps,
        &truth_grid,
        &sim,
        &true_paths,
    )?;
    let starts: Vec<Pose2> = (0..names.len()).map(|i| sim.robot_spec(i).start).collect();
    let (global, merges) = merge_robot_maps(
        &staged,
        &names,
        &slams,
        &robot_maps,
        &truth_grid,
        &starts,
        scenario.global_resolution,
    )?;
    let sim_seconds = sim.time();
    let report = Report {
        scenario: scenario.name.clone(),
        scenario_file: scenario.path.display().to_string(),
        seed: scenario.seed,
        dt: scenario.dt,
        steps: (sim_seconds / scenario.dt).round() as u64,
        sim_seconds,
        wall_seconds,
        realtime_factor: sim_seconds / wall_seconds.max(1e-9),
        slam_seconds,
        world: WorldReport {
            image: scenario.world.image.display().to_string(),
            resolution: world.geometry().resolution(),
            width: world.geometry().width(),
            height: world.geometry().height(),
        },
        robots: (0..sim.robot_count())
            .map(|i| {
                let t = sim.truth(i);
                RobotReport {
                    name: t.name,
                    start_pose_world: JsonPose::from(&sim.robot_spec(i).start),
                    final_pose_world: JsonPose::from(&t.pose),
                    final_pose_odometry: JsonPose::from(&t.odometry),
                    distance_m: t.distance,
                    collisions: t.collisions,
                    scans: scan_counts[i],
                    map: score_map(&robot_maps[i], &sim.robot_spec(i).start, &truth_grid),
                    slam: slam_report(&slams[i], &truth_at_scans[i], &odometry_at_scans[i]),
                }
            })
            .collect(),
        global,
        merges,
    };
    write_json(&staged.path("report.json")?, &report)?;
    staged.commit()?;
    Ok(report)
}

/// `pictures/`: each robot's map with its SLAM trajectory, each map over the truth, and the truth
/// with every robot's true trajectory.
fn write_pictures(
    staged: &StagedDir,
    names: &[String],
    slams: &[GridSlam],
    maps: &[OccupancyGrid],
    truth: &OccupancyGrid,
    sim: &Simulation,
    true_paths: &[Vec<Pose2>],
) -> Result<()> {
    use crate::pictures::{Picture, ROBOT_COLOURS, save_png};
    let dir = staged.path("pictures")?;
    std::fs::create_dir_all(&dir).map_err(|e| Error::output(&dir, e))?;
    for (i, name) in names.iter().enumerate() {
        let colour = ROBOT_COLOURS[i % ROBOT_COLOURS.len()];
        let poses: Vec<Pose2> = slams[i].trajectory().iter().map(|p| p.pose).collect();
        let mut p = Picture::new(crate::pictures::known_part(&maps[i], 10));
        p.map(&maps[i], &Pose2::identity())
            .trajectory(&poses, colour, &format!("{name} slam"));
        save_png(
            &p.finish(&format!("{name}: own map, own frame")),
            &dir.join(format!("{name}_map.png")),
        )?;
        let mut p = Picture::new(*truth.geometry());
        p.comparison(&maps[i], &sim.robot_spec(i).start, truth, 1.0);
        save_png(
            &p.finish(&format!("{name}: map over the truth (1 cell tolerance)")),
            &dir.join(format!("{name}_vs_truth.png")),
        )?;
    }
    let mut p = Picture::new(*truth.geometry());
    p.map(truth, &Pose2::identity());
    for (i, name) in names.iter().enumerate() {
        p.trajectory(&true_paths[i], ROBOT_COLOURS[i % ROBOT_COLOURS.len()], name);
    }
    save_png(
        &p.finish("truth with true trajectories"),
        &dir.join("truth_trajectories.png"),
    )
}

/// The robots' final maps merged by the merge engine: `global.yaml`, `pictures/global.png`, and
/// the report's `global` and `merges`.
fn merge_robot_maps(
    staged: &StagedDir,
    names: &[String],
    slams: &[GridSlam],
    maps: &[OccupancyGrid],
    truth: &OccupancyGrid,
    starts: &[Pose2],
    resolution: f64,
) -> Result<(GlobalReport, Vec<MergeLine>)> {
    use crate::merge::command::merge_maps;
    use crate::merge::{AlignOptions, FusionRule};
    use crate::pictures::{Picture, ROBOT_COLOURS, save_png};
    use crate::score::transform_error;
    let outcome = merge_maps(
        maps,
        &AlignOptions::default(),
        resolution,
        FusionRule::Max,
        &[],
    )?;
    MapServerMap::from_occupancy(&outcome.fused).save(&staged.path("global.yaml")?, None)?;
    let merges = outcome
        .alignments
        .iter()
        .map(|((a, b), al, millis)| {
            let truth_t = starts[*a].inverse() * starts[*b];
            let found = al.transform();
            let errors = found.map(|f| transform_error(&f, &truth_t));
            MergeLine {
                a: names[*a].clone(),
                b: names[*b].clone(),
                status: al.status,
                reason: al.reason.clone(),
                found: found.as_ref().map(JsonPose::from),
                truth: JsonPose::from(&truth_t),
                rotation_error_deg: errors.map(|e| e.0),
                translation_error_m: errors.map(|e| e.1),
                acceptance: al.hypotheses.first().map(|h| h.acceptance),
                overlap_cells: al.hypotheses.first().map(|h| h.overlap_cells),
                millis: *millis,
            }
        })
        .collect();
    let mut p = Picture::new(crate::pictures::known_part(&outcome.fused, 20));
    p.map(&outcome.fused, &Pose2::identity());
    for (i, name) in names.iter().enumerate() {
        if let Some(placed) = outcome.joined.poses[i] {
            let poses: Vec<Pose2> = slams[i]
                .trajectory()
                .iter()
                .map(|t| placed * t.pose)
                .collect();
            p.trajectory(&poses, ROBOT_COLOURS[i % ROBOT_COLOURS.len()], name);
        }
    }
    let dir = staged.path("pictures")?;
    save_png(
        &p.finish(&format!(
            "global map at {resolution} m, frame of {}",
            names[0]
        )),
        &dir.join("global.png"),
    )?;
    let g = *outcome.fused.geometry();
    let global = GlobalReport {
        merged: names
            .iter()
            .zip(&outcome.joined.poses)
            .filter(|(_, p)| p.is_some())
            .map(|(n, _)| n.clone())
            .collect(),
        resolution: g.resolution(),
        width: g.width(),
        height: g.height(),
        map: score_map(&outcome.fused, &starts[0], truth),
    };
    Ok((global, merges))
}

fn slam_report(slam: &GridSlam, truth: &[Pose2], odometry: &[Pose2]) -> SlamReport {
    let estimate: Vec<Pose2> = slam.trajectory().iter().map(|p| p.pose).collect();
    let matched = slam
        .trajectory()
        .iter()
        .filter(|p| p.score.is_some())
        .count();
    let (w, h, res) = slam.map().map_or((0, 0, slam.options().resolution), |m| {
        let g = m.geometry();
        (g.width(), g.height(), g.resolution())
    });
    SlamReport {
        ate: absolute_error(&estimate, truth),
        odometry_ate: absolute_error(odometry, truth),
        rpe_1m: relative_error(&estimate, truth, 1.0),
        matched_share: matched as f64 / estimate.len().max(1) as f64,
        map_width: w,
        map_height: h,
        map_resolution: res,
    }
}

fn write_truth_rows(out: &mut impl Write, sim: &Simulation) -> std::io::Result<()> {
    for i in 0..sim.robot_count() {
        let t = sim.truth(i);
        let (x, y, th) = xy_theta(&t.pose);
        let (ox, oy, oth) = xy_theta(&t.odometry);
        writeln!(
            out,
            "{:.4},{},{x:.6},{y:.6},{th:.6},{ox:.6},{oy:.6},{oth:.6}",
            sim.time(),
            t.name
        )?;
    }
    Ok(())
}

fn progress_bar(visible: bool, steps: u64) -> indicatif::ProgressBar {
    if !visible {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::with_draw_target(
        Some(steps),
        indicatif::ProgressDrawTarget::stderr(),
    );
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} simulating [{bar:40}] {percent:>3}% {pos}/{len} steps, eta {eta}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    bar
}
