//! The headless run: a scenario simulated to its end, each robot mapping with its own SLAM, maps
//! exchanged by the scenario's policy, and every output written atomically into the output
//! directory (truth map, trajectories, scan log, maps, events, pictures, report).

mod global;
mod plots;
mod record;
mod report;
pub mod robots_elsewhere;

pub use report::{
    ExchangeReport, GlobalReport, JsonPose, MergeLine, MergeOverTime, MergedMapReport, Report,
    RobotReport, SlamReport, TimelinePoint, WorldReport,
};

use crate::error::{Error, Result};
use crate::exchange::Event;
use crate::grid::{MapServerMap, OccupancyGrid};
use crate::io::atomic::{StagedDir, write_file_atomically, write_json};
use crate::io::scan_log::{self, LogLidar};
use crate::io::trajectory_csv;
use crate::live::LiveSession;
use crate::live::bag::SessionBag;
use crate::pose::{Pose2, xy_theta};
use crate::robot::RobotAgent;
use crate::ros2::BagWriter;
use crate::scenario::Scenario;
use crate::score::score_map;
use crate::sim::Simulation;
use record::Recorder;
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
    /// Also record the run as a rosbag2 MCAP bag here.
    pub bag: Option<PathBuf>,
    /// Also publish the run live on ROS 2 (DDS): the bag's topics, as they happen.
    pub ros2: Option<LiveTopics>,
}

/// Where and how fast a run is published live on ROS 2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiveTopics {
    /// The DDS domain (ROS_DOMAIN_ID).
    pub domain: u16,
    /// Simulated seconds per wall-clock second (1: real time); 0: as fast as the run goes.
    pub pace: f64,
}

#[cfg(feature = "ros2")]
type LiveSink = crate::ros2::wire::WireSink;

/// Stands for the live sink in a build without it: never made.
#[cfg(not(feature = "ros2"))]
enum LiveSink {}

#[cfg(not(feature = "ros2"))]
impl crate::ros2::bag_writer::MessageSink for LiveSink {
    fn put<M: crate::ros2::RosMessage>(
        &mut self,
        _: &str,
        _: crate::ros2::Qos,
        _: u64,
        _: &M,
    ) -> Result<()> {
        match *self {}
    }
}

/// Lets the subscribers take the run's last messages before the process, and its writers, go.
fn finish_live(sink: LiveSink) {
    #[cfg(feature = "ros2")]
    if !sink.flush(std::time::Duration::from_secs(2)) {
        eprintln!("mrmap: not every ROS 2 subscriber acknowledged the run's last messages");
    }
    #[cfg(not(feature = "ros2"))]
    match sink {}
}

/// Holds the run back until simulated time `sim_time` is due at `pace` (0: never waits), so
/// subscribers see it unfold as a robot's would.
fn pace_to(pace: f64, sim_time: f64, started: Instant) {
    if pace > 0.0 {
        let due = std::time::Duration::from_secs_f64(sim_time / pace);
        if let Some(wait) = due.checked_sub(started.elapsed()) {
            std::thread::sleep(wait);
        }
    }
}

/// The session published live on `live`'s domain.
fn wire_session(
    live: LiveTopics,
    scenario: &Scenario,
    starts: &[Pose2],
) -> Result<SessionBag<LiveSink>> {
    if !(live.pace.is_finite() && live.pace >= 0.0) {
        return Err(Error::bad_input(
            "--pace",
            format!("must be a non-negative number, found {}", live.pace),
        ));
    }
    #[cfg(feature = "ros2")]
    {
        use std::time::Duration;
        let sink = crate::ros2::wire::WireSink::join(
            live.domain,
            crate::ros2::graph::NodeName::new("/", "mrmap_sim"),
        )?;
        let session = SessionBag::new(sink, scenario, starts)?;
        // The subscribers already listening get the run from its first step, not from whenever
        // discovery happens to match them; with none, this costs half a second.
        session
            .sink()
            .settle(Duration::from_millis(500), Duration::from_secs(3));
        Ok(session)
    }
    #[cfg(not(feature = "ros2"))]
    {
        let _ = (scenario, starts);
        Err(crate::ros2::without_ros2("--ros2"))
    }
}

