//! `mrmap slam LOG`: grid SLAM on a recorded log, without the simulator. Reads rosbag2 bags (MCAP
//! or SQLite3), mrmap scan logs (what `mrmap run` writes) and CARMEN logs, plain or gzip. With `--odom-noise` the log's poses are
//! perturbed by the odometry motion model before SLAM sees them, so that the result can be measured
//! against the log's own poses (which, in the "corrected" public logs, are reference poses).
//!
//! The map frame is the frame of the log's poses (its first pose is the first SLAM pose), so the
//! SLAM trajectory and the log's poses compare directly.

use crate::error::{Error, Result};
use crate::grid::{MapServerMap, OccupancyGrid};
use crate::io::atomic::{StagedDir, write_json};
use crate::io::limits::ReadLimits;
use crate::io::{carmen, scan_log, trajectory_csv};
use crate::pictures::{Picture, ROBOT_COLOURS, known_part};
use crate::pose::Pose2;
use crate::pose::{pose, position};
use crate::ros2::{Bag, BagTopics, OdometrySource, is_bag, read_scans};
use crate::scenario::OdometryNoise;
use crate::score::{
    AbsoluteError, Consistency, ConsistencyOptions, NeighbourFit, NeighbourOptions, RelativeError,
    absolute_error, aligned_absolute_error, cross_pass_consistency, neighbour_fit, relative_error,
    summarise_neighbour_fit,
};
use crate::sim::odometry::{decompose_motion, sample_motion};
use crate::slam::loop_closure::{BackEndStats, Closure};
use crate::slam::{BeamLayout, GridSlam, SlamOptions};
use nalgebra::{Point2, Vector2};
use rand::SeedableRng;
use serde::Serialize;
use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// How to replay.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// Output directory (replaced when the replay succeeds).
    pub out: PathBuf,
    /// Which robot of a multi-robot mrmap log; default the first.
    pub robot: Option<String>,
    /// Perturb the log's poses with this motion-model noise.
    pub odom_noise: Option<OdometryNoise>,
    /// Seed of the perturbation.
    pub seed: u64,
    /// SLAM options (resolution and the rest).
    pub slam: SlamOptions,
    /// Readings at or beyond this are no return (m); default the log's (mrmap, ROBOTLASER1) or
    /// 81.8 m (FLASER: the SICK LMS's 81.83 m means no return).
    pub max_range: Option<f64>,
    /// What the log may cost to read (its bytes unpacked, each line's).
    pub limits: ReadLimits,
    /// For a rosbag2 bag: which topics hold the scans and the odometry.
    pub bag: BagTopics,
}

/// A log in the form SLAM takes.
#[derive(Debug, Clone)]
pub struct Recording {
    /// `mrmap` or `carmen`.
    pub format: &'static str,
    /// The robot replayed.
    pub robot: String,
    /// The beams.
    pub layout: BeamLayout,
    /// (time, pose, ranges) per scan.
    pub scans: Vec<(f64, Pose2, Vec<f32>)>,
    /// The poses SLAM is measured against, when the log holds them apart from the odometry (a
    /// bag's ground truth); otherwise the scans' own poses are.
    pub reference: Option<Vec<Pose2>>,
    /// Where scans and odometry came from, when the log has several choices (a bag's topics).
    pub source: Option<String>,
}

