//! `mrmap robot`: one robot's SLAM as a process of its own on ROS 2's middleware. It takes the
//! robot's `/<robot>/scan` and `/<robot>/odom` (from `mrmap run --ros2 --robot-process`, or from
//! a real robot's drivers), pairs each scan with the odometry at its stamp, maps with the
//! project's SLAM, and publishes `/<robot>/map` (reliable, transient-local, as map_server does)
//! and, on `/tf`, `<robot>/map` → `<robot>/odom`.
//!
//! The map frame is the odometry frame, as in the simulator's robots: a robot's SLAM starts
//! where its odometry does. The laser's mounting comes from the options (the scenario's lidar)
//! or else from `/tf_static` (base frame → laser frame, as `robot_state_publisher` gives it).
//! Scans are best-effort: one lost on the wire is one the SLAM does not see, not an error.

use super::bag_scans::{Stamped, interpolate};
use super::bag_writer::{MessageSink, Qos};
use super::msgs::{LaserScan, OccupancyGridMsg, Odometry, TfMessage, TransformStamped};
use super::wire::{Reader, WireSink};
use crate::error::{Error, Result};
use crate::grid::MapServerMap;
use crate::io::atomic::{StagedDir, write_json};
use crate::io::trajectory_csv;
use crate::pose::Pose2;
use crate::slam::{BeamLayout, GridSlam, SlamOptions};
use std::collections::VecDeque;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// What the robot node does.
#[derive(Debug, Clone)]
pub struct RobotOptions {
    /// The robot: its topics are `/<name>/…` and its frames `<name>/…`.
    pub name: String,
    /// The DDS domain (ROS_DOMAIN_ID).
    pub domain: u16,
    /// The SLAM's settings.
    pub slam: SlamOptions,
    /// The laser's pose on the robot, when known; else read from `/tf_static`.
    pub mount: Option<Pose2>,
    /// Simulated (stamp) seconds between two publications of the map.
    pub map_period: f64,
    /// Wall seconds without a scan, once scans came, after which the robot's run is over.
    pub idle: f64,
    /// Stop after this many wall seconds in any case.
    pub duration: Option<f64>,
    /// Write the final map, trajectory and a report here.
    pub out: Option<PathBuf>,
}

/// `robot.json`: what the node received and made.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct RobotNodeReport {
    /// The robot.
    pub robot: String,
    /// Scans received on `/<robot>/scan`.
    pub scans_received: u64,
    /// Scans mapped.
    pub scans_mapped: u64,
    /// Scans dropped: outside the odometry received, or not a scan of the first one's layout.
    pub scans_dropped: u64,
    /// Maps published on `/<robot>/map`.
    pub maps_published: u64,
    /// Where the laser's mounting came from: `options` or `/tf_static`, or `none` (at the base).
    pub mount_source: String,
    /// Wall time in the SLAM (s).
    pub slam_seconds: f64,
}

/// Odometry samples kept for pairing: scans come at most this far behind the odometry.
const ODOMETRY_KEPT: usize = 4096;

/// How long a scan waits for the odometry that covers its stamp before it is dropped.
const ODOMETRY_WAIT: Duration = Duration::from_secs(1);

/// How long the mounting is waited for on `/tf_static` once the first scan came.
const MOUNT_WAIT: Duration = Duration::from_secs(2);

/// The laser frame's pose in the base frame, if `/tf_static` gave it directly.
fn mount_in(statics: &[TransformStamped], base: &str, laser: &str) -> Option<Pose2> {
    let bare = |f: &str| f.trim_start_matches('/').to_string();
    statics
        .iter()
        .find(|t| bare(&t.header.frame_id) == bare(base) && bare(&t.child_frame_id) == bare(laser))
        .map(|t| t.transform.planar())
}

/// Why a scan does not fit the layout of the first one, if it does not.
fn misfit(scan: &LaserScan, layout: &BeamLayout, beams: usize) -> Option<String> {
    let described = scan.beams_described();
    if described.is_none_or(|n| n.abs_diff(scan.ranges.len()) > 1) || scan.ranges.is_empty() {
        return Some(format!(
            "{} ranges, but its angles describe {:?}",
            scan.ranges.len(),
            described
        ));
    }
    (scan.ranges.len() != beams
        || scan.angle_min as f64 != layout.first_bearing
        || scan.angle_increment as f64 != layout.increment)
        .then(|| {
            format!(
                "{} beams from {} rad by {}, unlike the first scan",
                scan.ranges.len(),
                scan.angle_min,
                scan.angle_increment
            )
        })
}

