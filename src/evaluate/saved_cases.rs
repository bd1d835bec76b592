//! A benchmark of partial maps kept on disk (`evaluate-merge --save-cases DIR`): every piece map
//! as a map_server map and `cases.json`, for another merger to be run on the same pairs
//! (`benches/mexplore_compare.py`), or this one again (`evaluate-merge --cases DIR`): two versions
//! of the engine judged on the same maps, without mapping the pieces again.

use super::log_pieces::{PieceMap, RealCase, RealCaseResult, known_centroid};
use crate::error::{Error, Result};
use crate::grid::MapServerMap;
use crate::pose::{Pose2, pose};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// A case as `cases.json` holds it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SavedCase {
    /// The first map's YAML, relative to the folder.
    pub a: String,
    /// The second map's YAML.
    pub b: String,
    /// Pose of B's frame in A's frame (x, y, θ), or `None` for different buildings.
    pub truth: Option<[f64; 3]>,
    /// The band of the report.
    pub band: String,
    /// The building of A (the group of the report).
    pub building: String,
    /// Left out of the counts.
    pub broken: bool,
    /// Where B's translation error is measured: B's known centroid in B's frame.
    pub b_centre: [f64; 2],
    /// Cell size of the coarser map (m): the tolerance is 3 of them.
    pub cell: f64,
    /// Share of the smaller map's known area that the other knows too, under the truth.
    pub overlap: f64,
    /// The pieces' fit residuals near the shared area (m RMS).
    pub local_residual_m: (f64, f64),
}

/// The name of piece `p`'s map in the folder.
fn file_of(p: &PieceMap) -> String {
    format!("maps/{}_{}.yaml", p.building, p.index)
}

/// Writes every piece map (`maps/<building>_<index>.yaml` + image) and `cases.json` into `dir`.
pub fn save_cases(
    dir: &Path,
    pieces: &[PieceMap],
    cases: &[RealCase],
    results: &[RealCaseResult],
) -> Result<()> {
    for p in pieces {
        MapServerMap::from_occupancy(&p.map).save(&dir.join(file_of(p)), None)?;
    }
    let saved: Vec<SavedCase> = cases
        .iter()
        .zip(results)
        .map(|(c, r)| {
            let (pa, pb) = (&pieces[c.a], &pieces[c.b]);
            let centre = known_centroid(&pb.map);
            SavedCase {
                a: file_of(pa),
                b: file_of(pb),
                truth: r.truth,
                band: r.band.clone(),
                building: pa.building.clone(),
                broken: c.broken,
                b_centre: [centre.x, centre.y],
                cell: pa
                    .map
                    .geometry()
                    .resolution()
                    .max(pb.map.geometry().resolution()),
                overlap: c.overlap,
                local_residual_m: c.local_residual_m,
            }
        })
        .collect();
    crate::io::atomic::write_json(&dir.join("cases.json"), &saved)
}