/// Runs `scenario` to its end and writes its outputs; returns the report.
pub fn run(mut scenario: Scenario, opts: &RunOptions) -> Result<Report> {
    let (total_steps, stop_when_scripts_end) = run_length(&mut scenario, opts)?;
    let mut session = LiveSession::new(scenario)?;
    let scenario = session.scenario().clone();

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
    let lidars = log_lidars(&scenario);
    scan_log::write_header(&mut scans, &lidars).map_err(io_err(&scan_path))?;
    let pictures = staged.path("pictures")?;
    std::fs::create_dir_all(&pictures).map_err(|e| Error::output(&pictures, e))?;

    let starts: Vec<Pose2> = scenario.robots.iter().map(|r| r.start).collect();
    let truth = session.world().to_map();
    let truth_grid = truth.to_occupancy();
    let mut recorder = Recorder::new(&names, &starts, &truth_grid, pictures.clone());
    let mut bag = match &opts.bag {
        Some(path) => Some(SessionBag::new(
            BagWriter::create(path)?,
            &scenario,
            &starts,
        )?),
        None => None,
    };
    let mut live = opts
        .ros2
        .map(|live| wire_session(live, &scenario, &starts))
        .transpose()?;
    let pace = opts.ros2.map_or(0.0, |l| l.pace);
    let mut seen = AtScans::new(names.len());
    let bar = progress_bar(opts.progress, total_steps);
    let started = Instant::now();
    write_truth_rows(&mut traj, session.sim()).map_err(io_err(&traj_path))?;
    for step in 0..total_steps {
        let done = session.step();
        for reading in &done.readings {
            scan_log::write_scan(&mut scans, &names, reading).map_err(io_err(&scan_path))?;
            // Scans are taken at the start of a step: the truth they are scored against is that.
            let i = reading.robot;
            seen.record(i, &starts[i], &done.truth_before[i], &reading.odometry);
        }
        write_truth_rows(&mut traj, session.sim()).map_err(io_err(&traj_path))?;
        for p in &done.published {
            recorder.record(&session.exchange().merger_name(p.by), p)?;
        }
        let (time, robots, exchange) = (session.sim().time(), session.robots(), session.exchange());
        if let Some(bag) = bag.as_mut() {
            bag.step(time, &done, robots, exchange)?;
        }
        if let Some(live) = live.as_mut() {
            live.step(time, &done, robots, exchange)?;
        }
        pace_to(pace, time, started);
        if step % 64 == 0 {
            bar.set_position(step);
        }
        if stop_when_scripts_end && session.sim().scripts_finished() {
            break;
        }
    }
    let wall_seconds = started.elapsed().as_secs_f64() - recorder.seconds;
    let (robots, exchange, sim, world) = (
        session.robots(),
        session.exchange(),
        session.sim(),
        session.world(),
    );
    bar.finish_and_clear();
    traj.flush().map_err(io_err(&traj_path))?;
    scans.flush().map_err(io_err(&scan_path))?;

    truth.save(&staged.path("truth.yaml")?, None)?;
    let robot_maps = write_robot_maps(&staged, robots, &names)?;
    write_pictures(
        &staged,
        &names,
        robots,
        &robot_maps,
        &truth_grid,
        &starts,
        &seen.true_paths,
    )?;
    let merged_maps = global::write_merged_maps(&staged, exchange, robots, &names)?;
    let (global, merges, global_map, global_frame) = global::write_global(
        &staged,
        exchange,
        robots,
        &robot_maps,
        &merged_maps,
        &recorder,
        &starts,
        &truth_grid,
        scenario.global_resolution,
    )?;
    let mut events = exchange.events().to_vec();
    recorder.complete(&mut events);
    write_file_atomically(
        &staged.path("events.jsonl")?,
        crate::exchange::events::to_json_lines(&events).as_bytes(),
    )?;
    let sim_seconds = sim.time();
    plots::write_all(
        &pictures,
        &names,
        robots,
        &seen.truth,
        &events,
        &recorder.timeline,
        &recorder.merges,
        sim_seconds,
    )?;
    let exchange_report = exchange_report(exchange, &events, &recorder);
    let report = Report {
        scenario: scenario.name.clone(),
        scenario_file: scenario.path.display().to_string(),
        seed: scenario.seed,
        dt: scenario.dt,
        steps: (sim_seconds / scenario.dt).round() as u64,
        sim_seconds,
        wall_seconds,
        realtime_factor: sim_seconds / wall_seconds.max(1e-9),
        slam_seconds: session.slam_seconds,
        exchange_seconds: session.exchange_seconds,
        evaluation_seconds: recorder.seconds,
        world: WorldReport {
            image: scenario.world.image.display().to_string(),
            resolution: world.geometry().resolution(),
            width: world.geometry().width(),
            height: world.geometry().height(),
        },
        robots: seen.robot_reports(sim, robots, &starts, &truth_grid, &robot_maps, &merged_maps),
        global,
        merges,
        exchange: exchange_report,
    };
    write_json(&staged.path("report.json")?, &report)?;
    let maps: Vec<Option<&OccupancyGrid>> = robot_maps.iter().map(Some).collect();
    if let Some(bag) = bag {
        bag.close(sim_seconds, &maps, Some((&global_map, global_frame)))?
            .finish()?;
    }
    if let Some(live) = live {
        let sink = live.close(sim_seconds, &maps, Some((&global_map, global_frame)))?;
        finish_live(sink);
    }
    staged.commit()?;
    Ok(report)
}

