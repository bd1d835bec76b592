//! The command line (clap). `main.rs` turns it into library calls; no clap type goes further.

use clap::{Parser, Subcommand};
use std::path::PathBuf;

/// Multi-robot mapping: simulate robots, build and merge their maps, score them.
#[derive(Debug, Parser)]
#[command(name = "mrmap", version, about, long_about = None)]
pub struct Cli {
    /// What to do; without a command, runs the built-in default scenario into ./out.
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run a scenario headless to its end and write its outputs.
    Run(RunArgs),
    /// Write the scenario a Stage worldfile amounts to, to see and edit what was understood.
    Convert {
        /// The worldfile (`.world`).
        world: PathBuf,
        /// The scenario file to write.
        #[arg(long)]
        out: PathBuf,
        /// A partial scenario TOML applied over the world (as `run --with`).
        #[arg(long = "with", value_name = "TOML")]
        sidecar: Option<PathBuf>,
    },
    /// Open a scenario in a window: watch the robots, drive one with the arrow keys or WASD,
    /// merge, save maps and screenshots (needs a build with `--features viewer` and a display).
    View(ViewArgs),
    /// Grid SLAM on a recorded log: a rosbag2 bag (its folder, or a .mcap / .db3 file), an mrmap
    /// scan log or a CARMEN log (plain or .gz).
    Slam(SlamArgs),
    /// Score a map (map_server YAML) against a ground truth.
    Score(ScoreArgs),
    /// Measure the merge engine on pairs of views with a known answer (the evaluation harness).
    EvaluateMerge(EvaluateMergeArgs),
    /// Align and merge map_server maps (YAML + PGM/PNG) into one, in the first map's frame.
    Merge(MergeArgs),
    /// A live map-merge node on ROS 2 (DDS): subscribes to each robot's `/<robot>/map`,
    /// publishes the merged `/map` and each robot's map frame on `/tf` (needs a build with
    /// `--features ros2`).
    MergeNode(MergeNodeArgs),
    /// One robot's SLAM as a ROS 2 node: maps `/<robot>/scan` with `/<robot>/odom` and
    /// publishes `/<robot>/map` (the process `mrmap run --ros2 --robot-process` leaves the
    /// robots' thinking to; needs a build with `--features ros2`).
    Robot(RobotArgs),
}

/// Fusion rules on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Rule {
    /// Occupied over free over unknown (occupancy_grid_utils, m-explore).
    Max,
    /// Bayesian: log-odds add up.
    Logodds,
}

impl From<Rule> for mrmap::merge::FusionRule {
    fn from(rule: Rule) -> Self {
        match rule {
            Rule::Max => Self::Max,
            Rule::Logodds => Self::LogOdds,
        }
    }
}

/// The arguments of `mrmap run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// Scenario file (TOML), a Stage worldfile (`.world`), or the name of a built-in scenario
    /// (arena1-two, classroom-two, classroom-three, two-rooms).
    pub scenario: PathBuf,
    /// Output directory; replaced when the run succeeds.
    #[arg(long, default_value = "out")]
    pub out: PathBuf,
    /// Seed of every random source (overrides the scenario's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Simulated seconds (overrides the scenario's).
    #[arg(long, allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
    /// For a Stage worldfile: a partial scenario TOML adding what worlds do not hold
    /// (scripts, SLAM, exchange); default `X.toml` beside `X.world` if it exists.
    #[arg(long = "with", value_name = "TOML")]
    pub sidecar: Option<PathBuf>,
    /// Also record the run as a rosbag2 MCAP bag (scans, odometry, truth, tf, maps, /clock)
    /// that rviz2, Foxglove and `ros2 bag play` open.
    #[arg(long, value_name = "BAG.mcap")]
    pub bag: Option<PathBuf>,
    /// Also publish the run live on ROS 2 (DDS), as it happens: the topics `--bag` records
    /// (needs a build with `--features ros2`).
    #[arg(long)]
    pub ros2: bool,
    /// With --ros2: the DDS domain (ROS_DOMAIN_ID; default that variable, else 0).
    #[arg(long, requires = "ros2")]
    pub domain: Option<u16>,
    /// With --ros2: simulated seconds per wall-clock second (1: real time; 0: as fast as it
    /// goes).
    #[arg(long, requires = "ros2", default_value_t = 1.0)]
    pub pace: f64,
    /// With --ros2: the robots' SLAM runs elsewhere, one `mrmap robot` process each; this run
    /// only simulates and publishes their sensors (and writes the truth, trajectories and scan
    /// log).
    #[arg(long, requires = "ros2")]
    pub robot_process: bool,
}

