//! `mrmap merge-node`: m-explore's `map_merge` node with mrmap's engine, live on ROS 2's
//! middleware. Robots publish `/<robot>/map`; the node aligns their maps pair by pair (temporal
//! validation as in the exchange: a pair's transform is used once two consecutive estimates of
//! changed maps agree), fuses the maps joined to the global frame, and publishes `/map` and, on
//! `/tf`, each robot's map frame in it.
//!
//! The global frame `map` is the first robot's map frame (the first of `--robots`, or of the
//! discovered robots by name), as `mrmap merge` uses input 0's; with known initial poses for every
//! robot it is the frame those poses are given in, and nothing is estimated.
//!
//! What arrives is somebody else's: a message that is not a map, or a map that cannot be
//! aligned, is logged and dropped (its robot keeps the last good map), and only the newest map of
//! each robot is held, so a robot flooding the node costs it one map's memory.

use super::bag_maps::map_of_message;
use super::bag_writer::Qos;
use super::msgs::{OccupancyGridMsg, TfMessage, TransformStamped};
use super::wire::{Reader, Wire, Writer};
use crate::exchange::merger::{MapMerger, MapSource};
use crate::grid::OccupancyGrid;
use crate::merge::command::alignable;
use crate::merge::fuse::fuse;
use crate::merge::temporal::{PairState, TemporalOptions};
use crate::merge::{AlignOptions, FusionRule, PlacedGrid};
use crate::pose::{Pose2, xy_theta};
use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime};

/// What the node does, and how often (the rates are m-explore's parameters of the same names).
#[derive(Debug, Clone)]
pub struct NodeOptions {
    /// The robots to merge; `None`: every `*/map` topic discovery finds.
    pub robots: Option<Vec<String>>,
    /// How often the merged map is fused and published (Hz; m-explore's `merging_rate`).
    pub merging_rate: f64,
    /// How often changed maps are aligned again (Hz; `estimation_rate`).
    pub estimation_rate: f64,
    /// How often topics are discovered (Hz; `discovery_rate`).
    pub discovery_rate: f64,
    /// Cell size of the merged map (m); default the finest input's.
    pub resolution: Option<f64>,
    /// How overlapping cells combine.
    pub rule: FusionRule,
    /// The DDS domain (ROS_DOMAIN_ID).
    pub domain: u16,
    /// Each robot's map frame in a common frame, when known (`known_init_poses`): all or none.
    pub initial_poses: BTreeMap<String, Pose2>,
    /// Maps larger than this many cells are dropped.
    pub max_cells: usize,
    /// Stop after this long (s); default: run until killed.
    pub duration: Option<f64>,
    /// The engine's options.
    pub align: AlignOptions,
    /// The agreement asked of two consecutive estimates of a pair.
    pub temporal: TemporalOptions,
    /// Write the last merged map here when the node stops (`map.yaml` and `frames.json`).
    pub out: Option<std::path::PathBuf>,
}

impl Default for NodeOptions {
    fn default() -> Self {
        Self {
            robots: None,
            merging_rate: 4.0,
            estimation_rate: 0.5,
            discovery_rate: 0.05,
            resolution: None,
            rule: FusionRule::Max,
            domain: 0,
            initial_poses: BTreeMap::new(),
            max_cells: crate::merge::command::DEFAULT_MAX_CELLS,
            duration: None,
            align: AlignOptions::default(),
            temporal: TemporalOptions::default(),
            out: None,
        }
    }
}

/// The robot a map topic belongs to (`/robot_0/map` → `robot_0`); `None` for the node's own
/// `/map` or a topic that is not a map.
pub fn robot_of_topic(topic: &str) -> Option<String> {
    let ns = topic.strip_suffix("/map")?.trim_start_matches('/');
    (!ns.is_empty()).then(|| ns.to_string())
}

/// One robot as the node knows it.
#[derive(Debug)]
struct RobotMap {
    name: String,
    /// Its map frame, as its maps' headers name it (or `<robot>/map`).
    frame: String,
    map: Option<Arc<OccupancyGrid>>,
    received: usize,
    dropped: usize,
}