/// What each robot's scans were taken at, for scoring its SLAM against the truth.
struct AtScans {
    /// True poses, in the robot's map frame (its start pose).
    truth: Vec<Vec<Pose2>>,
    /// Odometry poses, in the same frame.
    odometry: Vec<Vec<Pose2>>,
    /// True poses in the world.
    true_paths: Vec<Vec<Pose2>>,
}

impl AtScans {
    fn new(robots: usize) -> Self {
        Self {
            truth: vec![Vec::new(); robots],
            odometry: vec![Vec::new(); robots],
            true_paths: vec![Vec::new(); robots],
        }
    }

    fn record(&mut self, robot: usize, start: &Pose2, truth: &Pose2, odometry: &Pose2) {
        self.truth[robot].push(start.inverse() * truth);
        self.odometry[robot].push(*odometry);
        self.true_paths[robot].push(*truth);
    }

    /// Each robot's lines of the report: its run, its map's and merged map's scores, its SLAM
    /// against the truth.
    fn robot_reports(
        &self,
        sim: &Simulation,
        robots: &[RobotAgent],
        starts: &[Pose2],
        truth_grid: &OccupancyGrid,
        robot_maps: &[OccupancyGrid],
        merged_maps: &[global::Merged],
    ) -> Vec<RobotReport> {
        let names: Vec<String> = (0..sim.robot_count()).map(|i| sim.truth(i).name).collect();
        (0..sim.robot_count())
            .map(|i| {
                let t = sim.truth(i);
                RobotReport {
                    name: t.name,
                    start_pose_world: JsonPose::from(&starts[i]),
                    final_pose_world: JsonPose::from(&t.pose),
                    final_pose_odometry: JsonPose::from(&t.odometry),
                    distance_m: t.distance,
                    collisions: t.collisions,
                    scans: self.truth[i].len() as u64,
                    mutual_detection: robots[i].mutual_detection(),
                    sightings: robots[i].sightings().len(),
                    masked_beams: robots[i].masked_beams(),
                    map: score_map(&robot_maps[i], &starts[i], truth_grid),
                    merged_map: merged_maps[i]
                        .as_ref()
                        .map(|(owners, map)| MergedMapReport {
                            maps: owners.iter().map(|&o| names[o].clone()).collect(),
                            score: score_map(map, &starts[i], truth_grid),
                        }),
                    slam: report::slam_report(robots[i].slam(), &self.truth[i], &self.odometry[i]),
                }
            })
            .collect()
    }
}