/// `slam.json`.
#[derive(Debug, Clone, Serialize)]
pub struct ReplayReport {
    /// The log read.
    pub log: String,
    /// `mrmap`, `carmen` or `rosbag2`.
    pub format: &'static str,
    /// The robot replayed.
    pub robot: String,
    /// For a bag: the topics read (scans, odometry).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub source: Option<String>,
    /// Scans processed.
    pub scans: usize,
    /// Motion-model noise added to the log's poses, as [α1, α2, α3, α4].
    pub odom_noise: Option<[f64; 4]>,
    /// Seed of that noise.
    pub seed: u64,
    /// Map cell size (m).
    pub resolution: f64,
    /// Map size (cells).
    pub map_width: usize,
    /// Map size (cells).
    pub map_height: usize,
    /// Wall-clock seconds of SLAM.
    pub wall_seconds: f64,
    /// Mean milliseconds per scan.
    pub ms_per_scan: f64,
    /// SLAM poses against the log's poses.
    pub ate: Option<AbsoluteError>,
    /// The ATE after the rigid motion that best lays the trajectory on the reference (the TUM
    /// benchmark's): what is left once a turn of the whole map about its start is forgiven.
    pub ate_aligned: Option<AbsoluteError>,
    /// RPE over 1 m of travel (Kümmerle et al. 2009), SLAM against the log's poses.
    pub rpe_1m: Option<RelativeError>,
    /// The (perturbed) odometry SLAM was given, against the log's poses.
    pub odometry_ate: Option<AbsoluteError>,
    /// Its RPE over 1 m.
    pub odometry_rpe_1m: Option<RelativeError>,
    /// How well the scans of different passes agree at the SLAM's poses, and at the log's
    /// poses: no reference needed (absent when the log never comes back to a place).
    pub consistency: Option<ConsistencyReport>,
    /// How well each scan lies on the scans just before and after it, at the SLAM's poses and at
    /// the reference's: a local error against the reference that its own scans do not bear out
    /// is the reference's (absent when no scan sees what its neighbours see).
    pub neighbours: Option<NeighbourReport>,
    /// What the back end did (absent with `--no-loop-closure`).
    pub loop_closure: Option<BackEndStats>,
    /// The loop closures kept: the closing scan and the first scan of the submap it matched
    /// (indices into `trajectory.csv`).
    pub closures: Vec<Closure>,
}

/// `slam.json`'s `consistency`.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ConsistencyReport {
    /// At the SLAM's poses.
    pub slam: Consistency,
    /// At the reference's (the log's own poses, or a bag's ground truth).
    pub reference: Option<Consistency>,
}

/// `slam.json`'s `neighbours`.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct NeighbourReport {
    /// At the SLAM's poses.
    pub slam: NeighbourFit,
    /// At the reference's.
    pub reference: Option<NeighbourFit>,
    /// Share of the scans with a figure at both poses whose returns lie closer to their
    /// neighbours' at the SLAM's pose than at the reference's (ties count half).
    pub slam_closer_share: Option<f64>,
}

impl NeighbourReport {
    /// The report of `returns` at `estimate` and at `reference`.
    fn of(estimate: &[Pose2], reference: &[Pose2], returns: &[Vec<Point2<f64>>]) -> Option<Self> {
        let options = NeighbourOptions::default();
        let slam = neighbour_fit(estimate, returns, &options);
        let theirs = neighbour_fit(reference, returns, &options);
        let both: Vec<(f64, f64)> = slam
            .iter()
            .zip(&theirs)
            .filter_map(|(a, b)| a.zip(*b))
            .collect();
        let closer = both
            .iter()
            .map(|(a, b)| match a.total_cmp(b) {
                std::cmp::Ordering::Less => 1.0,
                std::cmp::Ordering::Equal => 0.5,
                std::cmp::Ordering::Greater => 0.0,
            })
            .sum::<f64>();
        Some(Self {
            slam: summarise_neighbour_fit(&slam)?,
            reference: summarise_neighbour_fit(&theirs),
            slam_closer_share: (!both.is_empty()).then(|| closer / both.len() as f64),
        })
    }
}

/// The returns of each scan that SLAM uses, in the robot's frame.
fn scan_returns(rec: &Recording, slam: &SlamOptions) -> Vec<Vec<Point2<f64>>> {
    let layout = &rec.layout;
    rec.scans
        .iter()
        .map(|(_, _, ranges)| {
            ranges
                .iter()
                .enumerate()
                .filter(|&(_, &r)| slam.uses_return(layout, r))
                .map(|(i, &r)| {
                    let (s, c) = layout.bearing(i).sin_cos();
                    Point2::from(layout.mount.translation.vector) + Vector2::new(c, s) * r as f64
                })
                .collect()
        })
        .collect()
}