/// The node's state: its SLAM once the first scan came, and what waits to be paired.
struct RobotCore {
    options: RobotOptions,
    slam: Option<(GridSlam, BeamLayout, usize)>,
    odometry: VecDeque<Stamped>,
    odometry_frames: Option<(String, String)>,
    waiting: VecDeque<(f64, Instant, LaserScan)>,
    statics: Vec<TransformStamped>,
    first_scan_at: Option<Instant>,
    last_arrival: Option<Instant>,
    last_pose: Option<(Pose2, Pose2)>,
    next_map_at: f64,
    report: RobotNodeReport,
}

impl RobotCore {
    fn new(options: RobotOptions) -> Self {
        let report = RobotNodeReport {
            robot: options.name.clone(),
            scans_received: 0,
            scans_mapped: 0,
            scans_dropped: 0,
            maps_published: 0,
            mount_source: String::new(),
            slam_seconds: 0.0,
        };
        Self {
            options,
            slam: None,
            odometry: VecDeque::new(),
            odometry_frames: None,
            waiting: VecDeque::new(),
            statics: Vec::new(),
            first_scan_at: None,
            last_arrival: None,
            last_pose: None,
            next_map_at: 0.0,
            report,
        }
    }

    fn odometry(&mut self, m: Odometry) {
        let time = m.header.stamp.seconds();
        if self.odometry.back().is_some_and(|s| s.time >= time) {
            return;
        }
        self.odometry_frames
            .get_or_insert_with(|| (m.header.frame_id.clone(), m.child_frame_id.clone()));
        self.odometry.push_back(Stamped {
            time,
            pose: m.pose.planar(),
        });
        if self.odometry.len() > ODOMETRY_KEPT {
            self.odometry.pop_front();
        }
    }

    fn scan(&mut self, m: LaserScan) {
        self.report.scans_received += 1;
        self.first_scan_at.get_or_insert_with(Instant::now);
        self.last_arrival = Some(Instant::now());
        self.waiting
            .push_back((m.header.stamp.seconds(), Instant::now(), m));
    }

    /// The SLAM, made on the first scan once the laser's mounting is known (or given up on).
    fn slam_for(&mut self, scan: &LaserScan) -> Option<&mut (GridSlam, BeamLayout, usize)> {
        if self.slam.is_none() {
            let base = self
                .odometry_frames
                .as_ref()
                .map_or(format!("{}/base_link", self.options.name), |f| f.1.clone());
            let from_tf = mount_in(&self.statics, &base, &scan.header.frame_id);
            let waited = self
                .first_scan_at
                .is_some_and(|t| t.elapsed() >= MOUNT_WAIT);
            let (mount, source) = match (self.options.mount, from_tf) {
                (Some(m), _) => (m, "options"),
                (None, Some(m)) => (m, "/tf_static"),
                (None, None) if waited => (Pose2::identity(), "none"),
                (None, None) => return None,
            };
            if source == "none" {
                eprintln!(
                    "mrmap robot {}: no {base} → {} on /tf_static; the laser is taken to sit at the base",
                    self.options.name, scan.header.frame_id
                );
            }
            self.report.mount_source = source.into();
            let layout = BeamLayout {
                mount,
                ..BeamLayout::centred(
                    scan.angle_min as f64,
                    scan.angle_increment as f64,
                    scan.range_max as f64,
                )
            };
            self.slam = Some((
                GridSlam::new(self.options.slam, layout),
                layout,
                scan.ranges.len(),
            ));
        }
        self.slam.as_mut()
    }

    /// Maps every waiting scan whose odometry has come; drops those it never will.
    fn map_waiting(&mut self) -> bool {
        let mut mapped = false;
        while let Some((time, arrived, _)) = self.waiting.front() {
            let (time, arrived) = (*time, *arrived);
            let track = self.odometry.make_contiguous();
            let covered = track.last().is_some_and(|s| s.time >= time);
            if !covered && arrived.elapsed() < ODOMETRY_WAIT {
                break;
            }
            let (_, _, scan) = self.waiting.pop_front().expect("front");
            let Some(odometry) = interpolate(track, time) else {
                self.report.scans_dropped += 1;
                continue;
            };
            let t = Instant::now();
            let name = self.options.name.clone();
            let Some((slam, layout, beams)) = self.slam_for(&scan) else {
                self.waiting.push_front((time, arrived, scan));
                break;
            };
            if let Some(why) = misfit(&scan, layout, *beams) {
                eprintln!("mrmap robot {name}: scan at {time:.3} s dropped: {why}");
                self.report.scans_dropped += 1;
                continue;
            }
            let min = scan.range_min;
            let ranges: Vec<f32> = scan
                .ranges
                .iter()
                .map(|&r| if r < min { f32::NAN } else { r })
                .collect();
            let pose = slam.process(time, &odometry, &ranges, None);
            self.report.slam_seconds += t.elapsed().as_secs_f64();
            self.report.scans_mapped += 1;
            self.last_pose = Some((pose, odometry));
            mapped = true;
        }
        mapped
    }

