//! The run's merged outputs: each robot's merged map (peer exchange), the global map with its
//! picture and pairs, and the plot of the global map's quality over time.

use super::record::Recorder;
use super::report::{GlobalReport, JsonPose, MergeLine};
use crate::error::Result;
use crate::exchange::{Exchange, MergedView, MergerId};
use crate::grid::{MapServerMap, OccupancyGrid};
use crate::io::atomic::StagedDir;
use crate::merge::FusionRule;
use crate::pictures::{Picture, ROBOT_COLOURS, known_part};
use crate::pose::Pose2;
use crate::robot::RobotAgent;
use crate::scenario::ExchangePolicy;
use crate::score::{score_map, transform_error};

/// A robot's merged map and the robots it holds.
pub(super) type Merged = Option<(Vec<usize>, OccupancyGrid)>;

/// `robots/<name>/merged.yaml` of every robot (peer exchange), at the robot's own cell size.
pub(super) fn write_merged_maps(
    staged: &StagedDir,
    exchange: &Exchange,
    robots: &[RobotAgent],
    names: &[String],
) -> Result<Vec<Merged>> {
    if !matches!(exchange.policy(), ExchangePolicy::Peer { .. }) {
        return Ok(vec![None; robots.len()]);
    }
    let mut out = Vec::with_capacity(robots.len());
    for (i, name) in names.iter().enumerate() {
        let Some(view) = exchange.merged_view(i, robots) else {
            out.push(None);
            continue;
        };
        MapServerMap::from_occupancy(&view.fused)
            .save(&staged.path(format!("robots/{name}/merged.yaml"))?, None)?;
        out.push(Some((view.contributors, view.fused)));
    }
    Ok(out)
}

/// `global.yaml` and `pictures/global.png`: the server's global map (centralized), the most
/// complete of the robots' `merged` maps (peer), or the final maps merged once (no exchange); at
/// `resolution`. Returns the report's `global` and `merges`.
#[allow(clippy::too_many_arguments)]
pub(super) fn write_global(
    staged: &StagedDir,
    exchange: &Exchange,
    robots: &[RobotAgent],
    robot_maps: &[OccupancyGrid],
    merged: &[Merged],
    recorder: &Recorder,
    starts: &[Pose2],
    truth: &OccupancyGrid,
    resolution: f64,
) -> Result<(GlobalReport, Vec<MergeLine>, OccupancyGrid, usize)> {
    let names: Vec<String> = robots.iter().map(|r| r.name.clone()).collect();
    let (made_by, frame, view, merges) = match exchange.policy() {
        ExchangePolicy::None => {
            offline(robot_maps, recorder, &names, resolution, exchange.fusion())?
        }
        ExchangePolicy::Peer { .. } => {
            // The most complete: most robots held, then most known cells.
            let best = (0..robots.len())
                .max_by_key(|&i| {
                    merged[i].as_ref().map_or((0, 0, 0), |(held, map)| {
                        (held.len(), known_cells(map), usize::MAX - i)
                    })
                })
                .unwrap_or(0);
            let view = exchange.merged_view_at(best, robots, resolution);
            let merges = pair_lines(exchange, MergerId::Robot(best), recorder, &names);
            (names[best].clone(), best, view, merges)
        }
        ExchangePolicy::Centralized { .. } => {
            let view = exchange.server_view_at(robots, resolution);
            let merges = pair_lines(exchange, MergerId::Server, recorder, &names);
            (
                crate::exchange::events::SERVER_NAME.to_string(),
                0,
                view,
                merges,
            )
        }
    };
    // Without any merge (a server that never heard from the first robot), the first robot's own map.
    let view = match view {
        Some(v) => v,
        None => alone(&robot_maps[frame], frame, resolution)?,
    };
    MapServerMap::from_occupancy(&view.fused).save(&staged.path("global.yaml")?, None)?;
    let mut p = Picture::new(known_part(&view.fused, 20));
    p.map(&view.fused, &Pose2::identity());
    // Each robot's trajectory, placed by its partial map's pose.
    for part in &view.parts {
        let poses: Vec<Pose2> = robots[part.owner]
            .trajectory()
            .iter()
            .map(|t| part.pose * t.pose)
            .collect();
        p.trajectory(
            &poses,
            ROBOT_COLOURS[part.owner % ROBOT_COLOURS.len()],
            &names[part.owner],
        );
    }
    p.save_with_svg(
        &format!(
            "global map at {resolution} m by {made_by}, frame of {}",
            names[frame]
        ),
        &staged.path("pictures/global.png")?,
    )?;
    let g = *view.fused.geometry();
    let global = GlobalReport {
        made_by,
        frame: names[frame].clone(),
        merged: view
            .contributors
            .iter()
            .map(|&o| names[o].clone())
            .collect(),
        resolution: g.resolution(),
        width: g.width(),
        height: g.height(),
        map: score_map(&view.fused, &starts[frame], truth),
    };
    Ok((global, merges, view.fused, frame))
}

