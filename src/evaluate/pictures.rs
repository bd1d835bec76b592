//! `evaluate-merge --picture DIR`: the outcomes per overlap band as a bar chart, and the worst
//! cases as a gallery (A, B, and the merge side by side, one case a row).

use super::log_pieces::{PieceMap, RealCase, RealCaseResult, RealSummary};
use crate::error::Result;
use crate::grid::{FusionRule, OccupancyGrid};
use crate::io::atomic::StagedDir;
use crate::merge::PlacedGrid;
use crate::merge::evaluation::{BandSummary, Case, CaseResult, Outcome};
use crate::merge::fuse::fuse;
use crate::pictures::plot::{BarChart, save_bar_chart};
use crate::pictures::text::{draw_text, line_height, text_width};
use crate::pictures::{Picture, known_part, save_png};
use crate::pose::Pose2;
use image::{Rgb, RgbImage, imageops};
use std::path::Path;

/// One band's outcomes.
#[derive(Debug, Clone)]
pub struct BandCounts {
    /// The band.
    pub band: String,
    /// Merged within the tolerance (for pairs of different places: refused, as they must be).
    pub success: usize,
    /// Merged wrong.
    pub wrong: usize,
    /// Refused.
    pub refused: usize,
}

/// A case of the gallery.
pub struct GalleryCase<'a> {
    /// What the row says: the case, and how it came out.
    pub caption: String,
    /// The first map (the reference frame).
    pub a: &'a OccupancyGrid,
    /// The second map.
    pub b: &'a OccupancyGrid,
    /// The transform the merge shows (pose of B's frame in A's): the found one, or for a
    /// refusal the truth.
    pub shown: Option<Pose2>,
    /// What the merge panel shows (`merge`, `truth (refused)`, …).
    pub shown_as: String,
}

/// How many cases the gallery holds.
pub const GALLERY_SIZE: usize = 10;
const PANEL_HEIGHT: u32 = 230;
const PANEL_MAX_WIDTH: u32 = 420;
const GAP: u32 = 12;
const CAPTION_PX: f32 = 15.0;
const LABEL_PX: f32 = 13.0;

/// Writes `outcomes_by_band.png` / `.svg` and `worst_cases.png` into `dir` (replaced whole).
pub fn write(dir: &Path, title: &str, bands: &[BandCounts], worst: &[GalleryCase]) -> Result<()> {
    let staged = StagedDir::new(dir, "outcomes_by_band.png")?;
    let as_f64 = |f: fn(&BandCounts) -> usize| bands.iter().map(|b| f(b) as f64).collect();
    save_bar_chart(
        &BarChart {
            title: format!("{title}: outcomes per overlap band"),
            y_label: "cases".into(),
            categories: bands.iter().map(|b| b.band.clone()).collect(),
            groups: vec![
                ("merged right".into(), [44, 160, 44], as_f64(|b| b.success)),
                ("merged wrong".into(), [214, 39, 40], as_f64(|b| b.wrong)),
                ("refused".into(), [150, 150, 150], as_f64(|b| b.refused)),
            ],
        },
        &staged.path("outcomes_by_band")?,
    )?;
    save_png(&gallery(worst), &staged.path("worst_cases.png")?)?;
    staged.commit()?;
    Ok(())
}

/// A case as the gallery weighs it.
struct Judged<'a> {
    /// Who the maps are, and their band.
    name: String,
    outcome: Outcome,
    /// The maps show one place (the case has a truth).
    truth: Option<Pose2>,
    /// The merge's transform, if merged.
    found: Option<Pose2>,
    rotation_error_deg: Option<f64>,
    translation_error_cells: Option<f64>,
    overlap: f64,
    a: &'a OccupancyGrid,
    b: &'a OccupancyGrid,
}