/// The merged map of a moment: what the node publishes.
#[derive(Debug, Clone)]
pub struct Merged {
    /// The fused map, in the global frame.
    pub map: OccupancyGrid,
    /// Each fused robot's map frame and its pose in the global frame.
    pub frames: Vec<(String, Pose2)>,
}

/// What one estimation said of a pair, for the log.
#[derive(Debug, Clone, PartialEq)]
pub struct PairNews {
    /// The two robots.
    pub robots: (String, String),
    /// Pending or valid after this estimation.
    pub state: PairState,
    /// The engine's sentence on this estimate.
    pub reason: String,
    /// The valid transform (pose of the second robot's map frame in the first's).
    pub transform: Option<Pose2>,
}

/// The robots' maps as they stood when an estimation was asked for: what [`Estimator::run`]
/// aligns, away from the node's loop.
pub struct EstimationJob {
    /// The robots with a map: index, name and map.
    maps: Vec<(usize, String, Arc<OccupancyGrid>)>,
}

/// What an estimation found: each robot's map frame in the global frame (for those joined), and
/// what each realigned pair came to.
pub struct Estimation {
    poses: Vec<(usize, Option<Pose2>)>,
    /// The pairs aligned again, and their verdicts.
    pub news: Vec<PairNews>,
    /// How long the alignments took (ms).
    pub millis: f64,
}

/// The pairs' alignment and temporal validation: the costly part of the node, which runs on a
/// thread of its own so that fusing and publishing go on at their rate meanwhile.
pub struct Estimator {
    merger: MapMerger,
}

impl Estimator {
    /// An estimator with no history.
    pub fn new(options: &NodeOptions) -> Self {
        Self {
            merger: MapMerger::new(options.align, options.temporal),
        }
    }

    /// Aligns the pairs whose maps changed since their last alignment and joins the robots to
    /// the global frame (the first robot's map frame) through the valid pairs.
    pub fn run(&mut self, job: &EstimationJob) -> Estimation {
        let started = Instant::now();
        let sources: Vec<MapSource> = job
            .maps
            .iter()
            .map(|(i, _, map)| MapSource { owner: *i, map })
            .collect();
        let round = self.merger.merge(&sources, &|_, _| None);
        let name = |owner: usize| {
            let k = job.maps.iter().position(|(i, _, _)| *i == owner);
            job.maps[k.expect("a source's owner")].1.clone()
        };
        let news = round
            .pairs
            .iter()
            .filter(|p| p.realigned)
            .map(|p| PairNews {
                robots: (name(p.a), name(p.b)),
                state: p.state,
                reason: p.alignment.reason.clone(),
                transform: p.transform,
            })
            .collect();
        Estimation {
            poses: job
                .maps
                .iter()
                .zip(round.poses)
                .map(|((i, _, _), pose)| (*i, pose))
                .collect(),
            news,
            millis: started.elapsed().as_secs_f64() * 1e3,
        }
    }
}

/// The node's memory, apart from the wire: the robots' newest maps and where each robot's frame
/// lies in the global one (the pairs' validation is the [`Estimator`]'s).
pub struct MergeCore {
    robots: Vec<RobotMap>,
    options: NodeOptions,
    /// Each robot's map frame in the global frame, for those joined.
    poses: Vec<Option<Pose2>>,
    changed_since_estimation: bool,
    changed_since_fusion: bool,
}

impl MergeCore {
    /// A node with no robots yet.
    pub fn new(options: NodeOptions) -> Self {
        Self {
            robots: Vec::new(),
            options,
            poses: Vec::new(),
            changed_since_estimation: false,
            changed_since_fusion: false,
        }
    }

    /// The robot's index, adding it if it is new.
    pub fn robot(&mut self, name: &str) -> usize {
        if let Some(i) = self.robots.iter().position(|r| r.name == name) {
            return i;
        }
        self.robots.push(RobotMap {
            name: name.to_string(),
            frame: format!("{name}/map"),
            map: None,
            received: 0,
            dropped: 0,
        });
        self.poses.push(None);
        self.robots.len() - 1
    }

