//! The plots a researcher looks at after a run, in `pictures/` as PNG and SVG: the merged maps'
//! coverage and F1 over time, each robot's SLAM error over time, the exchange's timeline, and
//! each pair's merge error over time with its validation state.

use super::report::{MergeOverTime, TimelinePoint};
use crate::error::Result;
use crate::exchange::events::Event;
use crate::merge::temporal::PairState;
use crate::pictures::ROBOT_COLOURS;
use crate::pictures::plot::{Figure, Line, Marker, Panel, Series, save_figure};
use crate::pose::{Pose2, xy_theta};
use crate::robot::RobotAgent;
use std::path::Path;

const GREY: [u8; 3] = [90, 90, 90];

/// Every plot of a run into `dir`.
#[allow(clippy::too_many_arguments)]
pub(super) fn write_all(
    dir: &Path,
    names: &[String],
    robots: &[RobotAgent],
    truth_at_scans: &[Vec<Pose2>],
    events: &[Event],
    timeline: &[TimelinePoint],
    merges: &[MergeOverTime],
    end: f64,
) -> Result<()> {
    global_over_time(dir, timeline, names, end)?;
    let tracks: Vec<SlamTrack> = names
        .iter()
        .zip(robots)
        .zip(truth_at_scans)
        .map(|((name, robot), truth)| SlamTrack {
            name,
            times: robot.trajectory().iter().map(|p| p.time).collect(),
            estimate: robot.trajectory().iter().map(|p| p.pose).collect(),
            truth,
        })
        .collect();
    slam_error(dir, &tracks, names, end)?;
    exchange_timeline(dir, events, names, end)?;
    merge_errors(dir, merges, end)
}

fn robot_colour(names: &[String], name: &str) -> [u8; 3] {
    names
        .iter()
        .position(|n| n == name)
        .map_or(GREY, |i| ROBOT_COLOURS[i % ROBOT_COLOURS.len()])
}

/// `global_over_time`: each merger's coverage (solid) and occupied F1 (dashed), held between
/// publications.
fn global_over_time(
    dir: &Path,
    timeline: &[TimelinePoint],
    names: &[String],
    end: f64,
) -> Result<()> {
    let mut mergers: Vec<&str> = timeline.iter().map(|t| t.by.as_str()).collect();
    mergers.sort();
    mergers.dedup();
    let mut series = Vec::new();
    for m in mergers {
        let colour = robot_colour(names, m);
        let points = |f: fn(&TimelinePoint) -> f64| -> Vec<(f64, f64)> {
            timeline
                .iter()
                .filter(|t| t.by == m)
                .map(|t| (t.time, f(t)))
                .collect()
        };
        series.push(
            Series::line(
                format!("{m} coverage"),
                colour,
                Line::Step,
                points(|t| t.coverage),
            )
            .with_marker(Marker::Dot),
        );
        series.push(Series::line(
            format!("{m} F1"),
            colour,
            Line::DashedStep,
            points(|t| t.occupied_f1),
        ));
    }
    let title = if series.is_empty() {
        "no merged map was published during the run"
    } else {
        "merged maps over time: coverage (solid) and occupied F1, 1 cell (dashed)"
    };
    save_figure(
        &Figure {
            title: title.into(),
            end,
            panels: vec![Panel::new("share", series).with_range(0.0, 1.0)],
        },
        &dir.join("global_over_time"),
    )
}

/// One robot's SLAM estimate and truth at its scans (both in its map frame), with the times.
struct SlamTrack<'a> {
    /// The robot.
    name: &'a str,
    /// Scan times (s).
    times: Vec<f64>,
    /// SLAM poses at the scans.
    estimate: Vec<Pose2>,
    /// True poses at the scans.
    truth: &'a [Pose2],
}

/// `slam_error`: each robot's position and heading error against the truth over time.
fn slam_error(dir: &Path, tracks: &[SlamTrack], names: &[String], end: f64) -> Result<()> {
    let mut position = Vec::new();
    let mut heading = Vec::new();
    for t in tracks {
        let colour = robot_colour(names, t.name);
        let (mut p, mut h) = (Vec::new(), Vec::new());
        for ((time, est), truth) in t.times.iter().zip(&t.estimate).zip(t.truth) {
            let (ex, ey, eth) = xy_theta(est);
            let (tx, ty, tth) = xy_theta(truth);
            p.push((*time, (ex - tx).hypot(ey - ty)));
            h.push((*time, crate::pose::angle_distance(eth, tth).to_degrees()));
        }
        position.push(Series::line(t.name, colour, Line::Solid, p));
        heading.push(Series::line(t.name, colour, Line::Solid, h));
    }
    save_figure(
        &Figure {
            title: "SLAM error against the truth, in each robot's map frame".into(),
            end,
            panels: vec![
                Panel::new("position error (m)", position),
                Panel::new("heading error (°)", heading),
            ],
        },
        &dir.join("slam_error"),
    )
}

