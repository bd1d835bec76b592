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
pub(crate) struct Stamped {
    pub(crate) time: f64,
    pub(crate) pose: Pose2,
}

/// The pose of `track` (sorted by time) at `t`, interpolated between the samples around it;
/// `None` outside the track.
pub(crate) fn interpolate(track: &[Stamped], t: f64) -> Option<Pose2> {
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

/// tf2 ignores a leading slash on frame names (a ROS 1 habit); so does this.
fn strip_slash(frame: &str) -> String {
    frame.trim_start_matches('/').to_string()
}

/// Walks up the static tree from `laser` until `stop` says a frame is the one sought (or no
/// static parent is left): that frame, and the laser's pose in it.
fn walk_up(
    statics: &HashMap<String, (String, Pose2)>,
    laser: &str,
    stop: impl Fn(&str) -> bool,
) -> (String, Pose2) {
    let mut frame = laser.to_string();
    let mut pose_in_frame = Pose2::identity();
    // A static tree deeper than this is a cycle.
    for _ in 0..64 {
        if stop(&frame) {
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

fn bad(bag: &Bag, what: String) -> Error {
    Error::bad_input(bag.path(), what)
}

/// The odometry topic, or `None` for `/tf`.
fn odometry_topic(bag: &Bag, which: &BagTopics) -> Result<Option<String>> {
    let named = match &which.odometry {
        OdometrySource::Topic(t) => Some(t.clone()),
        OdometrySource::Tf => return Ok(None),
        OdometrySource::Found => which.robot.as_ref().map(|r| format!("/{r}/odom")),
    };
    if let Some(t) = named {
        return choose_topic(bag, Some(&t), Odometry::TYPE, "--odom").map(Some);
    }
    let found: Vec<_> = bag
        .topics_of_type(Odometry::TYPE)
        .into_iter()
        .filter(|t| !t.name.contains("ground_truth"))
        .collect();
    match found.as_slice() {
        [one] => Ok(Some(one.name.clone())),
        [] if bag.topic("/tf").is_some() => Ok(None),
        [] => Err(bad(
            bag,
            format!(
                "no odometry: no {} topic and no /tf; {}",
                Odometry::TYPE,
                listing(bag)
            ),
        )),
        many => Err(bad(
            bag,
            format!(
                "{} odometry topics ({}): choose one with --odom, or --tf",
                many.len(),
                names_of(many)
            ),
        )),
    }
}

/// The ground truth's topic, if the bag has one: `/<robot>/ground_truth`, or the only Odometry
/// topic named `…ground_truth…`.
fn truth_topic(bag: &Bag, which: &BagTopics) -> Option<String> {
    let truths: Vec<&str> = match &which.robot {
        Some(r) => {
            let name = format!("/{r}/ground_truth");
            return bag
                .topic(&name)
                .filter(|t| t.type_name == Odometry::TYPE)
                .map(|t| t.name.clone());
        }
        None => bag
            .topics_of_type(Odometry::TYPE)
            .into_iter()
            .filter(|t| t.name.contains("ground_truth"))
            .map(|t| t.name.as_str())
            .collect(),
    };
    match truths.as_slice() {
        [one] => Some(one.to_string()),
        _ => None,
    }
}

/// What one pass over the chosen topics gathered.
#[derive(Default)]
struct Tracks {
    scans: Vec<(f64, LaserScan)>,
    odometry: Vec<Stamped>,
    truth: Vec<Stamped>,
    /// The Odometry messages' child frame (the base the laser is mounted on).
    odometry_child: Option<String>,
    /// `/tf`'s transforms: child → [(time, parent, pose)].
    dynamic: HashMap<String, Vec<(f64, String, Pose2)>>,
    /// `/tf_static`'s: child → (parent, child's pose in the parent).
    statics: HashMap<String, (String, Pose2)>,
}

fn read_tracks(
    bag: &Bag,
    scan: &str,
    odometry: Option<&str>,
    truth: Option<&str>,
) -> Result<Tracks> {
    let mut wanted = vec![scan, odometry.unwrap_or("/tf")];
    wanted.extend(truth);
    // The static transforms come in the same pass, when the bag has them as TF messages.
    let statics = bag
        .topic("/tf_static")
        .is_some_and(|t| t.type_name == TfMessage::TYPE);
    if statics {
        wanted.push("/tf_static");
    }
    let mut tracks = Tracks::default();
    let mut counts: HashMap<String, usize> = HashMap::new();
    bag.read(&wanted, &mut |topic, _, bytes| {
        let index = counts.entry(topic.to_string()).or_default();
        let k = *index;
        *index += 1;
        if topic == scan {
            let m: LaserScan = decode(bag, topic, k, bytes)?;
            tracks.scans.push((m.header.stamp.seconds(), m));
        } else if Some(topic) == odometry {
            let m: Odometry = decode(bag, topic, k, bytes)?;
            tracks
                .odometry_child
                .get_or_insert_with(|| strip_slash(&m.child_frame_id));
            tracks.odometry.push(Stamped {
                time: m.header.stamp.seconds(),
                pose: m.pose.planar(),
            });
        } else if Some(topic) == truth {
            let m: Odometry = decode(bag, topic, k, bytes)?;
            tracks.truth.push(Stamped {
                time: m.header.stamp.seconds(),
                pose: m.pose.planar(),
            });
        } else if topic == "/tf_static" {
            let m: TfMessage = decode(bag, topic, k, bytes)?;
            for t in m.transforms {
                tracks.statics.insert(
                    strip_slash(&t.child_frame_id),
                    (strip_slash(&t.header.frame_id), t.transform.planar()),
                );
            }
        } else {
            let m: TfMessage = decode(bag, topic, k, bytes)?;
            for t in m.transforms {
                tracks
                    .dynamic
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
    Ok(tracks)
}

/// The laser's mount on the moving base, and (with `/tf`) the base's track: the first frame up
/// the static tree from the laser that `/tf` moves, relative to its parent there.
fn mount_and_base(
    bag: &Bag,
    tracks: &mut Tracks,
    odometry: Option<&str>,
    laser_frame: &str,
) -> Result<(Pose2, String)> {
    let statics = &tracks.statics;
    if let Some(topic) = odometry {
        let base = tracks.odometry_child.clone();
        let (_, mount) = walk_up(statics, laser_frame, |f| Some(f) == base.as_deref());
        return Ok((mount, topic.to_string()));
    }
    let (base, mount) = walk_up(statics, laser_frame, |f| tracks.dynamic.contains_key(f));
    let Some(moves) = tracks.dynamic.get(&base) else {
        return Err(bad(
            bag,
            format!(
                "--tf: no transform in /tf moves the laser's frame `{laser_frame}` or a frame above it in /tf_static"
            ),
        ));
    };
    let parent = moves[0].1.clone();
    tracks.odometry = moves
        .iter()
        .filter(|(_, p, _)| *p == parent)
        .map(|&(time, _, pose)| Stamped { time, pose })
        .collect();
    Ok((mount, format!("/tf ({parent} → {base})")))
}

/// Reads the scans of `bag` with their odometry.
pub fn read_scans(bag: &Bag, which: &BagTopics, max_range: Option<f64>) -> Result<BagScans> {
    let scan_named = which
        .scan
        .clone()
        .or_else(|| which.robot.as_ref().map(|r| format!("/{r}/scan")));
    let scan_topic = choose_topic(bag, scan_named.as_deref(), LaserScan::TYPE, "--scan")?;
    let no_scans = || {
        bad(
            bag,
            format!("topic {scan_topic}: no messages, nothing to map"),
        )
    };
    if bag.topic(&scan_topic).is_some_and(|t| t.count == 0) {
        return Err(no_scans());
    }
    let odometry = odometry_topic(bag, which)?;
    if odometry.is_none()
        && bag
            .topic("/tf")
            .is_none_or(|t| t.type_name != TfMessage::TYPE)
    {
        return Err(bad(
            bag,
            format!(
                "--tf: no /tf topic of type {}; {}",
                TfMessage::TYPE,
                listing(bag)
            ),
        ));
    }
    let truth = truth_topic(bag, which);
    let mut tracks = read_tracks(bag, &scan_topic, odometry.as_deref(), truth.as_deref())?;
    let Some((_, first)) = tracks.scans.first() else {
        return Err(no_scans());
    };
    let laser_frame = strip_slash(&first.header.frame_id);
    let (min_angle, increment, beams) = (
        first.angle_min as f64,
        first.angle_increment as f64,
        first.ranges.len(),
    );
    let range_max = first.range_max as f64;
    let (mount, odometry_source) =
        mount_and_base(bag, &mut tracks, odometry.as_deref(), &laser_frame)?;
    tracks.odometry.sort_by(|a, b| a.time.total_cmp(&b.time));
    tracks.truth.sort_by(|a, b| a.time.total_cmp(&b.time));
    if tracks.odometry.is_empty() {
        return Err(bad(bag, format!("{odometry_source}: no odometry messages")));
    }
    let layout = BeamLayout {
        mount,
        ..BeamLayout::centred(min_angle, increment, max_range.unwrap_or(range_max))
    };

    let mut scans = Vec::with_capacity(tracks.scans.len());
    let mut truth_at_scans = Vec::new();
    let mut uncovered = 0;
    for (k, (time, scan)) in std::mem::take(&mut tracks.scans).into_iter().enumerate() {
        check_scan(bag, &scan_topic, k, &scan, (min_angle, increment, beams))?;
        let Some(at) = interpolate(&tracks.odometry, time) else {
            uncovered += 1;
            continue;
        };
        let true_at = interpolate(&tracks.truth, time);
        if !tracks.truth.is_empty() && true_at.is_none() {
            uncovered += 1;
            continue;
        }
        truth_at_scans.extend(true_at);
        let min = scan.range_min;
        let ranges = scan
            .ranges
            .into_iter()
            .map(|r| if r < min { f32::NAN } else { r })
            .collect();
        scans.push((time, at, ranges));
    }
    if scans.is_empty() {
        return Err(bad(
            bag,
            format!(
                "topic {scan_topic}: no scan falls within the odometry's time span ({odometry_source})"
            ),
        ));
    }
    // The truth placed so that its first pose is the first odometry pose: the SLAM's frame.
    let reference = (!truth_at_scans.is_empty()).then(|| {
        let place = scans[0].1 * truth_at_scans[0].inverse();
        truth_at_scans.iter().map(|t| place * t).collect()
    });
    Ok(BagScans {
        scan_topic,
        odometry_source,
        layout,
        scans,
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