    /// The robots' names, in the order they were added.
    pub fn robot_names(&self) -> Vec<&str> {
        self.robots.iter().map(|r| r.name.as_str()).collect()
    }

    /// Takes robot `i`'s newest map, or says why it is dropped (the robot keeps its last map).
    pub fn receive(&mut self, i: usize, message: OccupancyGridMsg) -> Result<(), String> {
        let robot = &mut self.robots[i];
        robot.received += 1;
        let frame = message.header.frame_id.clone();
        let map = map_of_message(message, self.options.max_cells)
            .and_then(alignable)
            .inspect_err(|_| robot.dropped += 1)?;
        if !frame.is_empty() {
            robot.frame = frame;
        }
        robot.map = Some(Arc::new(map));
        self.changed_since_estimation = true;
        self.changed_since_fusion = true;
        Ok(())
    }

    /// Messages received and dropped of robot `i`.
    pub fn counts(&self, i: usize) -> (usize, usize) {
        (self.robots[i].received, self.robots[i].dropped)
    }

    /// Whether a map arrived since the last estimation.
    pub fn needs_estimation(&self) -> bool {
        self.changed_since_estimation
    }

    /// Aligns the pairs whose maps changed and joins the robots to the global frame through
    /// the valid pairs (or places them by their known initial poses), here and now, with
    /// `estimator` (the node runs its estimator on a thread instead). Returns what each
    /// realigned pair came to.
    pub fn estimate(&mut self, estimator: &mut Estimator) -> Vec<PairNews> {
        let Some(job) = self.estimation_job() else {
            return Vec::new();
        };
        let done = estimator.run(&job);
        self.apply_estimation(&done);
        done.news
    }

    /// The maps as they stand, for an [`Estimator`] to align; `None` when the robots are placed
    /// by their known initial poses (done here: there is nothing to estimate).
    pub fn estimation_job(&mut self) -> Option<EstimationJob> {
        self.changed_since_estimation = false;
        let with_maps: Vec<usize> = (0..self.robots.len())
            .filter(|&i| self.robots[i].map.is_some())
            .collect();
        if !self.options.initial_poses.is_empty() {
            for &i in &with_maps {
                let known = self
                    .options
                    .initial_poses
                    .get(&self.robots[i].name)
                    .copied();
                self.set_pose(i, known);
            }
            return None;
        }
        Some(EstimationJob {
            maps: with_maps
                .iter()
                .map(|&i| {
                    let r = &self.robots[i];
                    (i, r.name.clone(), r.map.clone().expect("filtered on a map"))
                })
                .collect(),
        })
    }

    /// Takes what an estimation found: the robots' frames in the global one.
    pub fn apply_estimation(&mut self, done: &Estimation) {
        for &(i, pose) in &done.poses {
            self.set_pose(i, pose);
        }
    }

    fn set_pose(&mut self, i: usize, pose: Option<Pose2>) {
        if self.poses[i] != pose {
            self.poses[i] = pose;
            self.changed_since_fusion = true;
        }
    }

    /// Whether the merged map would differ from the last one [`Self::fuse`] made.
    pub fn needs_fusion(&self) -> bool {
        self.changed_since_fusion
    }

    /// The maps of the robots joined to the global frame, fused; `None` before any is.
    pub fn fuse(&mut self) -> Option<Merged> {
        self.changed_since_fusion = false;
        let joined: Vec<(usize, Pose2)> = (0..self.robots.len())
            .filter(|&i| self.robots[i].map.is_some())
            .filter_map(|i| self.poses[i].map(|p| (i, p)))
            .collect();
        let placed: Vec<PlacedGrid> = joined
            .iter()
            .map(|&(i, pose)| PlacedGrid {
                grid: self.robots[i].map.as_deref().expect("filtered on a map"),
                pose,
            })
            .collect();
        let resolution = self.options.resolution.unwrap_or_else(|| {
            placed
                .iter()
                .map(|p| p.grid.geometry().resolution())
                .fold(f64::INFINITY, f64::min)
        });
        let map = fuse(&placed, resolution, self.options.rule)?;
        Some(Merged {
            map,
            frames: joined
                .iter()
                .map(|&(i, pose)| (self.robots[i].frame.clone(), pose))
                .collect(),
        })
    }
}