/// `exchange_timeline`: per robot (and the server), the maps it sent, received and failed to
/// send, and the pairs it aligned, over time.
fn exchange_timeline(dir: &Path, events: &[Event], names: &[String], end: f64) -> Result<()> {
    let mut rows: Vec<String> = names.to_vec();
    let row = |rows: &mut Vec<String>, name: &str| -> f64 {
        match rows.iter().position(|r| r == name) {
            Some(i) => i as f64,
            None => {
                rows.push(name.to_string());
                (rows.len() - 1) as f64
            }
        }
    };
    // Each kind a little above or below its robot's row, so that marks at one time stay apart.
    let (mut sends, mut receives, mut failures, mut merges) = (vec![], vec![], vec![], vec![]);
    for e in events {
        match e {
            Event::Send { time, from, .. } => sends.push((*time, row(&mut rows, from) + 0.24)),
            Event::Receive { time, to, .. } => receives.push((*time, row(&mut rows, to) + 0.08)),
            Event::Failure { time, from, .. } => {
                failures.push((*time, row(&mut rows, from) - 0.08))
            }
            Event::Merge { time, by, .. } => merges.push((*time, row(&mut rows, by) - 0.24)),
            Event::FirstSighting { .. } | Event::Publish { .. } => {}
        }
    }
    let series = vec![
        Series::line("sent", [0, 110, 200], Line::None, sends).with_marker(Marker::Triangle),
        Series::line("received", [0, 150, 60], Line::None, receives).with_marker(Marker::Dot),
        Series::line("failed", [220, 0, 0], Line::None, failures).with_marker(Marker::Cross),
        Series::line("pair aligned", [120, 60, 170], Line::None, merges).with_marker(Marker::Ring),
    ];
    let mut panel = Panel::new("", series);
    panel.rows = rows;
    save_figure(
        &Figure {
            title: "the exchange over time: maps sent, received, failed, and pairs aligned".into(),
            end,
            panels: vec![panel],
        },
        &dir.join("exchange_timeline"),
    )
}

/// `merge_errors`: per pair, the rotation and translation error of each alignment against the
/// truth (rings while the pair is pending, discs once it is valid), over time; a merger's
/// alignments are its own series.
fn merge_errors(dir: &Path, merges: &[MergeOverTime], end: f64) -> Result<()> {
    let mut keys: Vec<(String, String, String)> = merges
        .iter()
        .map(|m| (m.by.clone(), m.a.clone(), m.b.clone()))
        .collect();
    keys.sort();
    keys.dedup();
    // Ten colours that stay apart (matplotlib's "tab10").
    let palette = [
        [31, 119, 180],
        [255, 127, 14],
        [44, 160, 44],
        [214, 39, 40],
        [148, 103, 189],
        [140, 86, 75],
        [227, 119, 194],
        [127, 127, 127],
        [188, 189, 34],
        [23, 190, 207],
    ];
    let (mut rotation, mut translation) = (Vec::new(), Vec::new());
    for (k, (by, a, b)) in keys.iter().enumerate() {
        let colour = palette[k % palette.len()];
        let of_pair: Vec<&MergeOverTime> = merges
            .iter()
            .filter(|m| (&m.by, &m.a, &m.b) == (by, a, b))
            .collect();
        let label = if keys.iter().all(|key| &key.0 == by) {
            format!("{a}–{b}")
        } else {
            format!("{a}–{b} at {by}")
        };
        let add = |to: &mut Vec<Series>, f: fn(&MergeOverTime) -> Option<f64>| {
            let pick = |valid: bool| -> Vec<(f64, f64)> {
                of_pair
                    .iter()
                    .filter(|m| (m.state == PairState::Valid) == valid)
                    .filter_map(|m| f(m).map(|v| (m.time, v)))
                    .collect()
            };
            let all: Vec<(f64, f64)> = of_pair
                .iter()
                .filter_map(|m| f(m).map(|v| (m.time, v)))
                .collect();
            to.push(Series::line(label.clone(), colour, Line::Solid, all));
            to.push(Series::line("", colour, Line::None, pick(false)).with_marker(Marker::Ring));
            to.push(Series::line("", colour, Line::None, pick(true)).with_marker(Marker::Dot));
        };
        add(&mut rotation, |m| m.rotation_error_deg);
        add(&mut translation, |m| m.translation_error_m);
    }
    let title = if keys.is_empty() {
        "no pair was aligned during the run"
    } else {
        "each alignment's error against the truth: rings pending, discs valid"
    };
    save_figure(
        &Figure {
            title: title.into(),
            end,
            panels: vec![
                Panel::new("rotation error (°)", rotation),
                Panel::new("translation error (m)", translation),
            ],
        },
        &dir.join("merge_errors"),
    )
}
