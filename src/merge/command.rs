//! `mrmap merge`: map_server maps in, one merged map and a report out. Every pair is aligned, the
//! maps join map 0 through their most reliable pairs, and those that joined are fused in map 0's
//! frame. The outputs are written only when every input was read and checked.

use super::align::{
    AlignOptions, AlignStatus, Alignment, Hypothesis, PreparedMaps, align_prepared, cell_sizes,
};
use super::fuse::{FusionRule, fuse};
use super::multi::{Joined, LoopCheck, edges, join};
use crate::error::{Error, Result};
use crate::grid::resample::PlacedGrid;
use crate::grid::{CellState, MapServerMap, OccupancyGrid};
use crate::io::atomic::write_json;
use crate::pose::{Pose2, pose, xy_theta};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What to do.
#[derive(Debug, Clone)]
pub struct MergeOptions {
    /// The merged map's YAML (its image goes beside it).
    pub out: PathBuf,
    /// Where to write the report, if anywhere.
    pub json: Option<PathBuf>,
    /// Cell size of the merged map (m); default the finest input's.
    pub resolution: Option<f64>,
    /// How overlapping cells combine.
    pub rule: FusionRule,
    /// Inputs larger than this many cells are refused.
    pub max_cells: usize,
    /// The aligner's settings.
    pub align: AlignOptions,
    /// Guesses (i, j, pose of j's frame in i's frame), verified like any candidate.
    pub hints: Vec<(usize, usize, Pose2)>,
}

/// Largest merged map (cells): 400 MB of log-odds.
pub const MAX_OUTPUT_CELLS: usize = 100_000_000;

pub use crate::grid::map_server::DEFAULT_MAX_CELLS;

/// One input's line of the report.
#[derive(Debug, Clone, Serialize)]
pub struct TransformReport {
    /// Position on the command line (0 is the reference).
    pub index: usize,
    /// The YAML file.
    pub file: String,
    /// Whether it is part of the merged map.
    pub merged: bool,
    /// Pose of its frame in input 0's frame (m, m, rad); absent when not merged.
    pub x: Option<f64>,
    /// See `x`.
    pub y: Option<f64>,
    /// See `x`.
    pub theta: Option<f64>,
    /// Acceptance index of the pair that joined it (1 for input 0).
    pub acceptance: Option<f64>,
    /// Cells known in both maps of that pair.
    pub overlap_cells: Option<usize>,
    /// Which input it joined through.
    pub joined_via: Option<usize>,
    /// Why it did not join, when it did not.
    pub reason: Option<String>,
}

/// One pair's line.
#[derive(Debug, Clone, Serialize)]
pub struct PairReport {
    /// First input.
    pub a: usize,
    /// Second input.
    pub b: usize,
    /// Aligned, ambiguous or rejected.
    pub status: AlignStatus,
    /// In a sentence.
    pub reason: String,
    /// Distinct hypotheses, best first (pose of b's frame in a's frame).
    pub hypotheses: Vec<Hypothesis>,
    /// Alignment time (ms).
    pub millis: f64,
}

/// `REPORT.json`.
#[derive(Debug, Clone, Serialize)]
pub struct MergeReport {
    /// One per input.
    pub transforms: Vec<TransformReport>,
    /// Every pair.
    pub pairs: Vec<PairReport>,
    /// Loops closed by aligned pairs outside the joining tree.
    pub loops: Vec<LoopCheck>,
    /// The merged map.
    pub output: String,
    /// Its cell size (m).
    pub resolution: f64,
    /// Its size (cells).
    pub width: usize,
    /// Its size (cells).
    pub height: usize,
    /// `max` or `logodds`.
    pub rule: String,
    /// Inputs merged.
    pub merged: usize,
}

impl MergeReport {
    /// Whether every input merged.
    pub fn all_merged(&self) -> bool {
        self.merged == self.transforms.len()
    }
}

/// The aligner's settings with `--ambiguity-ratio` checked (a share in (0, 1]).
pub fn align_options(ambiguity_ratio: f64, rigid: bool) -> Result<AlignOptions> {
    if !(ambiguity_ratio > 0.0 && ambiguity_ratio <= 1.0) {
        return Err(Error::bad_input(
            "--ambiguity-ratio",
            format!("`{ambiguity_ratio}`: a share of the best score, above 0 and at most 1"),
        ));
    }
    Ok(AlignOptions {
        ambiguity_ratio,
        drift: if rigid {
            crate::merge::verify::DriftTolerance::RIGID
        } else {
            crate::merge::verify::DriftTolerance::default()
        },
        ..AlignOptions::default()
    })
}