/// Nanoseconds since the Unix epoch: the stamp of what the node publishes (it keeps no
/// simulated clock).
fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// The global frame's name: `map`, or `world` when the robots' frames are placed by known poses.
fn global_frame(options: &NodeOptions) -> &'static str {
    if options.initial_poses.is_empty() {
        "map"
    } else {
        "world"
    }
}

fn tf_message(merged: &Merged, ns: u64, global: &str) -> TfMessage {
    TfMessage {
        transforms: merged
            .frames
            .iter()
            .map(|(frame, pose)| TransformStamped::planar(ns, global, frame, pose))
            .collect(),
    }
}

/// Lines on stderr, each prefixed with the node's name, one per event worth telling; drops of one
/// robot are told once a second at most, with their count.
struct NodeLog {
    drops: BTreeMap<String, (Instant, usize, String)>,
}

impl NodeLog {
    fn say(&self, line: &str) {
        eprintln!("merge-node: {line}");
    }

    fn dropped(&mut self, robot: &str, why: &str) {
        let now = Instant::now();
        let entry = self.drops.entry(robot.to_string()).or_insert((
            now - Duration::from_secs(2),
            0,
            String::new(),
        ));
        entry.1 += 1;
        entry.2 = why.to_string();
        if now.duration_since(entry.0) >= Duration::from_secs(1) {
            let (count, reason) = (entry.1, entry.2.clone());
            entry.0 = now;
            entry.1 = 0;
            eprintln!("merge-node: {robot}: dropped {count} map(s), the last: {reason}");
        }
    }
}

/// A period of `hz`, or never.
fn period(hz: f64) -> Option<Duration> {
    (hz.is_finite() && hz > 0.0).then(|| Duration::from_secs_f64(1.0 / hz))
}

/// Checks the options a user gave, each error naming its flag.
pub fn check_options(options: &NodeOptions) -> crate::Result<()> {
    let bad = |flag: &str, why: String| Err(crate::Error::bad_input(flag, why));
    for (flag, hz) in [
        ("--rate", options.merging_rate),
        ("--estimation-rate", options.estimation_rate),
        ("--discovery-rate", options.discovery_rate),
    ] {
        if !(hz.is_finite() && hz > 0.0) {
            return bad(
                flag,
                format!("must be a positive number of hertz, found {hz}"),
            );
        }
    }
    if let Some(r) = options.resolution
        && !(r.is_finite() && r >= 0.001)
    {
        return bad(
            "--resolution",
            format!("must be at least 0.001 m, found {r}"),
        );
    }
    if let Some(d) = options.duration
        && !(d.is_finite() && d > 0.0)
    {
        return bad(
            "--duration",
            format!("must be a positive number of seconds, found {d}"),
        );
    }
    if options.domain > 232 {
        return bad(
            "--domain",
            format!("DDS domains run from 0 to 232, found {}", options.domain),
        );
    }
    if !options.initial_poses.is_empty() {
        let Some(robots) = &options.robots else {
            return bad(
                "--init-pose",
                "known initial poses need the robots named (--robots)".into(),
            );
        };
        if let Some(r) = robots
            .iter()
            .find(|r| !options.initial_poses.contains_key(*r))
        {
            return bad(
                "--init-pose",
                format!("robot `{r}` has none: give every robot's, or none"),
            );
        }
    }
    if let Some(robots) = &options.robots
        && robots.is_empty()
    {
        return bad("--robots", "names no robot".into());
    }
    Ok(())
}

