//! A bag's laser scans paired with the robot's odometry, in the form SLAM takes: the topics found
//! by type (or named), each scan given the odometry pose at its stamp (interpolated between the
//! two odometry samples around it), the laser's mounting from `/tf_static`.

use super::bag::Bag;
use super::msgs::{LaserScan, Odometry, RosMessage, TfMessage};
use crate::error::{Error, Result};
use crate::pose::{Pose2, pose, xy_theta};
use crate::slam::BeamLayout;
use std::collections::HashMap;

/// Where the robot's motion comes from.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum OdometrySource {
    /// The one `nav_msgs/msg/Odometry` topic (not a `ground_truth` one), else `/tf`.
    #[default]
    Found,
    /// This Odometry topic.
    Topic(String),
    /// `/tf`: the transform whose child is the laser's base frame.
    Tf,
}

/// Which topics to read.
#[derive(Debug, Clone, Default)]
pub struct BagTopics {
    /// The LaserScan topic; default the one there is (or `/<robot>/scan`).
    pub scan: Option<String>,
    /// The odometry.
    pub odometry: OdometrySource,
    /// A robot of a multi-robot bag (mrmap's own): `/<robot>/scan`, `/<robot>/odom` and
    /// `/<robot>/ground_truth`.
    pub robot: Option<String>,
}

/// What was read.
#[derive(Debug, Clone)]
pub struct BagScans {
    /// The scan topic read.
    pub scan_topic: String,
    /// Where the odometry came from (a topic, or `/tf (odom → base_link)`).
    pub odometry_source: String,
    /// The beams (mount from `/tf_static`).
    pub layout: BeamLayout,
    /// (stamp in s, odometry pose of the base, ranges) per scan.
    pub scans: Vec<(f64, Pose2, Vec<f32>)>,
    /// True poses at the scans, from a `ground_truth` Odometry topic, placed so the first
    /// coincides with the first odometry pose (the SLAM's frame).
    pub reference: Option<Vec<Pose2>>,
    /// Scans dropped because the odometry does not cover their stamp.
    pub uncovered: usize,
}

/// A pose at a time, for interpolation.
#[derive(Debug, Clone, Copy)]
struct Stamped {
    time: f64,
    pose: Pose2,
}

fn interpolate(track: &[Stamped], t: f64) -> Option<Pose2> {
    let k = track.partition_point(|s| s.time < t);
    if k < track.len() && track[k].time == t {
        return Some(track[k].pose);
    }
    if k == 0 || k == track.len() {
        return None;
    }
    let (a, b) = (track[k - 1], track[k]);
    let u = (t - a.time) / (b.time - a.time);
    let (ax, ay, ath) = xy_theta(&a.pose);
    let (bx, by, bth) = xy_theta(&b.pose);
    let dth = crate::pose::normalize_angle(bth - ath);
    Some(pose(ax + u * (bx - ax), ay + u * (by - ay), ath + u * dth))
}