/// The worst `GALLERY_SIZE` of `cases`: wrong merges first (of different places, then the
/// farthest off), then the refusals that overlap most.
fn worst<'a>(mut cases: Vec<Judged<'a>>) -> Vec<GalleryCase<'a>> {
    let rank = |j: &Judged| match (j.outcome, j.truth.is_some()) {
        (Outcome::WrongMerge, false) => (0, 0.0),
        (Outcome::WrongMerge, true) => (1, -j.translation_error_cells.unwrap_or(0.0)),
        _ => (2, -j.overlap),
    };
    cases.sort_by(|x, y| {
        let (x, y) = (rank(x), rank(y));
        x.0.cmp(&y.0).then(x.1.total_cmp(&y.1))
    });
    cases
        .into_iter()
        .take(GALLERY_SIZE)
        .map(|j| {
            let how = match (j.outcome, j.rotation_error_deg, j.translation_error_cells) {
                (Outcome::WrongMerge, Some(deg), Some(cells)) => {
                    format!("merged wrong, {deg:.2}° and {cells:.1} cells off")
                }
                (Outcome::WrongMerge, _, _) => "merged two different places".to_string(),
                _ => "refused".to_string(),
            };
            let found = j.found.filter(|_| j.outcome == Outcome::WrongMerge);
            GalleryCase {
                caption: format!("{}, overlap {:.0}%: {how}", j.name, 100.0 * j.overlap),
                a: j.a,
                b: j.b,
                shown: found.or(j.truth),
                shown_as: if found.is_some() {
                    "merge"
                } else {
                    "truth (refused)"
                }
                .into(),
            }
        })
        .collect()
}

/// The pictures of a benchmark of SLAM-made partial maps (`--logs`, `--floorplans`): the bands,
/// and the worst of the cases whose maps hold (a refused pair of different buildings is right).
pub fn of_pieces(
    dir: &Path,
    title: &str,
    pieces: &[PieceMap],
    cases: &[RealCase],
    results: &[RealCaseResult],
    by_band: &[RealSummary],
) -> Result<()> {
    let bands: Vec<BandCounts> = by_band
        .iter()
        .map(|s| BandCounts {
            band: s.group.clone(),
            success: s.success,
            wrong: s.wrong,
            refused: s.refused,
        })
        .collect();
    let judged = results
        .iter()
        .zip(cases)
        .filter(|(r, c)| {
            !r.broken
                && (r.outcome == Outcome::WrongMerge
                    || (r.outcome == Outcome::Refused && c.truth.is_some()))
        })
        .map(|(r, c)| Judged {
            name: format!("{} + {} ({})", r.a, r.b, r.band),
            outcome: r.outcome,
            truth: c.truth,
            found: r.best.map(|h| h.transform),
            rotation_error_deg: r.rotation_error_deg,
            translation_error_cells: r.translation_error_cells,
            overlap: r.overlap,
            a: &pieces[c.a].map,
            b: &pieces[c.b].map,
        })
        .collect();
    write(dir, title, &bands, &worst(judged))
}

/// The pictures of the synthetic harness (views cut from maps): its bands, and the worst cases,
/// leaving out those no map-only method can decide.
pub fn of_views(
    dir: &Path,
    cases: &[Case],
    results: &[CaseResult],
    summary: &[BandSummary],
) -> Result<()> {
    let bands: Vec<BandCounts> = summary
        .iter()
        .map(|s| BandCounts {
            band: s.band.clone(),
            success: s.success,
            wrong: s.wrong,
            refused: s.refused,
        })
        .collect();
    let judged = results
        .iter()
        .zip(cases)
        .filter(|(r, c)| {
            r.outcome == Outcome::WrongMerge
                || (r.outcome == Outcome::Refused && c.truth.is_some() && !r.indistinguishable)
        })
        .map(|(r, c)| Judged {
            name: format!("{} ({})", r.label, r.band),
            outcome: r.outcome,
            truth: c.truth,
            found: r.best.map(|h| h.transform),
            rotation_error_deg: r.rotation_error_deg,
            translation_error_cells: r.translation_error_cells,
            overlap: c.overlap,
            a: &c.a,
            b: &c.b,
        })
        .collect();
    write(dir, "synthetic views", &bands, &worst(judged))
}

/// A map drawn alone (north up), at most `PANEL_MAX_WIDTH` × `PANEL_HEIGHT`, its name above it.
fn panel(map: &OccupancyGrid, title: &str) -> RgbImage {
    let mut p = Picture::new(known_part(map, 4));
    p.map(map, &Pose2::identity());
    let img = p.finish_bare();
    let scale = (PANEL_HEIGHT as f64 / img.height() as f64)
        .min(PANEL_MAX_WIDTH as f64 / img.width() as f64);
    let (w, h) = (
        ((img.width() as f64 * scale).round() as u32).max(1),
        ((img.height() as f64 * scale).round() as u32).max(1),
    );
    let small = imageops::resize(&img, w, h, imageops::FilterType::Triangle);
    let label_h = line_height(LABEL_PX) + 2;
    let mut out = RgbImage::from_pixel(
        w.max(text_width(title, LABEL_PX)),
        h + label_h,
        Rgb([255, 255, 255]),
    );
    draw_text(&mut out, 0, 0, title, LABEL_PX, [70, 70, 70]);
    imageops::overlay(&mut out, &small, 0, i64::from(label_h));
    out
}