/// The node on the wire: its subscriptions, its two writers, the core and the log.
struct Node {
    wire: Wire,
    map_out: Writer<OccupancyGridMsg>,
    tf_out: Writer<TfMessage>,
    readers: Vec<(usize, Reader<OccupancyGridMsg>)>,
    core: MergeCore,
    log: NodeLog,
    global: &'static str,
    last_merged: Option<Merged>,
}

impl Node {
    fn start(options: &NodeOptions) -> crate::Result<Self> {
        let wire = Wire::join(
            options.domain,
            crate::ros2::graph::NodeName::new("/", "mrmap_merge_node"),
        )?;
        let mut node = Self {
            map_out: wire.writer("/map", Qos::Latched)?,
            tf_out: wire.writer("/tf", Qos::Reliable)?,
            wire,
            readers: Vec::new(),
            core: MergeCore::new(options.clone()),
            log: NodeLog {
                drops: BTreeMap::new(),
            },
            global: global_frame(options),
            last_merged: None,
        };
        for name in options.robots.iter().flatten() {
            node.subscribe(name)?;
        }
        Ok(node)
    }

    fn subscribe(&mut self, name: &str) -> crate::Result<()> {
        let i = self.core.robot(name);
        if self.readers.iter().any(|(k, _)| *k == i) {
            return Ok(());
        }
        let topic = format!("/{name}/map");
        let reader = self.wire.reader(&topic, Qos::Latched)?;
        self.readers.push((i, reader));
        self.log.say(&format!("subscribed to {topic}"));
        Ok(())
    }

    fn discover(&mut self) -> crate::Result<()> {
        for topic in self.wire.topics_of::<OccupancyGridMsg>() {
            if let Some(name) = robot_of_topic(&topic) {
                self.subscribe(&name)?;
            }
        }
        Ok(())
    }

    /// Takes every map that arrived, keeping the newest good one of each robot.
    fn drain(&mut self) {
        for (i, reader) in &mut self.readers {
            for message in reader.take_all() {
                let name = self.core.robots[*i].name.clone();
                let had_map = self.core.robots[*i].map.is_some();
                let outcome = match message {
                    Ok(m) => self.core.receive(*i, m),
                    Err(e) => {
                        self.core.robots[*i].received += 1;
                        self.core.robots[*i].dropped += 1;
                        Err(format!("not an OccupancyGrid: {e}"))
                    }
                };
                match outcome {
                    Ok(()) if !had_map => self.log.say(&format!("{name}: first map")),
                    Ok(()) => {}
                    Err(why) => self.log.dropped(&name, &why),
                }
            }
        }
    }

    /// Takes an estimation the worker finished, and tells what it found.
    fn estimated(&mut self, done: &Estimation) {
        self.core.apply_estimation(done);
        for n in &done.news {
            let (a, b) = (&n.robots.0, &n.robots.1);
            match (n.state, n.transform) {
                (PairState::Valid, Some(t)) => {
                    let (x, y, th) = xy_theta(&t);
                    self.log.say(&format!(
                        "{a} + {b}: valid, {b}'s map at ({x:.3} m, {y:.3} m, {:.2}°) in {a}'s",
                        th.to_degrees()
                    ));
                }
                _ => self.log.say(&format!("{a} + {b}: pending ({})", n.reason)),
            }
        }
        if !done.news.is_empty() {
            self.log.say(&format!(
                "estimated {} pair(s) in {:.0} ms",
                done.news.len(),
                done.millis
            ));
        }
    }

    /// Publishes the merged map when it changed, and the frames in any case.
    fn publish(&mut self) -> crate::Result<()> {
        if self.core.needs_fusion()
            && let Some(merged) = self.core.fuse()
        {
            let message = OccupancyGridMsg::of_map(&merged.map, now_ns(), self.global);
            self.map_out.publish(&message)?;
            let g = merged.map.geometry();
            self.log.say(&format!(
                "published /map: {} × {} cells at {} m from {} robot(s)",
                g.width(),
                g.height(),
                g.resolution(),
                merged.frames.len()
            ));
            self.last_merged = Some(merged);
        }
        // tf is not latched: its listeners expect the frames again and again.
        if let Some(merged) = &self.last_merged {
            let message = tf_message(merged, now_ns(), self.global);
            self.tf_out.publish(&message)?;
        }
        Ok(())
    }
}