/// The pieces and cases that [`save_cases`] wrote into `dir`. The maps come back as their
/// map_server files hold them (three states, the image's grey levels), so a merger sees here
/// what another merger run on the folder sees; the truths are the refined ones saved.
pub fn load_cases(dir: &Path) -> Result<(Vec<PieceMap>, Vec<RealCase>)> {
    let index = dir.join("cases.json");
    let text = std::fs::read_to_string(&index)
        .map_err(|e| Error::bad_input(&index, format!("cannot read it ({e})")))?;
    let saved: Vec<SavedCase> = serde_json::from_str(&text).map_err(|e| {
        Error::bad_input(
            &index,
            format!("not a cases.json of `evaluate-merge --save-cases` ({e})"),
        )
    })?;
    if saved.is_empty() {
        return Err(Error::bad_input(&index, "holds no case"));
    }
    let mut pieces: Vec<PieceMap> = Vec::new();
    let mut by_file: BTreeMap<String, usize> = BTreeMap::new();
    let mut piece = |file: &str| -> Result<usize> {
        if let Some(&i) = by_file.get(file) {
            return Ok(i);
        }
        let stem = file
            .strip_prefix("maps/")
            .and_then(|f| f.strip_suffix(".yaml"))
            .and_then(|f| f.rsplit_once('_'))
            .and_then(|(building, k)| Some((building.to_string(), k.parse().ok()?)));
        let Some((building, index_in_log)) = stem else {
            return Err(Error::bad_input(
                &index,
                format!("{file}: not a map name of --save-cases (maps/<building>_<index>.yaml)"),
            ));
        };
        let map = MapServerMap::load(&dir.join(file))?.to_occupancy();
        pieces.push(PieceMap {
            building,
            index: index_in_log,
            scans: (0, 0),
            map,
            trajectory: Vec::new(),
            reference: Vec::new(),
            frame_in_log: Pose2::identity(),
            fit_residual_m: 0.0,
        });
        by_file.insert(file.to_string(), pieces.len() - 1);
        Ok(pieces.len() - 1)
    };
    let mut cases = Vec::with_capacity(saved.len());
    for s in &saved {
        let finite = s.truth.is_none_or(|t| t.iter().all(|v| v.is_finite()));
        if !finite || !s.overlap.is_finite() {
            return Err(Error::bad_input(
                &index,
                format!("{} + {}: a truth or overlap that is not a number", s.a, s.b),
            ));
        }
        cases.push(RealCase {
            a: piece(&s.a)?,
            b: piece(&s.b)?,
            truth: s.truth.map(|[x, y, th]| pose(x, y, th)),
            overlap: s.overlap,
            local_residual_m: s.local_residual_m,
            refinement: None,
            broken: s.broken,
            reference: None,
        });
    }
    Ok((pieces, cases))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{CellState, GridGeometry, OccupancyGrid};

    fn piece(building: &str, index: usize, offset: usize) -> PieceMap {
        let g = GridGeometry::new(0.1, pose(-1.0, 2.0, 0.0), 30, 20).unwrap();
        let states: Vec<CellState> = (0..g.len())
            .map(|i| match (i + offset) % 7 {
                0 => CellState::Occupied,
                1 | 2 => CellState::Unknown,
                _ => CellState::Free,
            })
            .collect();
        PieceMap {
            building: building.into(),
            index,
            scans: (0, 10),
            map: OccupancyGrid::from_states(g, &states),
            trajectory: Vec::new(),
            reference: Vec::new(),
            frame_in_log: Pose2::identity(),
            fit_residual_m: 0.0,
        }
    }

    #[test]
    fn saved_cases_load_back_with_their_maps_and_truths() {
        let dir = tempfile::tempdir().unwrap();
        let pieces = vec![
            piece("intel", 0, 0),
            piece("intel", 1, 3),
            piece("aces", 2, 5),
        ];
        let cases = vec![
            RealCase {
                a: 0,
                b: 1,
                truth: Some(pose(1.5, -2.0, 0.7)),
                overlap: 0.42,
                local_residual_m: (0.05, 0.07),
                refinement: None,
                broken: false,
                reference: None,
            },
            RealCase {
                a: 1,
                b: 2,
                truth: None,
                overlap: 0.0,
                local_residual_m: (0.0, 0.0),
                refinement: None,
                broken: true,
                reference: None,
            },
        ];
        let results: Vec<RealCaseResult> = cases
            .iter()
            .map(|c| super::super::log_pieces::run_case(c, &pieces, &Default::default()))
            .collect();
        save_cases(dir.path(), &pieces, &cases, &results).unwrap();
        let (loaded, again) = load_cases(dir.path()).unwrap();
        assert_eq!(loaded.len(), 3);
        assert_eq!(loaded[2].name(), "aces/2");
        for (l, p) in loaded.iter().zip(&pieces) {
            assert_eq!(l.map.geometry(), p.map.geometry());
            let g = p.map.geometry();
            assert!((0..g.len()).all(|i| l.map.state(i) == p.map.state(i)));
        }
        assert_eq!(
            (again[0].a, again[0].b, again[1].a, again[1].b),
            (0, 1, 1, 2)
        );
        let t = again[0].truth.unwrap();
        assert!((t.translation.x - 1.5).abs() < 1e-12 && (t.rotation.angle() - 0.7).abs() < 1e-12);
        assert!(again[1].truth.is_none() && again[1].broken);
        assert_eq!(again[0].overlap, 0.42);
    }

    #[test]
    fn a_folder_without_cases_or_with_a_bad_index_is_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let err = load_cases(dir.path()).unwrap_err();
        assert!(
            err.is_bad_input() && err.to_string().contains("cases.json"),
            "{err}"
        );
        std::fs::write(dir.path().join("cases.json"), "{\"a\": 1}").unwrap();
        let err = load_cases(dir.path()).unwrap_err();
        assert!(err.to_string().contains("not a cases.json"), "{err}");
        std::fs::write(dir.path().join("cases.json"), "[]").unwrap();
        assert!(
            load_cases(dir.path())
                .unwrap_err()
                .to_string()
                .contains("no case")
        );
    }
}