fn names_of(topics: &[&super::bag::Topic]) -> String {
    topics
        .iter()
        .map(|t| t.name.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

fn listing(bag: &Bag) -> String {
    if bag.topics().is_empty() {
        return "it holds no topics".into();
    }
    let all: Vec<String> = bag
        .topics()
        .iter()
        .map(|t| format!("{} ({})", t.name, t.type_name))
        .collect();
    format!("it holds {}", all.join(", "))
}

/// The topic of `type_name` called `named`, or the only one there is.
fn choose_topic(bag: &Bag, named: Option<&str>, type_name: &str, flag: &str) -> Result<String> {
    if let Some(name) = named {
        return match bag.topic(name) {
            Some(t) if t.type_name == type_name => Ok(t.name.clone()),
            Some(t) => Err(Error::bad_input(
                bag.path(),
                format!("topic {name} is of type {}, not {type_name}", t.type_name),
            )),
            None => Err(Error::bad_input(
                bag.path(),
                format!("no topic {name}: {}", listing(bag)),
            )),
        };
    }
    let candidates = bag.topics_of_type(type_name);
    match candidates.as_slice() {
        [one] => Ok(one.name.clone()),
        [] => Err(Error::bad_input(
            bag.path(),
            format!("no {type_name} topic: {}", listing(bag)),
        )),
        many => Err(Error::bad_input(
            bag.path(),
            format!(
                "{} {type_name} topics ({}): choose one with {flag}",
                many.len(),
                names_of(many)
            ),
        )),
    }
}

fn decode<M: RosMessage>(bag: &Bag, topic: &str, index: usize, bytes: &[u8]) -> Result<M> {
    M::from_cdr(bytes).map_err(|e| {
        Error::bad_input(
            bag.path(),
            format!("topic {topic}: message {index} is not a {}: {e}", M::TYPE),
        )
    })
}

/// The static transforms: child frame → (parent frame, child's pose in the parent).
fn static_transforms(bag: &Bag) -> Result<HashMap<String, (String, Pose2)>> {
    let mut out = HashMap::new();
    if bag
        .topic("/tf_static")
        .is_none_or(|t| t.type_name != TfMessage::TYPE)
    {
        return Ok(out);
    }
    let mut index = 0;
    bag.read(&["/tf_static"], &mut |topic, _, bytes| {
        let m: TfMessage = decode(bag, topic, index, bytes)?;
        index += 1;
        for t in m.transforms {
            out.insert(
                strip_slash(&t.child_frame_id),
                (strip_slash(&t.header.frame_id), t.transform.planar()),
            );
        }
        Ok(())
    })?;
    Ok(out)
}

/// tf2 ignores a leading slash on frame names (a ROS 1 habit); so does this.
fn strip_slash(frame: &str) -> String {
    frame.trim_start_matches('/').to_string()
}

/// The laser's pose in `base`, walking up the static tree from `laser`; the frame reached when
/// `base` is not met (or `laser` itself, with no static parent) and the pose in it.
fn mount_in(
    statics: &HashMap<String, (String, Pose2)>,
    laser: &str,
    base: Option<&str>,
) -> (String, Pose2) {
    let mut frame = laser.to_string();
    let mut pose_in_frame = Pose2::identity();
    for _ in 0..64 {
        if Some(frame.as_str()) == base {
            break;
        }
        let Some((parent, child_in_parent)) = statics.get(&frame) else {
            break;
        };
        pose_in_frame = child_in_parent * pose_in_frame;
        frame = parent.clone();
    }
    (frame, pose_in_frame)
}

/// Reads the scans of `bag` with their odometry.
pub fn read_scans(bag: &Bag, which: &BagTopics, max_range: Option<f64>) -> Result<BagScans> {
    let robot_topic = |leaf: &str| which.robot.as_ref().map(|r| format!("/{r}/{leaf}"));
    let scan_named = which.scan.clone().or_else(|| robot_topic("scan"));
    let scan_topic = choose_topic(bag, scan_named.as_deref(), LaserScan::TYPE, "--scan")?;
    if bag.topic(&scan_topic).is_some_and(|t| t.count == 0) {
        return Err(Error::bad_input(
            bag.path(),
            format!("topic {scan_topic}: no messages, nothing to map"),
        ));
    }
    let odometry = match &which.odometry {
        OdometrySource::Topic(t) => Some(choose_topic(bag, Some(t), Odometry::TYPE, "--odom")?),
        OdometrySource::Tf => None,
        OdometrySource::Found => match robot_topic("odom") {
            Some(t) => Some(choose_topic(bag, Some(&t), Odometry::TYPE, "--odom")?),
            None => {
                let found: Vec<_> = bag
                    .topics_of_type(Odometry::TYPE)
                    .into_iter()
                    .filter(|t| !t.name.contains("ground_truth"))
                    .collect();
                match found.as_slice() {
                    [one] => Some(one.name.clone()),
                    [] if bag.topic("/tf").is_some() => None,
                    [] => {
                        return Err(Error::bad_input(
                            bag.path(),
                            format!(
                                "no odometry: no {} topic and no /tf; {}",
                                Odometry::TYPE,
                                listing(bag)
                            ),
                        ));
                    }
                    many => {
                        return Err(Error::bad_input(
                            bag.path(),
                            format!(
                                "{} odometry topics ({}): choose one with --odom, or --tf",
                                many.len(),
                                names_of(many)
                            ),
                        ));
                    }
                }
            }
        },
    };
    let truth_topic = match robot_topic("ground_truth") {
        Some(t) => bag
            .topic(&t)
            .filter(|t| t.type_name == Odometry::TYPE)
            .map(|t| t.name.clone()),
        None => {
            let found: Vec<_> = bag
                .topics_of_type(Odometry::TYPE)
                .into_iter()
                .filter(|t| t.name.contains("ground_truth"))
                .collect();
            (found.len() == 1).then(|| found[0].name.clone())
        }
    };
    if odometry.is_none()
        && bag
            .topic("/tf")
            .is_none_or(|t| t.type_name != TfMessage::TYPE)
    {
        return Err(Error::bad_input(
            bag.path(),
            format!(
                "--tf: no /tf topic of type {}; {}",
                TfMessage::TYPE,
                listing(bag)
            ),
        ));
    }

    // One pass over the scans, the odometry and the truth.
    let mut wanted: Vec<&str> = vec![scan_topic.as_str()];
    if let Some(t) = &odometry {
        wanted.push(t);
    } else {
        wanted.push("/tf");
    }
    if let Some(t) = &truth_topic {
        wanted.push(t);
    }
    let mut scans: Vec<(f64, LaserScan)> = Vec::new();
    let mut odom_track: Vec<Stamped> = Vec::new();
    let mut truth_track: Vec<Stamped> = Vec::new();
    let mut odom_child: Option<String> = None;
    // With --tf: every dynamic transform, child → [(time, parent, pose)].
    let mut dynamic: HashMap<String, Vec<(f64, String, Pose2)>> = HashMap::new();
    let mut counts: HashMap<String, usize> = HashMap::new();
    bag.read(&wanted, &mut |topic, _, bytes| {
        let index = counts.entry(topic.to_string()).or_default();
        let k = *index;
        *index += 1;
        if topic == scan_topic {
            let scan: LaserScan = decode(bag, topic, k, bytes)?;
            scans.push((scan.header.stamp.seconds(), scan));
        } else if Some(topic) == odometry.as_deref() {
            let m: Odometry = decode(bag, topic, k, bytes)?;
            odom_child.get_or_insert_with(|| strip_slash(&m.child_frame_id));
            odom_track.push(Stamped {
                time: m.header.stamp.seconds(),
                pose: m.pose.planar(),
            });
        } else if Some(topic) == truth_topic.as_deref() {
            let m: Odometry = decode(bag, topic, k, bytes)?;
            truth_track.push(Stamped {
                time: m.header.stamp.seconds(),
                pose: m.pose.planar(),
            });
        } else if topic == "/tf" {
            let m: TfMessage = decode(bag, topic, k, bytes)?;
            for t in m.transforms {
                dynamic
                    .entry(strip_slash(&t.child_frame_id))
                    .or_default()
                    .push((
                        t.header.stamp.seconds(),
                        strip_slash(&t.header.frame_id),
                        t.transform.planar(),
                    ));
            }
        }
        Ok(())
    })?;
    let Some((_, first)) = scans.first() else {
        return Err(Error::bad_input(
            bag.path(),
            format!("topic {scan_topic}: no messages, nothing to map"),
        ));
    };
    let laser_frame = strip_slash(&first.header.frame_id);
    let statics = static_transforms(bag)?;
    let (mount, odometry_source) = match &odometry {
        Some(topic) => {
            let (_, mount) = mount_in(&statics, &laser_frame, odom_child.as_deref());
            (mount, topic.clone())
        }
        None => {
            // The base is the first frame up the static tree from the laser that /tf moves.
            let mut frame = laser_frame.clone();
            let mut mount = Pose2::identity();
            for _ in 0..64 {
                if dynamic.contains_key(&frame) {
                    break;
                }
                let Some((parent, child_in_parent)) = statics.get(&frame) else {
                    break;
                };
                mount = child_in_parent * mount;
                frame = parent.clone();
            }
            let Some(moves) = dynamic.get(&frame) else {
                return Err(Error::bad_input(
                    bag.path(),
                    format!(
                        "--tf: no transform in /tf moves the laser's frame `{laser_frame}` or a frame above it in /tf_static"
                    ),
                ));
            };
            let parent = moves[0].1.clone();
            odom_track = moves
                .iter()
                .filter(|(_, p, _)| *p == parent)
                .map(|&(time, _, pose)| Stamped { time, pose })
                .collect();
            (mount, format!("/tf ({parent} → {frame})"))
        }
    };
    odom_track.sort_by(|a, b| a.time.total_cmp(&b.time));
    truth_track.sort_by(|a, b| a.time.total_cmp(&b.time));
    if odom_track.is_empty() {
        return Err(Error::bad_input(
            bag.path(),
            format!("{odometry_source}: no odometry messages"),
        ));
    }

    let (min_angle, increment, beams) = (
        first.angle_min as f64,
        first.angle_increment as f64,
        first.ranges.len(),
    );
    let layout = BeamLayout {
        mount,
        ..BeamLayout::centred(
            min_angle,
            increment,
            max_range.unwrap_or(first.range_max as f64),
        )
    };
    let mut out = Vec::with_capacity(scans.len());
    let mut truth = Vec::new();
    let mut uncovered = 0;
    for (k, (time, scan)) in scans.into_iter().enumerate() {
        check_scan(bag, &scan_topic, k, &scan, (min_angle, increment, beams))?;
        let Some(at) = interpolate(&odom_track, time) else {
            uncovered += 1;
            continue;
        };
        if !truth_track.is_empty() {
            match interpolate(&truth_track, time) {
                Some(t) => truth.push(t),
                None => {
                    uncovered += 1;
                    continue;
                }
            }
        }
        let min = scan.range_min;
        let ranges = scan
            .ranges
            .into_iter()
            .map(|r| if r < min { f32::NAN } else { r })
            .collect();
        out.push((time, at, ranges));
    }
    if out.is_empty() {
        return Err(Error::bad_input(
            bag.path(),
            format!(
                "topic {scan_topic}: no scan falls within the odometry's time span ({odometry_source})"
            ),
        ));
    }
    let reference = (!truth.is_empty()).then(|| {
        let place = out[0].1 * truth[0].inverse();
        truth.iter().map(|t| place * t).collect()
    });
    Ok(BagScans {
        scan_topic,
        odometry_source,
        layout,
        scans: out,
        reference,
        uncovered,
    })
}

fn check_scan(
    bag: &Bag,
    topic: &str,
    k: usize,
    scan: &LaserScan,
    (min_angle, increment, beams): (f64, f64, usize),
) -> Result<()> {
    let bad =
        |what: String| Error::bad_input(bag.path(), format!("topic {topic}: message {k} {what}"));
    let angles_finite = [scan.angle_min, scan.angle_max, scan.angle_increment]
        .iter()
        .all(|a| a.is_finite());
    if !angles_finite || scan.angle_increment == 0.0 {
        return Err(bad(format!(
            "has angles {}..{} by {}: not a scan",
            scan.angle_min, scan.angle_max, scan.angle_increment
        )));
    }
    // Drivers differ on whether angle_max is the last beam's bearing or one increment past it.
    let described = (scan.angle_max - scan.angle_min) as f64 / scan.angle_increment as f64 + 1.0;
    let n = scan.ranges.len() as f64;
    if (n - described).abs() > 1.0 + 1e-3 || scan.ranges.is_empty() {
        return Err(bad(format!(
            "has {} ranges, but its angles ({:.4}..{:.4} rad by {:.6}) describe {:.0}",
            scan.ranges.len(),
            scan.angle_min,
            scan.angle_max,
            scan.angle_increment,
            described
        )));
    }
    if scan.ranges.len() != beams
        || scan.angle_min as f64 != min_angle
        || scan.angle_increment as f64 != increment
    {
        return Err(bad(format!(
            "has {} beams from {:.4} rad by {:.6}, but the first scan has {beams} from {min_angle:.4} by {increment:.6}",
            scan.ranges.len(),
            scan.angle_min,
            scan.angle_increment
        )));
    }
    Ok(())
}