/// Runs the node until `options.duration` has passed (or for ever).
pub fn run(options: NodeOptions) -> crate::Result<()> {
    check_options(&options)?;
    let mut node = Node::start(&options)?;
    node.log.say(&format!(
        "domain {}, global frame `{}`, merging at {} Hz, estimating at {} Hz{}",
        options.domain,
        node.global,
        options.merging_rate,
        options.estimation_rate,
        if options.robots.is_none() {
            format!(", discovering at {} Hz", options.discovery_rate)
        } else {
            String::new()
        }
    ));
    let started = Instant::now();
    let end = options.duration.map(Duration::from_secs_f64);
    let every = |hz: f64| period(hz).expect("checked");
    let (merge_every, estimate_every, discover_every) = (
        every(options.merging_rate),
        every(options.estimation_rate),
        every(options.discovery_rate),
    );
    // Discovery needs a moment to hear the others: the first look is soon, later ones at the rate.
    let mut next_discovery = started + Duration::from_millis(500).min(discover_every);
    let (mut next_estimation, mut next_merge) = (started, started);
    // Alignment takes from milliseconds to seconds (eight robots: about one); on its own thread
    // it does not hold up the maps that arrive meanwhile, which are fused with the frames known.
    let (jobs, job_in) = mpsc::channel::<EstimationJob>();
    let (done_out, done) = mpsc::channel::<Estimation>();
    let mut estimator = Estimator::new(&options);
    let worker = std::thread::spawn(move || {
        for job in job_in {
            if done_out.send(estimator.run(&job)).is_err() {
                break;
            }
        }
    });
    let mut estimating = false;
    while end.is_none_or(|e| started.elapsed() < e) {
        let now = Instant::now();
        if options.robots.is_none() && now >= next_discovery {
            next_discovery = now + discover_every;
            node.discover()?;
        }
        node.drain();
        if let Ok(estimation) = done.try_recv() {
            estimating = false;
            node.estimated(&estimation);
        }
        if !estimating && now >= next_estimation && node.core.needs_estimation() {
            next_estimation = now + estimate_every;
            if let Some(job) = node.core.estimation_job() {
                estimating = jobs.send(job).is_ok();
            }
        }
        if now >= next_merge {
            next_merge = now + merge_every;
            node.publish()?;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    drop(jobs);
    worker.join().ok();
    for (i, name) in node.core.robot_names().iter().enumerate() {
        let (received, dropped) = node.core.counts(i);
        node.log.say(&format!(
            "{name}: {received} map(s) received, {dropped} dropped"
        ));
    }
    if let Some(out) = &options.out {
        write_merged(out, node.last_merged.as_ref(), node.global)?;
        node.log.say(&format!("wrote {}", out.display()));
    }
    Ok(())
}

/// `out/map.yaml` (the last merged map, in the global frame) and `out/frames.json` (each
/// robot's map frame in it), as one output; an error if nothing was merged.
fn write_merged(out: &std::path::Path, merged: Option<&Merged>, global: &str) -> crate::Result<()> {
    let Some(merged) = merged else {
        return Err(crate::Error::bad_input(
            out,
            "not written: no map was received and merged",
        ));
    };
    let staged = crate::io::atomic::StagedDir::new(out, "map.yaml")?;
    crate::grid::MapServerMap::from_occupancy(&merged.map).save(&staged.path("map.yaml")?, None)?;
    let frames: BTreeMap<&str, crate::pose::JsonPose> = merged
        .frames
        .iter()
        .map(|(frame, pose)| (frame.as_str(), pose.into()))
        .collect();
    crate::io::atomic::write_json(
        &staged.path("frames.json")?,
        &serde_json::json!({ "global_frame": global, "frames": frames }),
    )?;
    staged.commit()?;
    Ok(())
}