/// The arguments of `mrmap view`.
#[derive(Debug, clap::Args)]
pub struct ViewArgs {
    /// Scenario file (TOML), or the name of a built-in scenario.
    pub scenario: PathBuf,
    /// Where "Save maps" and "Screenshot" write.
    #[arg(long, default_value = "view")]
    pub out: PathBuf,
    /// Seed of every random source (overrides the scenario's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Simulated seconds per wall-clock second.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Start playing at once.
    #[arg(long)]
    pub play: bool,
    /// Save a screenshot to this PNG once `--at` simulated seconds have passed, then close.
    #[arg(long)]
    pub screenshot: Option<PathBuf>,
    /// Simulated seconds before `--screenshot` (it plays until then).
    #[arg(long, default_value_t = 0.0)]
    pub at: f64,
    /// Show this map_server map as the global map (in the first robot's frame) until a merge
    /// replaces it, e.g. one merged offline.
    #[arg(long)]
    pub global: Option<PathBuf>,
    /// Refuse a `--global` map larger than this many cells.
    #[arg(long, default_value_t = mrmap::grid::map_server::DEFAULT_MAX_CELLS)]
    pub max_cells: usize,
    /// For a Stage worldfile: a partial scenario TOML (as `run --with`).
    #[arg(long = "with", value_name = "TOML")]
    pub sidecar: Option<PathBuf>,
}

/// The arguments of `mrmap slam`.
#[derive(Debug, clap::Args)]
pub struct SlamArgs {
    /// The log or bag.
    pub log: PathBuf,
    /// A bag's LaserScan topic (default: the only one, or /<robot>/scan with --robot).
    #[arg(long, value_name = "TOPIC")]
    pub scan: Option<String>,
    /// A bag's Odometry topic (default: the only one that is not a ground truth, else /tf).
    #[arg(long, value_name = "TOPIC", conflicts_with = "tf")]
    pub odom: Option<String>,
    /// Take a bag's odometry from /tf: the transform that moves the laser's base frame.
    #[arg(long)]
    pub tf: bool,
    /// Output directory (map.yaml + image, trajectory.csv, odometry.csv, slam.json,
    /// slam.png, slam.svg); replaced on success.
    #[arg(long, default_value = "slam-out")]
    pub out: PathBuf,
    /// Perturb the log's poses with the odometry motion model: α1,α2,α3,α4.
    #[arg(long, value_name = "A1,A2,A3,A4")]
    pub odom_noise: Option<String>,
    /// Seed of the perturbation.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Map cell size (m).
    #[arg(long, default_value_t = 0.05)]
    pub resolution: f64,
    /// Robot to replay from a multi-robot mrmap log or bag (default: the first; in a bag, its
    /// /<robot>/scan, /<robot>/odom and /<robot>/ground_truth).
    #[arg(long)]
    pub robot: Option<String>,
    /// Readings at or beyond this range are no return (m); default from the log.
    #[arg(long)]
    pub max_range: Option<f64>,
    /// The front end alone: no pose graph, no loop closures, matching against the whole map
    /// (the SLAM before it closed loops, for comparison).
    #[arg(long)]
    pub no_loop_closure: bool,
    /// Refuse a log that holds more than this many bytes (after unzipping a .gz).
    #[arg(long, default_value_t = mrmap::io::limits::ReadLimits::default().max_bytes)]
    pub max_log_bytes: u64,
    /// Refuse a log with a line longer than this many bytes.
    #[arg(long, default_value_t = mrmap::io::limits::ReadLimits::default().max_line_bytes)]
    pub max_line_bytes: usize,
}

/// The arguments of `mrmap score`.
#[derive(Debug, clap::Args)]
pub struct ScoreArgs {
    /// The map.
    pub map: PathBuf,
    /// The ground truth (map_server YAML; `truth.yaml` of a run).
    #[arg(long)]
    pub truth: PathBuf,
    /// Pose of the map's frame in the truth's frame: x,y,theta (m, m, rad).
    #[arg(long, allow_hyphen_values = true, conflicts_with = "align")]
    pub pose: Option<String>,
    /// Find the pose with the merge engine instead.
    #[arg(long)]
    pub align: bool,
    /// Write every metric as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Draw the map over the truth (PNG).
    #[arg(long)]
    pub picture: Option<PathBuf>,
    /// Refuse a map or truth larger than this many cells.
    #[arg(long, default_value_t = mrmap::grid::map_server::DEFAULT_MAX_CELLS)]
    pub max_cells: usize,
}