    /// The stamp of the last scan mapped, if it is time to publish the map.
    fn map_due(&mut self) -> Option<f64> {
        let t = self.slam.as_ref()?.0.trajectory().last()?.time;
        (t >= self.next_map_at).then(|| {
            self.next_map_at = t + self.options.map_period;
            t
        })
    }

    fn over(&self, started: Instant) -> bool {
        let idle = Duration::from_secs_f64(self.options.idle);
        let quiet = self
            .first_scan_at
            .is_some_and(|_| self.waiting.is_empty() && self.last_arrival_age() >= idle);
        quiet
            || self
                .options
                .duration
                .is_some_and(|d| started.elapsed().as_secs_f64() >= d)
    }

    fn last_arrival_age(&self) -> Duration {
        self.last_arrival.map_or(Duration::ZERO, |t| t.elapsed())
    }
}

/// The node on the wire.
struct RobotNode {
    sink: WireSink,
    scans: Reader<LaserScan>,
    odometry: Reader<Odometry>,
    statics: Reader<TfMessage>,
    map_topic: String,
    core: RobotCore,
}

impl RobotNode {
    fn start(options: RobotOptions) -> Result<Self> {
        let mut sink = WireSink::join(
            options.domain,
            crate::ros2::graph::NodeName::new(&options.name, "mrmap_robot"),
        )?;
        let name = &options.name;
        let map_topic = format!("/{name}/map");
        sink.declare::<OccupancyGridMsg>(&map_topic, Qos::Latched)?;
        sink.declare::<TfMessage>("/tf", Qos::Reliable)?;
        let wire = sink.wire();
        Ok(Self {
            scans: wire.reader(&format!("/{name}/scan"), Qos::Sensor)?,
            odometry: wire.reader(&format!("/{name}/odom"), Qos::Reliable)?,
            statics: wire.reader("/tf_static", Qos::Latched)?,
            sink,
            map_topic,
            core: RobotCore::new(options),
        })
    }

    /// Takes what arrived; a message that does not decode is reported and dropped.
    fn drain(&mut self) {
        let name = self.core.options.name.clone();
        let bad = |topic: &str, e: &dyn std::fmt::Display| {
            eprintln!("mrmap robot {name}: a message on {topic} dropped: {e}");
        };
        for m in self.statics.take_all() {
            match m {
                Ok(m) => self.core.statics.extend(m.transforms),
                Err(e) => bad("/tf_static", &e),
            }
        }
        for m in self.odometry.take_all() {
            match m {
                Ok(m) => self.core.odometry(m),
                Err(e) => bad(self.odometry.topic(), &e),
            }
        }
        for m in self.scans.take_all() {
            match m {
                Ok(m) => self.core.scan(m),
                Err(e) => {
                    self.core.report.scans_received += 1;
                    self.core.report.scans_dropped += 1;
                    bad(self.scans.topic(), &e)
                }
            }
        }
    }

    /// Publishes the map, stamped `time`, and the map → odometry correction.
    fn publish(&mut self, time: f64) -> Result<()> {
        let name = &self.core.options.name;
        let Some((slam, ..)) = &self.core.slam else {
            return Ok(());
        };
        let Some(map) = slam.map() else {
            return Ok(());
        };
        let ns = super::msgs::nanos_of_seconds(time);
        let message = OccupancyGridMsg::of_map(map, ns, &format!("{name}/map"));
        self.sink.put(&self.map_topic, Qos::Latched, ns, &message)?;
        self.core.report.maps_published += 1;
        if let Some((pose, odometry)) = self.core.last_pose {
            let odom_frame = self
                .core
                .odometry_frames
                .as_ref()
                .map_or(format!("{name}/odom"), |f| f.0.clone());
            let correction = TransformStamped::planar(
                ns,
                &format!("{name}/map"),
                &odom_frame,
                &(pose * odometry.inverse()),
            );
            self.sink.put(
                "/tf",
                Qos::Reliable,
                ns,
                &TfMessage {
                    transforms: vec![correction],
                },
            )?;
        }
        Ok(())
    }
}