/// Parses a hint `I,J,x,y,theta` (the pose of map J's frame in map I's frame; m, m, rad).
pub fn parse_hint(text: &str) -> Result<(usize, usize, Pose2)> {
    let bad = |m: &str| Error::bad_input("--hint", format!("`{text}`: {m}"));
    let f: Vec<&str> = text.split(',').map(str::trim).collect();
    if f.len() != 5 {
        return Err(bad(
            "expected I,J,x,y,theta (two map indices, then m, m, rad)",
        ));
    }
    let index = |s: &str| {
        s.parse::<usize>()
            .map_err(|_| bad("map indices are whole numbers"))
    };
    let num = |s: &str| {
        s.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| bad("x, y and theta are finite numbers"))
    };
    Ok((
        index(f[0])?,
        index(f[1])?,
        pose(num(f[2])?, num(f[3])?, num(f[4])?),
    ))
}

/// Loads and checks one input: a map_server YAML, or `BAG:TOPIC` (the last OccupancyGrid on TOPIC).
pub fn load_input(path: &Path, max_cells: usize) -> Result<OccupancyGrid> {
    let map = match crate::ros2::bag_maps::split_bag_topic(path) {
        Some((bag, topic)) => {
            crate::ros2::bag_maps::last_map(bag, topic, Default::default(), max_cells)?
        }
        None => MapServerMap::load_within(path, max_cells)?,
    };
    alignable(map).map_err(|why| Error::bad_input(path, why))
}

/// `map` as a grid the engine can align, or why it cannot be: too small, all unknown, or without
/// a wall.
pub fn alignable(map: MapServerMap) -> std::result::Result<OccupancyGrid, String> {
    let g = map.geometry;
    if g.width() < 8 || g.height() < 8 {
        return Err(format!(
            "{} × {} cells is too small to align",
            g.width(),
            g.height()
        ));
    }
    let grid = map.to_occupancy();
    let (mut occupied, mut known) = (0usize, 0usize);
    for i in 0..g.len() {
        match grid.state(i) {
            CellState::Occupied => {
                occupied += 1;
                known += 1;
            }
            CellState::Free => known += 1,
            CellState::Unknown => {}
        }
    }
    if known == 0 {
        return Err("every cell is unknown: nothing to merge".into());
    }
    if occupied == 0 {
        return Err("no occupied cell: a map without walls cannot be aligned".into());
    }
    Ok(grid)
}

/// What merging grids produced.
#[derive(Debug, Clone)]
pub struct MergeOutcome {
    /// Every pair (a < b) with its alignment and the time it took (ms).
    pub alignments: Vec<((usize, usize), Alignment, f64)>,
    /// Where each map joined map 0.
    pub joined: Joined,
    /// The fused map, in map 0's frame.
    pub fused: OccupancyGrid,
}

/// The finest cell size among `maps`.
pub fn finest_resolution(maps: &[OccupancyGrid]) -> f64 {
    maps.iter()
        .map(|m| m.geometry().resolution())
        .fold(f64::INFINITY, f64::min)
}

/// Aligns every pair of `maps`, joins them to map 0 and fuses those that joined at `resolution`.
/// `hints` are guesses of the pose of map j's frame in map i's frame, as (i, j, pose); each seeds
/// its pair's search and is verified like any other candidate.
pub fn merge_maps(
    maps: &[OccupancyGrid],
    options: &AlignOptions,
    resolution: f64,
    rule: FusionRule,
    hints: &[(usize, usize, Pose2)],
) -> Result<MergeOutcome> {
    let pairs: Vec<(usize, usize)> = (0..maps.len())
        .flat_map(|a| (a + 1..maps.len()).map(move |b| (a, b)))
        .collect();
    // Pairs align independently; the results come back in the pairs' order whatever the threads.
    // Each map is in a pair with every other: prepared once for all of them.
    let prepared = PreparedMaps::default();
    let alignments = crate::parallel::map(&pairs, |&(a, b)| {
        let started = Instant::now();
        let hint = hints.iter().find_map(|&(i, j, t)| {
            if (i, j) == (a, b) {
                Some(t)
            } else if (i, j) == (b, a) {
                Some(t.inverse())
            } else {
                None
            }
        });
        let sizes = cell_sizes(&maps[a], &maps[b], options);
        let (pa, pb) = crate::parallel::join(
            || prepared.get(&maps[a], a as u64, sizes),
            || prepared.get(&maps[b], b as u64, sizes),
        );
        let al = align_prepared(&pa, &pb, options, hint);
        ((a, b), al, started.elapsed().as_secs_f64() * 1e3)
    });
    let finest = finest_resolution(maps);
    let joined = join(
        maps.len(),
        &edges(alignments.iter().map(|(k, al, _)| (k, al))),
        2.0 * finest.max(0.05),
        2f64.to_radians(),
    );
    let placed: Vec<PlacedGrid> = maps
        .iter()
        .zip(&joined.poses)
        .filter_map(|(m, p)| p.map(|pose| PlacedGrid { grid: m, pose }))
        .collect();
    if let Some(g) = super::fuse::covering_geometry(&placed, resolution)
        && g.len() > MAX_OUTPUT_CELLS
    {
        return Err(Error::bad_input(
            "resolution",
            format!(
                "the merged map at {resolution} m would be {} × {} cells (over {MAX_OUTPUT_CELLS}): choose a coarser one",
                g.width(),
                g.height()
            ),
        ));
    }
    let fused = fuse(&placed, resolution, rule).ok_or_else(|| {
        Error::bad_input("--resolution", "the merged map would be empty or too large")
    })?;
    Ok(MergeOutcome {
        alignments,
        joined,
        fused,
    })
}