/// The arguments of `mrmap evaluate-merge`.
#[derive(Debug, clap::Args)]
pub struct EvaluateMergeArgs {
    /// Pairs per source, overlap band and scale.
    #[arg(long, default_value_t = 3)]
    pub per_band: usize,
    /// Pairs of different places per source.
    #[arg(long, default_value_t = 8)]
    pub different: usize,
    /// Seed of the cases.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Folder of shared maps (cave.png, willow-full.pgm, …); default ../shared/data/maps if present.
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Write every case and the summary as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// A second distinct valid transform scoring at least this share of the best makes a pair
    /// ambiguous (not merged); lower is more cautious in repetitive buildings. In (0, 1].
    #[arg(long, default_value_t = mrmap::merge::AlignOptions::default().ambiguity_ratio)]
    pub ambiguity_ratio: f64,
    /// Compare the maps' walls rigidly, cell for cell, without the drift tolerance (the
    /// engine before it, for comparison).
    #[arg(long)]
    pub rigid: bool,
    /// Measure on real partial maps instead: each CARMEN log of this folder (e.g.
    /// ../shared/data/laser) cut into 3-4 pieces, each mapped by its own SLAM run
    /// (--different is then per log, at most 8; --per-band and --data do not apply).
    #[arg(long)]
    pub logs: Option<PathBuf>,
    /// Measure on partial maps made inside the simulator instead: robots on different tours
    /// of Stage's floorplans in this folder (cave.png, autolab.png, hospital_section.png,
    /// willow-full.pgm, e.g. ../shared/data/maps), each mapping with its own SLAM and
    /// odometry noise (--different is then per floorplan, at most 8).
    #[arg(long, conflicts_with = "logs")]
    pub floorplans: Option<PathBuf>,
    /// Measure on the partial maps and cases that --save-cases wrote into this folder, without
    /// mapping them again: two versions of the engine judged on the same maps.
    #[arg(long, conflicts_with_all = ["logs", "floorplans", "save_cases", "odom_noise"])]
    pub cases: Option<PathBuf>,
    /// With --floorplans: robots (tours, maps) per floorplan.
    #[arg(long, default_value_t = 4)]
    pub robots: usize,
    /// With --logs: the odometry noise of every piece (a1,a2,a3,a4); default a quarter of
    /// 0.05,0.01,0.05,0.01. With --floorplans: every robot's; default the simulator's
    /// 0.02,0.005,0.02,0.005.
    #[arg(long, value_name = "A1,A2,A3,A4")]
    pub odom_noise: Option<String>,
    /// With --logs or --floorplans: write every piece map and cases.json here, for another merger to be run
    /// on the same pairs (scripts/mexplore_compare.py).
    #[arg(long)]
    pub save_cases: Option<PathBuf>,
    /// Draw the outcomes per overlap band (outcomes_by_band.png, .svg) and the ten worst
    /// cases, A, B and the merge side by side (worst_cases.png), into this folder.
    #[arg(long)]
    pub picture: Option<PathBuf>,
}

/// The arguments of `mrmap merge`.
#[derive(Debug, clap::Args)]
pub struct MergeArgs {
    /// The maps (two or more): map_server YAML files, or BAG:TOPIC for the last
    /// nav_msgs/OccupancyGrid on a topic of a rosbag2 bag; the first is the reference frame.
    #[arg(required = true, num_args = 2..)]
    pub maps: Vec<PathBuf>,
    /// The merged map's YAML (its image is written beside it).
    #[arg(long)]
    pub out: PathBuf,
    /// Write the report (transforms, pairs, hypotheses) as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Cell size of the merged map (m); default the finest input's.
    #[arg(long)]
    pub resolution: Option<f64>,
    /// How overlapping cells combine.
    #[arg(long, value_enum, default_value_t = Rule::Max)]
    pub rule: Rule,
    /// Refuse inputs larger than this many cells.
    #[arg(long, default_value_t = mrmap::merge::command::DEFAULT_MAX_CELLS)]
    pub max_cells: usize,
    /// A guess I,J,x,y,theta: the pose of map J's frame in map I's (m, m, rad), e.g. from a
    /// rendezvous; it seeds the search and is verified like any candidate. Repeatable.
    #[arg(long, allow_hyphen_values = true)]
    pub hint: Vec<String>,
    /// A second distinct valid transform scoring at least this share of the best makes a pair
    /// ambiguous (not merged); lower is more cautious in repetitive buildings. In (0, 1].
    #[arg(long, default_value_t = mrmap::merge::AlignOptions::default().ambiguity_ratio)]
    pub ambiguity_ratio: f64,
    /// Compare the maps' walls rigidly, cell for cell, without the drift tolerance (the
    /// engine before it, for comparison).
    #[arg(long)]
    pub rigid: bool,
}