/// The gallery: one row per case, its caption above A, B and the merge.
fn gallery(cases: &[GalleryCase]) -> RgbImage {
    let rows: Vec<(String, Vec<RgbImage>)> = cases
        .iter()
        .map(|c| {
            let merged = c.shown.and_then(|t| {
                let res = c.a.geometry().resolution().min(c.b.geometry().resolution());
                fuse(
                    &[PlacedGrid::unmoved(c.a), PlacedGrid { grid: c.b, pose: t }],
                    res,
                    FusionRule::Max,
                )
            });
            let mut panels = vec![panel(c.a, "A"), panel(c.b, "B")];
            if let Some(m) = merged {
                panels.push(panel(&m, &c.shown_as));
            }
            (c.caption.clone(), panels)
        })
        .collect();
    let caption_h = line_height(CAPTION_PX) + 6;
    let width = rows
        .iter()
        .map(|(_, p)| p.iter().map(|i| i.width() + GAP).sum::<u32>() + GAP)
        .max()
        .unwrap_or(400)
        .max(400);
    let height = rows
        .iter()
        .map(|(_, p)| caption_h + p.iter().map(|i| i.height()).max().unwrap_or(0) + GAP)
        .sum::<u32>()
        .max(40)
        + GAP;
    let mut img = RgbImage::from_pixel(width, height, Rgb([255, 255, 255]));
    if rows.is_empty() {
        draw_text(&mut img, GAP, GAP, "no case to show", CAPTION_PX, [0, 0, 0]);
        return img;
    }
    let mut y = GAP;
    for (caption, panels) in &rows {
        draw_text(&mut img, GAP, y, caption, CAPTION_PX, [0, 0, 0]);
        y += caption_h;
        let mut x = GAP;
        for p in panels {
            imageops::overlay(&mut img, p, i64::from(x), i64::from(y));
            x += p.width() + GAP;
        }
        y += panels.iter().map(|i| i.height()).max().unwrap_or(0) + GAP;
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{CellState, GridGeometry};
    use crate::pose::pose;

    fn room(offset: usize) -> OccupancyGrid {
        let g = GridGeometry::new(0.05, Pose2::identity(), 60, 40).unwrap();
        let states: Vec<CellState> = (0..g.len())
            .map(|i| {
                let (c, r) = (i % 60, i / 60);
                if c == offset || r == 2 || c == 55 || r == 37 {
                    CellState::Occupied
                } else {
                    CellState::Free
                }
            })
            .collect();
        OccupancyGrid::from_states(g, &states)
    }

    #[test]
    fn the_gallery_has_a_row_per_case_with_its_merge_and_the_folder_its_files() {
        let (a, b) = (room(3), room(10));
        let cases = [
            GalleryCase {
                caption: "merged wrong".into(),
                a: &a,
                b: &b,
                shown: Some(pose(0.3, 0.0, 0.0)),
                shown_as: "merge".into(),
            },
            GalleryCase {
                caption: "refused".into(),
                a: &a,
                b: &b,
                shown: None,
                shown_as: String::new(),
            },
        ];
        let img = gallery(&cases);
        let one = panel(&a, "A");
        // Two rows; the first three panels wide, the second two.
        assert!(
            img.height() >= 2 * one.height(),
            "{} vs {}",
            img.height(),
            one.height()
        );
        assert!(
            img.width() >= 3 * one.width(),
            "{} vs {}",
            img.width(),
            one.width()
        );
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("pictures");
        let bands = [BandCounts {
            band: "10-30%".into(),
            success: 3,
            wrong: 1,
            refused: 2,
        }];
        write(&out, "test", &bands, &cases).unwrap();
        for f in [
            "outcomes_by_band.png",
            "outcomes_by_band.svg",
            "worst_cases.png",
        ] {
            assert!(out.join(f).is_file(), "{f} missing");
        }
    }
}