/// Reads a log of any format: a rosbag2 bag, an mrmap scan log or a CARMEN log.
pub fn read_recording(
    path: &Path,
    robot: Option<&str>,
    max_range: Option<f64>,
    limits: ReadLimits,
    topics: &BagTopics,
) -> Result<Recording> {
    if is_bag(path) {
        let bag = Bag::open(path, limits)?;
        let which = BagTopics {
            robot: robot.map(str::to_string).or_else(|| topics.robot.clone()),
            ..topics.clone()
        };
        let read = read_scans(&bag, &which, max_range)?;
        if read.uncovered > 0 {
            eprintln!(
                "mrmap slam: {}: {} scans of {} fall outside the odometry's time span and were left out",
                path.display(),
                read.uncovered,
                read.scan_topic
            );
        }
        return Ok(Recording {
            format: "rosbag2",
            robot: which
                .robot
                .unwrap_or_else(|| read.scan_topic.trim_start_matches('/').to_string()),
            layout: read.layout,
            source: Some(format!("{} with {}", read.scan_topic, read.odometry_source)),
            scans: read.scans,
            reference: read.reference,
        });
    }
    if topics.scan.is_some() || topics.odometry != OdometrySource::Found {
        return Err(Error::bad_input(
            path,
            "--scan, --odom and --tf choose topics of a rosbag2 bag; this is a log",
        ));
    }
    let mut input = carmen::open_maybe_gzip_within(path, limits.max_bytes)?;
    let is_mrmap = {
        let head = input
            .fill_buf()
            .map_err(|e| Error::bad_input(path, format!("cannot read: {e}")))?;
        head.starts_with(scan_log::HEADER.as_bytes())
    };
    let rec = if is_mrmap {
        let log = scan_log::parse_within(path, input, limits.max_line_bytes)?;
        let index = match robot {
            None => 0,
            Some(name) => log
                .lidars
                .iter()
                .position(|l| l.robot == name)
                .ok_or_else(|| {
                    let names: Vec<&str> = log.lidars.iter().map(|l| l.robot.as_str()).collect();
                    Error::bad_input(
                        path,
                        format!(
                            "no robot `{name}` in this log (it has {})",
                            names.join(", ")
                        ),
                    )
                })?,
        };
        let Some(lidar) = log.lidars.get(index) else {
            return Err(Error::bad_input(
                path,
                "no LIDAR line: the log holds no laser",
            ));
        };
        Recording {
            format: "mrmap",
            robot: lidar.robot.clone(),
            layout: BeamLayout {
                mount: pose(lidar.mount[0], lidar.mount[1], lidar.mount[2]),
                ..BeamLayout::centred(
                    lidar.first_bearing,
                    lidar.increment,
                    max_range.unwrap_or(lidar.max_range),
                )
            },
            scans: log
                .scans
                .into_iter()
                .filter(|s| s.robot == index)
                .map(|s| (s.time, s.odometry, s.ranges))
                .collect(),
            reference: None,
            source: None,
        }
    } else {
        if robot.is_some() {
            return Err(Error::bad_input(
                path,
                "--robot: a CARMEN log holds one robot",
            ));
        }
        let log = carmen::parse_within(path, input, limits.max_line_bytes)?;
        let Some(first) = log.scans.first() else {
            return Err(Error::bad_input(
                path,
                "no laser lines (FLASER or ROBOTLASER1): nothing to map",
            ));
        };
        let (beams, first_bearing, increment) =
            (first.ranges.len(), first.first_bearing, first.increment);
        let max_range = max_range
            .or(first.max_range.map(f64::from))
            .unwrap_or(f64::from(carmen::FLASER_MAX_RANGE_M));
        for s in &log.scans {
            if s.ranges.len() != beams
                || s.increment != increment
                || s.first_bearing != first_bearing
            {
                return Err(Error::bad_input(
                    path,
                    format!(
                        "line {}: {} beams from {:.4} rad by {:.6}, but the first laser line has {beams} from {first_bearing:.4} by {increment:.6}",
                        s.line,
                        s.ranges.len(),
                        s.first_bearing,
                        s.increment
                    ),
                ));
            }
        }
        Recording {
            format: "carmen",
            robot: "robot".into(),
            layout: BeamLayout::centred(first_bearing.into(), increment.into(), max_range),
            scans: log
                .scans
                .into_iter()
                .map(|s| (s.time, s.laser_pose, s.ranges))
                .collect(),
            reference: None,
            source: None,
        }
    };
    if rec.scans.is_empty() {
        return Err(Error::bad_input(
            path,
            format!("no scans of `{}`", rec.robot),
        ));
    }
    Ok(rec)
}

/// The log's poses perturbed by the motion model, starting from the first pose.
pub fn perturb(poses: &[Pose2], noise: &OdometryNoise, seed: u64) -> Vec<Pose2> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::with_capacity(poses.len());
    for (k, p) in poses.iter().enumerate() {
        if k == 0 {
            out.push(*p);
            continue;
        }
        let (r1, t, r2) = decompose_motion(&poses[k - 1], p);
        let next = out[k - 1] * sample_motion(noise, &mut rng, r1, t, r2);
        out.push(next);
    }
    out
}