/// The arguments of `mrmap merge-node` (the rates as m-explore's `map_merge` names them).
#[derive(Debug, clap::Args)]
pub struct MergeNodeArgs {
    /// The robots whose `/<robot>/map` to merge, comma-separated; the first's map frame is the
    /// global frame `map`.
    #[arg(long, value_delimiter = ',', conflicts_with = "discover")]
    pub robots: Option<Vec<String>>,
    /// Merge every `*/map` topic that discovery finds (the default without --robots).
    #[arg(long)]
    pub discover: bool,
    /// How often the merged map is published (Hz; `merging_rate`).
    #[arg(long, default_value_t = 4.0)]
    pub rate: f64,
    /// How often changed maps are aligned again (Hz; `estimation_rate`).
    #[arg(long, default_value_t = 0.5)]
    pub estimation_rate: f64,
    /// How often topics are discovered (Hz; `discovery_rate`).
    #[arg(long, default_value_t = 0.05)]
    pub discovery_rate: f64,
    /// Cell size of the merged map (m); default the finest input's.
    #[arg(long)]
    pub resolution: Option<f64>,
    /// How overlapping cells combine.
    #[arg(long, value_enum, default_value_t = Rule::Max)]
    pub rule: Rule,
    /// The DDS domain (ROS_DOMAIN_ID; default that variable, else 0).
    #[arg(long)]
    pub domain: Option<u16>,
    /// ROBOT=x,y,theta: the pose of ROBOT's map frame in a common frame `world` (m, m, rad;
    /// `known_init_poses`). Given for every robot, or for none. Repeatable.
    #[arg(long, allow_hyphen_values = true)]
    pub init_pose: Vec<String>,
    /// Drop maps larger than this many cells.
    #[arg(long, default_value_t = mrmap::merge::command::DEFAULT_MAX_CELLS)]
    pub max_cells: usize,
    /// Stop after this many seconds (default: run until killed).
    #[arg(long)]
    pub duration: Option<f64>,
    /// A second distinct valid transform scoring at least this share of the best makes a pair
    /// ambiguous (not merged). In (0, 1].
    #[arg(long, default_value_t = mrmap::merge::AlignOptions::default().ambiguity_ratio)]
    pub ambiguity_ratio: f64,
    /// When the node stops (--duration): write the last merged map here (`map.yaml`, and
    /// `frames.json` with each robot's map frame in the global frame).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// The arguments of `mrmap robot`.
#[derive(Debug, clap::Args)]
pub struct RobotArgs {
    /// The robot's name: it reads `/<name>/scan` and `/<name>/odom`, publishes `/<name>/map`.
    #[arg(long)]
    pub name: String,
    /// The scenario this robot is in: its lidar's mounting and its SLAM settings are taken from
    /// its entry (without it: the log defaults, and the mounting from `/tf_static`).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// The DDS domain (ROS_DOMAIN_ID; default that variable, else 0).
    #[arg(long)]
    pub domain: Option<u16>,
    /// Map publications per second of the scans' time.
    #[arg(long, default_value_t = 1.0)]
    pub map_rate: f64,
    /// The run is over once no scan has come for this many seconds (after the first).
    #[arg(long, default_value_t = 5.0)]
    pub idle: f64,
    /// Stop after this many seconds in any case.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Cell size of the map (m); default the scenario's, else 0.05.
    #[arg(long)]
    pub resolution: Option<f64>,
    /// Map without closing loops.
    #[arg(long)]
    pub no_loop_closure: bool,
    /// Write the final map (`map.yaml`), `trajectory.csv` and `robot.json` here.
    #[arg(long)]
    pub out: Option<PathBuf>,
}