/// Checks what the node is given before it joins the domain.
pub fn check_options(options: &RobotOptions) -> Result<()> {
    let bad = |flag: &str, what: String| Err(Error::bad_input(flag, what));
    if options.name.is_empty()
        || options
            .name
            .contains(|c: char| c.is_whitespace() || c == '/')
    {
        return bad(
            "--name",
            format!("`{}` is not a ROS 2 namespace", options.name),
        );
    }
    if !(options.map_period.is_finite() && options.map_period > 0.0) {
        return bad(
            "--map-rate",
            format!(
                "must be a positive rate, found a period of {} s",
                options.map_period
            ),
        );
    }
    if !(options.idle.is_finite() && options.idle > 0.0) {
        return bad(
            "--idle",
            format!(
                "must be a positive number of seconds, found {}",
                options.idle
            ),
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
    Ok(())
}

/// Runs the robot until its scans stop (or `duration` passes), then publishes its final map and
/// writes its outputs.
pub fn run(options: RobotOptions) -> Result<RobotNodeReport> {
    check_options(&options)?;
    let staged = options
        .out
        .as_ref()
        .map(|out| StagedDir::new(out, "robot.json"))
        .transpose()?;
    let mut node = RobotNode::start(options)?;
    let name = node.core.options.name.clone();
    eprintln!(
        "mrmap robot {name}: listening on /{name}/scan and /{name}/odom, domain {}",
        node.core.options.domain
    );
    let started = Instant::now();
    while !node.core.over(started) {
        node.drain();
        if node.core.map_waiting()
            && let Some(time) = node.core.map_due()
        {
            node.publish(time)?;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    node.drain();
    node.core.map_waiting();
    let Some((slam, ..)) = node.core.slam.as_mut() else {
        return Err(Error::bad_input(
            format!("/{name}/scan"),
            format!(
                "no scan could be mapped ({} received, {} odometry messages on /{name}/odom)",
                node.core.report.scans_received,
                node.core.odometry.len()
            ),
        ));
    };
    slam.finish();
    let last = slam.trajectory().last().map_or(0.0, |p| p.time);
    node.publish(last)?;
    if !node.sink.flush(Duration::from_secs(2)) {
        eprintln!("mrmap robot {name}: not every subscriber acknowledged the last map");
    }
    let report = node.core.report.clone();
    if let (Some(staged), Some((slam, ..))) = (staged, &node.core.slam) {
        let map = slam.map().expect("a scan was mapped");
        MapServerMap::from_occupancy(map).save(&staged.path("map.yaml")?, None)?;
        trajectory_csv::write(
            &staged.path("trajectory.csv")?,
            slam.trajectory().iter().map(|p| (p.time, &p.pose)),
        )?;
        write_json(&staged.path("robot.json")?, &report)?;
        staged.commit()?;
    }
    eprintln!(
        "mrmap robot {name}: {} scans received, {} mapped, {} dropped; {} maps published",
        report.scans_received, report.scans_mapped, report.scans_dropped, report.maps_published
    );
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros2::msgs::{Header, Pose3};
    use std::f64::consts::PI;

    const BEAMS: usize = 360;

    fn options() -> RobotOptions {
        RobotOptions {
            name: "r".into(),
            domain: 0,
            slam: SlamOptions::for_logs(),
            mount: Some(Pose2::identity()),
            map_period: 1.0,
            idle: 5.0,
            duration: None,
            out: None,
        }
    }

    /// A scan of a 4 × 4 m room centred on the origin from `pose`.
    fn scan_of_room(time: f64, pose: &Pose2, beams: usize) -> LaserScan {
        let increment = 2.0 * PI / beams as f64;
        let (x, y) = (pose.translation.x, pose.translation.y);
        let ranges = (0..beams)
            .map(|k| {
                let bearing = pose.rotation.angle() - PI + k as f64 * increment;
                let (dx, dy) = (bearing.cos(), bearing.sin());
                let along = |p: f64, d: f64| {
                    if d.abs() < 1e-12 {
                        f64::INFINITY
                    } else {
                        ((2.0f64.copysign(d)) - p) / d
                    }
                };
                along(x, dx).min(along(y, dy)) as f32
            })
            .collect();
        LaserScan {
            header: Header::at(super::super::msgs::nanos_of_seconds(time), "r/laser"),
            angle_min: -PI as f32,
            angle_max: (PI - increment) as f32,
            angle_increment: increment as f32,
            range_min: 0.05,
            range_max: 10.0,
            ranges,
            ..LaserScan::default()
        }
    }

    fn odometry(time: f64, pose: &Pose2) -> Odometry {
        Odometry {
            header: Header::at(super::super::msgs::nanos_of_seconds(time), "r/odom"),
            child_frame_id: "r/base_link".into(),
            pose: Pose3::from_planar(pose),
            ..Odometry::default()
        }
    }

    /// The robot drives along x at 0.5 m/s, turning slowly.
    fn truth(time: f64) -> Pose2 {
        Pose2::new(
            nalgebra::Vector2::new(-1.5 + 0.5 * time, 0.1 * time),
            0.2 * time,
        )
    }

    #[test]
    fn scans_are_mapped_at_the_odometry_of_their_stamps() {
        let mut core = RobotCore::new(options());
        for k in 0..=30 {
            let t = 1.0 + 0.1 * k as f64;
            core.odometry(odometry(t, &truth(t)));
        }
        // Between the odometry's samples, and one before its first.
        for k in 0..29 {
            let t = 1.05 + 0.1 * k as f64;
            core.scan(scan_of_room(t, &truth(t), BEAMS));
        }
        core.scan(scan_of_room(0.5, &truth(0.5), BEAMS));
        assert!(core.map_waiting());
        assert_eq!(core.report.scans_received, 30);
        assert_eq!(core.report.scans_mapped, 29);
        assert_eq!(core.report.scans_dropped, 1, "the scan before any odometry");
        let (slam, ..) = core.slam.as_ref().unwrap();
        // The map frame is the odometry frame: with exact odometry the poses stay on the truth.
        for p in slam.trajectory() {
            let off = (p.pose.translation.vector - truth(p.time).translation.vector).norm();
            assert!(off < 0.03, "at {:.2} s: {off:.4} m off", p.time);
        }
        // The first scan is placed at its odometry, halfway between two samples.
        let first = &slam.trajectory()[0];
        let off = (first.pose.translation.vector - truth(1.05).translation.vector).norm();
        assert!(
            off < 1e-6,
            "the first scan's pose is {off} m from its odometry"
        );
        assert_eq!(core.report.mount_source, "options");
    }

    #[test]
    fn a_scan_waits_for_the_odometry_past_its_stamp() {
        let mut core = RobotCore::new(options());
        core.odometry(odometry(0.0, &truth(0.0)));
        core.scan(scan_of_room(0.05, &truth(0.05), BEAMS));
        assert!(!core.map_waiting(), "mapped before its odometry came");
        assert_eq!(core.waiting.len(), 1);
        core.odometry(odometry(0.1, &truth(0.1)));
        assert!(core.map_waiting());
        assert_eq!(core.report.scans_mapped, 1);
    }

    #[test]
    fn a_scan_unlike_the_first_is_dropped() {
        let mut core = RobotCore::new(options());
        for k in 0..=3 {
            let t = 0.1 * k as f64;
            core.odometry(odometry(t, &truth(t)));
        }
        core.scan(scan_of_room(0.05, &truth(0.05), BEAMS));
        core.scan(scan_of_room(0.15, &truth(0.15), BEAMS / 2));
        let mut short = scan_of_room(0.25, &truth(0.25), BEAMS);
        short.ranges.truncate(100);
        core.scan(short);
        core.map_waiting();
        assert_eq!(
            (core.report.scans_mapped, core.report.scans_dropped),
            (1, 2)
        );
    }

    #[test]
    fn the_mount_comes_from_tf_static_when_not_given() {
        let laser = Pose2::new(nalgebra::Vector2::new(0.2, -0.05), 0.1);
        let statics = vec![
            TransformStamped::planar(0, "r/base_link", "r/camera", &Pose2::identity()),
            TransformStamped::planar(0, "/r/base_link", "r/laser", &laser),
        ];
        let found = mount_in(&statics, "r/base_link", "r/laser").unwrap();
        assert!((found.translation.vector - laser.translation.vector).norm() < 1e-9);
        assert!((found.rotation.angle() - 0.1).abs() < 1e-9);
        assert!(mount_in(&statics, "r/base_link", "r/sonar").is_none());

        let mut core = RobotCore::new(RobotOptions {
            mount: None,
            ..options()
        });
        core.statics = statics;
        for k in 0..=2 {
            let t = 0.1 * k as f64;
            core.odometry(odometry(t, &truth(t)));
        }
        core.scan(scan_of_room(0.05, &(truth(0.05) * laser), BEAMS));
        assert!(core.map_waiting());
        assert_eq!(core.report.mount_source, "/tf_static");
        let (_, layout, _) = core.slam.as_ref().unwrap();
        assert!((layout.mount.translation.x - 0.2).abs() < 1e-9);
    }
}