/// The map with the log's poses (grey), the SLAM trajectory (blue) and the loop closures kept
/// (green: closing scan to the first scan of the submap it matched).
fn slam_picture(
    map: &OccupancyGrid,
    estimate: &[Pose2],
    reference: &[Pose2],
    closures: &[Closure],
) -> Picture {
    let mut picture = Picture::new(known_part(map, 10));
    picture.map(map, &Pose2::identity());
    picture.trajectory(reference, [150, 150, 150], "log poses");
    picture.trajectory(estimate, ROBOT_COLOURS[1], "slam");
    let segments: Vec<_> = closures
        .iter()
        .map(|c| (position(&estimate[c.scan]), position(&estimate[c.anchor])))
        .collect();
    if !segments.is_empty() {
        picture.segments(&segments, ROBOT_COLOURS[2], "closures");
    }
    picture
}

/// Runs SLAM over `log` and writes `map.yaml` + image, `trajectory.csv` and `slam.json` and
/// `slam.png` into `opts.out`.
pub fn replay(log: &Path, opts: &ReplayOptions) -> Result<ReplayReport> {
    let rec = read_recording(
        log,
        opts.robot.as_deref(),
        opts.max_range,
        opts.limits,
        &opts.bag,
    )?;
    let given: Vec<Pose2> = rec.scans.iter().map(|s| s.1).collect();
    let odometry = match &opts.odom_noise {
        Some(n) => perturb(&given, n, opts.seed),
        None => given.clone(),
    };
    let reference = rec.reference.clone().unwrap_or(given);
    let staged = StagedDir::new(&opts.out, "slam.json")?;
    let started = Instant::now();
    let mut slam = GridSlam::new(opts.slam, rec.layout);
    for ((time, _, ranges), odo) in rec.scans.iter().zip(&odometry) {
        slam.process(*time, odo, ranges, None);
    }
    slam.finish();
    let wall_seconds = started.elapsed().as_secs_f64();
    let map = slam.map().expect("at least one scan was processed");
    MapServerMap::from_occupancy(map).save(&staged.path("map.yaml")?, None)?;
    trajectory_csv::write(
        &staged.path("trajectory.csv")?,
        slam.trajectory().iter().map(|p| (p.time, &p.pose)),
    )?;
    // The odometry the SLAM was given (perturbed or not), so a run can be studied or repeated
    // elsewhere.
    trajectory_csv::write(
        &staged.path("odometry.csv")?,
        rec.scans.iter().zip(&odometry).map(|(s, o)| (s.0, o)),
    )?;
    let estimate: Vec<Pose2> = slam.trajectory().iter().map(|p| p.pose).collect();
    let returns = scan_returns(&rec, &opts.slam);
    let passes = ConsistencyOptions::default();
    let consistency =
        cross_pass_consistency(&estimate, &returns, &passes).map(|slam| ConsistencyReport {
            slam,
            reference: cross_pass_consistency(&reference, &returns, &passes),
        });
    let report = ReplayReport {
        log: log.display().to_string(),
        format: rec.format,
        robot: rec.robot.clone(),
        source: rec.source.clone(),
        scans: rec.scans.len(),
        odom_noise: opts
            .odom_noise
            .map(|n| [n.alpha1, n.alpha2, n.alpha3, n.alpha4]),
        seed: opts.seed,
        resolution: map.geometry().resolution(),
        map_width: map.geometry().width(),
        map_height: map.geometry().height(),
        wall_seconds,
        ms_per_scan: 1e3 * wall_seconds / rec.scans.len() as f64,
        ate: absolute_error(&estimate, &reference),
        ate_aligned: aligned_absolute_error(&estimate, &reference),
        rpe_1m: relative_error(&estimate, &reference, 1.0),
        odometry_ate: absolute_error(&odometry, &reference),
        odometry_rpe_1m: relative_error(&odometry, &reference, 1.0),
        consistency,
        neighbours: NeighbourReport::of(&estimate, &reference, &returns),
        loop_closure: slam.back_end_stats(),
        closures: slam.closures().to_vec(),
    };
    slam_picture(map, &estimate, &reference, slam.closures()).save_with_svg(
        "mrmap slam: map, trajectory, loop closures",
        &staged.path("slam.png")?,
    )?;
    write_json(&staged.path("slam.json")?, &report)?;
    staged.commit()?;
    Ok(report)
}