/// Runs the merge; see the module doc.
pub fn merge_files(files: &[PathBuf], opts: &MergeOptions) -> Result<MergeReport> {
    if files.len() < 2 {
        return Err(Error::bad_input(
            files
                .first()
                .map_or(Path::new("mrmap merge"), |p| p.as_path()),
            "merge needs at least two maps",
        ));
    }
    if let Some(r) = opts.resolution
        && !(r.is_finite() && r > 0.0)
    {
        return Err(Error::bad_input(
            "--resolution",
            format!("must be a positive number of metres, found {r}"),
        ));
    }
    let maps: Vec<OccupancyGrid> = files
        .iter()
        .map(|f| load_input(f, opts.max_cells))
        .collect::<Result<_>>()?;
    let resolution = opts.resolution.unwrap_or_else(|| finest_resolution(&maps));
    for &(i, j, _) in &opts.hints {
        if i == j || i >= maps.len() || j >= maps.len() {
            return Err(Error::bad_input(
                "--hint",
                format!(
                    "maps {i} and {j}: a hint relates two different inputs (0 to {})",
                    maps.len() - 1
                ),
            ));
        }
    }
    let outcome = merge_maps(&maps, &opts.align, resolution, opts.rule, &opts.hints)?;
    let MergeOutcome {
        alignments,
        joined,
        fused,
    } = outcome;
    let pairs: Vec<PairReport> = alignments
        .iter()
        .map(|((a, b), al, millis)| PairReport {
            a: *a,
            b: *b,
            status: al.status,
            reason: al.reason.clone(),
            hypotheses: al.hypotheses.iter().take(5).copied().collect(),
            millis: *millis,
        })
        .collect();
    let alignments: Vec<((usize, usize), Alignment)> =
        alignments.into_iter().map(|(k, al, _)| (k, al)).collect();
    let transforms = (0..maps.len())
        .map(|i| {
            let pose = joined.poses[i];
            let via = joined.parent[i];
            let pair = via.map(|p| {
                let key = (p.min(i), p.max(i));
                &alignments
                    .iter()
                    .find(|(k, _)| *k == key)
                    .expect("tree edges are pairs")
                    .1
            });
            let (x, y, theta) = pose
                .map(|p| xy_theta(&p))
                .map_or((None, None, None), |(x, y, t)| (Some(x), Some(y), Some(t)));
            TransformReport {
                index: i,
                file: files[i].display().to_string(),
                merged: pose.is_some(),
                x,
                y,
                theta,
                acceptance: if i == 0 {
                    Some(1.0)
                } else {
                    pair.map(|a| a.hypotheses[0].acceptance)
                },
                overlap_cells: pair.map(|a| a.hypotheses[0].overlap_cells),
                joined_via: via,
                reason: pose.is_none().then(|| {
                    let own: Vec<String> = alignments
                        .iter()
                        .filter(|((a, b), _)| *a == i || *b == i)
                        .map(|((a, b), al)| {
                            format!("with {}: {}", if *a == i { b } else { a }, al.reason)
                        })
                        .collect();
                    format!(
                        "no chain of valid alignments to input 0 ({})",
                        own.join("; ")
                    )
                }),
            }
        })
        .collect::<Vec<_>>();
    let merged = transforms.iter().filter(|t| t.merged).count();
    let g = *fused.geometry();
    let report = MergeReport {
        transforms,
        pairs,
        loops: joined.loops,
        output: opts.out.display().to_string(),
        resolution: g.resolution(),
        width: g.width(),
        height: g.height(),
        rule: match opts.rule {
            FusionRule::Max => "max".into(),
            FusionRule::LogOdds => "logodds".into(),
        },
        merged,
    };
    MapServerMap::from_occupancy(&fused).save(&opts.out, None)?;
    if let Some(json) = &opts.json {
        write_json(json, &report)?;
    }
    Ok(report)
}
