//! `report.json` of a run.

use crate::merge::AlignStatus;
use crate::merge::temporal::PairState;
pub use crate::pose::JsonPose;
use crate::pose::Pose2;
use crate::score::{AbsoluteError, MapScore, RelativeError, absolute_error, relative_error};
use crate::slam::GridSlam;
use serde::Serialize;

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
    /// Whether it left detected teammates out of its map (it carries a fiducial detector).
    pub mutual_detection: bool,
    /// Teammate sightings of its detector.
    pub sightings: usize,
    /// Beams left out of its map because they hit a detected teammate.
    pub masked_beams: u64,
    /// The robot's own map (`robots/<name>/map.yaml`) against the truth, placed by the true start pose.
    pub map: MapScore,
    /// Its merged map (`robots/<name>/merged.yaml`, peer exchange only) against the truth.
    pub merged_map: Option<MergedMapReport>,
    /// Its SLAM trajectory against the truth.
    pub slam: SlamReport,
}

/// A robot's merged map.
#[derive(Debug, Clone, Serialize)]
pub struct MergedMapReport {
    /// Robots whose maps it holds.
    pub maps: Vec<String>,
    /// Against the truth, placed by the robot's true start pose.
    pub score: MapScore,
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
    /// Wall-clock seconds of the run loop: simulation, SLAM, exchange and merging (scoring
    /// against the truth, which no robot does, is `evaluation_seconds`, not part of it).
    pub wall_seconds: f64,
    /// sim_seconds / wall_seconds.
    pub realtime_factor: f64,
    /// Wall-clock seconds spent in SLAM (part of wall_seconds).
    pub slam_seconds: f64,
    /// Wall-clock seconds spent exchanging and merging maps (part of wall_seconds).
    pub exchange_seconds: f64,
    /// Wall-clock seconds spent scoring maps published during the run against the truth.
    pub evaluation_seconds: f64,
    /// The world.
    pub world: WorldReport,
    /// The robots.
    pub robots: Vec<RobotReport>,
    /// The global map (`global.yaml`).
    pub global: GlobalReport,
    /// The pairs of the merger that made the global map (the final maps merged once, without
    /// exchange), against the truth.
    pub merges: Vec<MergeLine>,
    /// The exchange during the run.
    pub exchange: ExchangeReport,
}

/// The global map's lines of the report.
#[derive(Debug, Clone, Serialize)]
pub struct GlobalReport {
    /// Who made it: `server` (centralized), the robot whose merged map is the most complete
    /// (peer), or `offline` (no exchange: the final maps merged once).
    pub made_by: String,
    /// The robot whose map frame it is in.
    pub frame: String,
    /// The robots whose maps joined.
    pub merged: Vec<String>,
    /// Cell size (m).
    pub resolution: f64,
    /// Cells.
    pub width: usize,
    /// Cells.
    pub height: usize,
    /// Against the truth, placed by the frame robot's true start pose.
    pub map: MapScore,
}

/// One pair of robots' maps.
#[derive(Debug, Clone, Serialize)]
pub struct MergeLine {
    /// First robot (the reference frame of the pair).
    pub a: String,
    /// Second robot.
    pub b: String,
    /// `aligned`, `ambiguous` or `rejected` (the latest alignment).
    pub status: AlignStatus,
    /// Temporal validation (`pending` / `valid`); absent for the one-off offline merge.
    pub state: Option<PairState>,
    /// In a sentence.
    pub reason: String,
    /// The transform used (pose of b's map frame in a's), if any.
    pub found: Option<JsonPose>,
    /// The true transform (from the true start poses).
    pub truth: JsonPose,
    /// Rotation error of the transform used (degrees).
    pub rotation_error_deg: Option<f64>,
    /// Translation error (m).
    pub translation_error_m: Option<f64>,
    /// Acceptance index of the latest best hypothesis.
    pub acceptance: Option<f64>,
    /// Cells known in both.
    pub overlap_cells: Option<usize>,
    /// Alignment time of the latest alignment (ms).
    pub millis: f64,
}

/// What the exchange did.
#[derive(Debug, Clone, Serialize, Default)]
pub struct ExchangeReport {
    /// `none`, `centralized` or `peer`.
    pub policy: String,
    /// Maps sent.
    pub sends: usize,
    /// Maps received.
    pub receives: usize,
    /// Sends refused by the link, and transfers lost.
    pub failures: usize,
    /// Compressed bytes sent.
    pub bytes_sent: usize,
    /// Pair alignments run during the run.
    pub alignments: usize,
    /// Every merge made public during the run, in time order.
    pub timeline: Vec<TimelinePoint>,
    /// Every pair alignment during the run, in time order.
    pub merges_over_time: Vec<MergeOverTime>,
}

/// A merged map made public during the run.
#[derive(Debug, Clone, Serialize)]
pub struct TimelinePoint {
    /// Time (s).
    pub time: f64,
    /// Who merged.
    pub by: String,
    /// Robots whose maps it holds.
    pub maps: Vec<String>,
    /// Occupied F1 with one cell of tolerance.
    pub occupied_f1: f64,
    /// Coverage of the truth's free space.
    pub coverage: f64,
}

/// One alignment of a pair during the run.
#[derive(Debug, Clone, Serialize)]
pub struct MergeOverTime {
    /// Time (s).
    pub time: f64,
    /// Who merged.
    pub by: String,
    /// First map's owner.
    pub a: String,
    /// Second map's owner.
    pub b: String,
    /// The engine's verdict.
    pub status: AlignStatus,
    /// The pair's state after it.
    pub state: PairState,
    /// Whether a rendezvous hint seeded the search.
    pub hinted: bool,
    /// Acceptance index of the best hypothesis.
    pub acceptance: Option<f64>,
    /// Rotation error of this estimate against the truth (degrees), if aligned.
    pub rotation_error_deg: Option<f64>,
    /// Translation error of this estimate (m), if aligned.
    pub translation_error_m: Option<f64>,
    /// Rotation error of the pair's validated transform (degrees), once valid.
    pub valid_rotation_error_deg: Option<f64>,
    /// Translation error of the validated transform (m), once valid.
    pub valid_translation_error_m: Option<f64>,
    /// The merger's global map right after: occupied F1 (one-cell tolerance).
    pub occupied_f1: f64,
    /// The merger's global map right after: coverage.
    pub coverage: f64,
    /// Alignment time (ms).
    pub millis: f64,
}

/// The SLAM lines of a robot, against its true poses at the scans (in its map frame).
pub fn slam_report(slam: &GridSlam, truth: &[Pose2], odometry: &[Pose2]) -> SlamReport {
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
