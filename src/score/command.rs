//! `mrmap score MAP --truth TRUTH [--pose x,y,theta | --align] [--json OUT] [--picture OUT]`.

use super::metrics::{MapScore, score_map};
use crate::error::{Error, Result};
use crate::grid::MapServerMap;
use crate::io::atomic::write_json;
use crate::merge::{AlignOptions, AlignStatus, align};
use crate::pictures::{Picture, save_png};
use crate::pose::{Pose2, pose, xy_theta};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// How the map's frame is placed in the truth's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Placement {
    /// A known pose (the simulator's `start_pose_world`).
    Pose(Pose2),
    /// Found by the merge engine.
    Align,
}

/// What was scored and how.
#[derive(Debug, Clone, Serialize)]
pub struct ScoreReport {
    /// The map file.
    pub map: String,
    /// The truth file.
    pub truth: String,
    /// `pose` or `align`.
    pub placement: &'static str,
    /// The pose of the map's frame in the truth's frame used (m, m, rad).
    pub map_in_truth: [f64; 3],
    /// Every metric.
    pub score: MapScore,
}

/// Parses `x,y,theta` (metres, metres, radians).
pub fn parse_pose(text: &str) -> Result<Pose2> {
    let bad = |m: String| Error::bad_input("--pose", m);
    let v: Vec<f64> = text
        .split(',')
        .map(|f| f.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|e| bad(format!("`{text}`: {e} (expected x,y,theta in m, m, rad)")))?;
    match v[..] {
        [x, y, t] if v.iter().all(|a| a.is_finite()) => Ok(pose(x, y, t)),
        _ => Err(bad(format!(
            "`{text}`: expected three finite numbers x,y,theta (m, m, rad)"
        ))),
    }
}

/// Scores `map` against `truth` (each refused over `max_cells`), writes the requested outputs,
/// returns the report.
pub fn score_files(
    map_path: &Path,
    truth_path: &Path,
    placement: Placement,
    max_cells: usize,
    json: Option<&PathBuf>,
    picture: Option<&PathBuf>,
) -> Result<ScoreReport> {
    let map = MapServerMap::load_within(map_path, max_cells)?.to_occupancy();
    let truth = MapServerMap::load_within(truth_path, max_cells)?.to_occupancy();
    let map_in_truth = match placement {
        Placement::Pose(p) => p,
        Placement::Align => {
            let al = align(&truth, &map, &AlignOptions::default(), None);
            match (al.status, al.transform()) {
                (AlignStatus::Aligned, Some(t)) => t,
                _ => {
                    return Err(Error::bad_input(
                        map_path,
                        format!(
                            "--align: the map could not be placed in the truth: {}",
                            al.reason
                        ),
                    ));
                }
            }
        }
    };
    let score = score_map(&map, &map_in_truth, &truth);
    if score.known_cells == 0 {
        return Err(Error::bad_input(
            map_path,
            "the map, placed as given, does not overlap the truth at all",
        ));
    }
    let (x, y, t) = xy_theta(&map_in_truth);
    let report = ScoreReport {
        map: map_path.display().to_string(),
        truth: truth_path.display().to_string(),
        placement: match placement {
            Placement::Pose(_) => "pose",
            Placement::Align => "align",
        },
        map_in_truth: [x, y, t],
        score,
    };
    if let Some(path) = picture {
        let mut p = Picture::new(*truth.geometry());
        p.comparison(&map, &map_in_truth, &truth, 1.0);
        let title = map_path
            .file_name()
            .map_or("map".into(), |n| n.to_string_lossy().into_owned());
        save_png(&p.finish(&format!("{title} over the truth")), path)?;
    }
    if let Some(path) = json {
        write_json(path, &report)?;
    }
    Ok(report)
}