fn known_cells(map: &OccupancyGrid) -> usize {
    map.states()
        .iter()
        .filter(|s| **s != crate::grid::CellState::Unknown)
        .count()
}

fn alone(map: &OccupancyGrid, owner: usize, resolution: f64) -> Result<MergedView> {
    let placed = [crate::grid::resample::PlacedGrid::unmoved(map)];
    let fused = crate::merge::fuse(&placed, resolution, FusionRule::Max).ok_or_else(|| {
        crate::Error::bad_input("global_resolution", "the global map would be empty")
    })?;
    Ok(MergedView {
        owners: vec![owner],
        poses: vec![Some(Pose2::identity())],
        contributors: vec![owner],
        parts: vec![crate::exchange::Part {
            owner,
            version: 0,
            pose: Pose2::identity(),
            map: map.clone(),
        }],
        fused,
    })
}

/// No exchange: every final map aligned with every other once, joined and fused.
fn offline(
    maps: &[OccupancyGrid],
    recorder: &Recorder,
    names: &[String],
    resolution: f64,
    rule: FusionRule,
) -> Result<(String, usize, Option<MergedView>, Vec<MergeLine>)> {
    use crate::merge::AlignOptions;
    use crate::merge::command::merge_maps;
    let outcome = merge_maps(maps, &AlignOptions::default(), resolution, rule, &[])?;
    let merges = outcome
        .alignments
        .iter()
        .map(|((a, b), al, millis)| {
            line(recorder, names, (*a, *b), al, al.transform(), None, *millis)
        })
        .collect();
    let parts = (0..maps.len())
        .filter_map(|i| {
            outcome.joined.poses[i].map(|pose| crate::exchange::Part {
                owner: i,
                version: 0,
                pose,
                map: maps[i].clone(),
            })
        })
        .collect::<Vec<_>>();
    let view = MergedView {
        owners: (0..maps.len()).collect(),
        contributors: parts.iter().map(|p| p.owner).collect(),
        poses: outcome.joined.poses,
        parts,
        fused: outcome.fused,
    };
    Ok(("offline".into(), 0, Some(view), merges))
}

fn pair_lines(
    exchange: &Exchange,
    by: MergerId,
    recorder: &Recorder,
    names: &[String],
) -> Vec<MergeLine> {
    exchange
        .pair_states(by)
        .iter()
        .map(|s| {
            line(
                recorder,
                names,
                (s.a, s.b),
                s.last,
                s.transform,
                Some(s.state),
                0.0,
            )
        })
        .collect()
}

fn line(
    recorder: &Recorder,
    names: &[String],
    (a, b): (usize, usize),
    alignment: &crate::merge::Alignment,
    used: Option<Pose2>,
    state: Option<crate::merge::temporal::PairState>,
    millis: f64,
) -> MergeLine {
    let truth = recorder.true_transform(a, b);
    let errors = used.map(|f| transform_error(&f, &truth));
    let best = alignment.hypotheses.first();
    MergeLine {
        a: names[a].clone(),
        b: names[b].clone(),
        status: alignment.status,
        state,
        reason: alignment.reason.clone(),
        found: used.as_ref().map(JsonPose::from),
        truth: JsonPose::from(&truth),
        rotation_error_deg: errors.map(|e| e.0),
        translation_error_m: errors.map(|e| e.1),
        acceptance: best.map(|h| h.acceptance),
        overlap_cells: best.map(|h| h.overlap_cells),
        millis,
    }
}