/// Applies the options' seed and duration to `scenario`; the steps to run and whether the run
/// ends when every script has (a scenario without a duration).
fn run_length(scenario: &mut Scenario, opts: &RunOptions) -> Result<(u64, bool)> {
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
    Ok((
        (end / scenario.dt).round().max(1.0) as u64,
        stop_when_scripts_end,
    ))
}

/// The scan log's description of each robot's lidar.
fn log_lidars(scenario: &Scenario) -> Vec<LogLidar> {
    scenario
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
                mount: r.lidar.mount,
            }
        })
        .collect()
}

/// `robots/<name>/map.yaml` and `trajectory.csv` of every robot; the maps (a robot that never
/// mapped gets one unknown cell).
fn write_robot_maps(
    staged: &StagedDir,
    robots: &[RobotAgent],
    names: &[String],
) -> Result<Vec<OccupancyGrid>> {
    let mut robot_maps = Vec::with_capacity(robots.len());
    for (i, r) in robots.iter().enumerate() {
        let dir = format!("robots/{}", names[i]);
        std::fs::create_dir_all(staged.path(&dir)?)
            .map_err(|e| Error::output(staged.path(&dir).unwrap_or_default(), e))?;
        let map = match r.slam().map() {
            Some(m) => m.clone(),
            None => OccupancyGrid::new(
                crate::grid::GridGeometry::new(
                    r.slam().options().resolution,
                    Pose2::identity(),
                    1,
                    1,
                )
                .expect("a positive resolution"),
            ),
        };
        MapServerMap::from_occupancy(&map).save(&staged.path(format!("{dir}/map.yaml"))?, None)?;
        trajectory_csv::write(
            &staged.path(format!("{dir}/trajectory.csv"))?,
            r.trajectory().iter().map(|p| (p.time, &p.pose)),
        )?;
        robot_maps.push(map);
    }
    Ok(robot_maps)
}

/// What the exchange did, counted from its events and the recorder's observations.
fn exchange_report(
    exchange: &crate::exchange::Exchange,
    events: &[Event],
    recorder: &Recorder,
) -> ExchangeReport {
    let count = |f: fn(&Event) -> bool| events.iter().filter(|e| f(e)).count();
    ExchangeReport {
        policy: exchange.policy().name().to_string(),
        sends: count(|e| matches!(e, Event::Send { .. })),
        receives: count(|e| matches!(e, Event::Receive { .. })),
        failures: count(|e| matches!(e, Event::Failure { .. })),
        bytes_sent: events
            .iter()
            .map(|e| match e {
                Event::Send { bytes, .. } => *bytes,
                _ => 0,
            })
            .sum(),
        alignments: recorder.merges.len(),
        timeline: recorder.timeline.clone(),
        merges_over_time: recorder.merges.clone(),
    }
}

/// `pictures/`: each robot's map with its SLAM trajectory, each map over the truth, and the truth
/// with every robot's true trajectory.
fn write_pictures(
    staged: &StagedDir,
    names: &[String],
    robots: &[RobotAgent],
    maps: &[OccupancyGrid],
    truth: &OccupancyGrid,
    starts: &[Pose2],
    true_paths: &[Vec<Pose2>],
) -> Result<()> {
    use crate::pictures::{Picture, ROBOT_COLOURS, save_png};
    let dir = staged.path("pictures")?;
    for (i, name) in names.iter().enumerate() {
        let colour = ROBOT_COLOURS[i % ROBOT_COLOURS.len()];
        let poses: Vec<Pose2> = robots[i].trajectory().iter().map(|p| p.pose).collect();
        let mut p = Picture::new(crate::pictures::known_part(&maps[i], 10));
        p.map(&maps[i], &Pose2::identity())
            .trajectory(&poses, colour, &format!("{name} slam"));
        p.save_with_svg(
            &format!("{name}: own map, own frame"),
            &dir.join(format!("{name}_map.png")),
        )?;
        let mut p = Picture::new(*truth.geometry());
        p.comparison(&maps[i], &starts[i], truth, 1.0);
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
    p.save_with_svg(
        "truth with true trajectories",
        &dir.join("truth_trajectories.png"),
    )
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
