//! Pictures (PNG): a map; a map over the truth (truth walls grey, matched walls black, spurious
//! walls red, missed walls blue); a map with trajectories and final poses, one colour per robot.
//! Each carries a legend and a scale bar. Rows are drawn top down (north up), as map_server does.

pub mod plot;
pub mod text;

use crate::error::Result;
use crate::grid::distance::squared_distance_transform;
use crate::grid::resample::PlacedGrid;
use crate::grid::{CellState, GridGeometry, OccupancyGrid};
use crate::io::atomic::write_file_atomically;
use crate::pose::{Pose2, xy_theta};
use image::{Rgb, RgbImage};
use nalgebra::Point2;
use std::path::Path;
use text::{draw_text, line_height, text_width};

/// Colours of robots, in order (robot_0 red, robot_1 blue, robot_2 green, as in the seed's figures).
pub const ROBOT_COLOURS: [[u8; 3]; 6] = [
    [220, 0, 0],
    [0, 70, 230],
    [0, 160, 0],
    [230, 140, 0],
    [150, 0, 170],
    [0, 160, 170],
];

const FREE: [u8; 3] = [255, 255, 255];
const UNKNOWN: [u8; 3] = [205, 205, 205];
const WALL: [u8; 3] = [0, 0, 0];
const TRUTH_WALL: [u8; 3] = [150, 150, 150];
const SPURIOUS: [u8; 3] = [230, 0, 0];
const MISSED: [u8; 3] = [0, 90, 255];
const MARGIN_BOTTOM: u32 = 46;
const LEGEND_PX: f32 = 14.0;
const TITLE_PX: f32 = 12.0;

/// A picture being drawn: the image and the grid its pixels stand for.
pub struct Picture {
    img: RgbImage,
    geometry: GridGeometry,
    /// Image pixels per cell (cells are enlarged so that small maps stay legible).
    zoom: u32,
    legend: Vec<([u8; 3], String)>,
    /// What is drawn over the map (trajectories, poses, segments), kept as vectors until the
    /// picture is finished: rasterised for the PNG, written as paths for the SVG.
    strokes: Vec<Stroke>,
}

/// A line or circle over the map, in image pixels.
#[derive(Debug, Clone)]
enum Stroke {
    Polyline {
        points: Vec<(f64, f64)>,
        colour: [u8; 3],
        width: i64,
    },
    Circle {
        centre: (f64, f64),
        radius: f64,
        colour: [u8; 3],
    },
}

impl Picture {
    /// A blank picture of `geometry` (unknown grey), zoomed so the map is at least ~600 px wide.
    pub fn new(geometry: GridGeometry) -> Self {
        let zoom = (600 / geometry.width().max(1) as u32).clamp(1, 4);
        let (w, h) = (
            geometry.width() as u32 * zoom,
            geometry.height() as u32 * zoom,
        );
        let img = RgbImage::from_pixel(w.max(260), h + MARGIN_BOTTOM, Rgb([255, 255, 255]));
        let mut p = Self {
            img,
            geometry,
            zoom,
            legend: Vec::new(),
            strokes: Vec::new(),
        };
        for row in 0..geometry.height() {
            for col in 0..geometry.width() {
                p.cell(col, row, UNKNOWN);
            }
        }
        p
    }

    fn cell(&mut self, col: usize, row: usize, colour: [u8; 3]) {
        let h = self.geometry.height();
        let (x0, y0) = (col as u32 * self.zoom, (h - 1 - row) as u32 * self.zoom);
        for dy in 0..self.zoom {
            for dx in 0..self.zoom {
                self.img.put_pixel(x0 + dx, y0 + dy, Rgb(colour));
            }
        }
    }

    /// Paints `map` (placed by `pose` in this picture's frame) in map_server colours.
    pub fn map(&mut self, map: &OccupancyGrid, pose: &Pose2) -> &mut Self {
        let states = PlacedGrid {
            grid: map,
            pose: *pose,
        }
        .states_on(&self.geometry);
        let w = self.geometry.width();
        for (i, s) in states.iter().enumerate() {
            let colour = match s {
                CellState::Free => FREE,
                CellState::Occupied => WALL,
                CellState::Unknown => UNKNOWN,
            };
            self.cell(i % w, i / w, colour);
        }
        self
    }

    /// Paints `map` over `truth` (this picture's grid is the truth's): truth walls grey, map walls
    /// within `tolerance` cells of a truth wall black, other map walls red, truth walls the map
    /// knows the surroundings of but has no wall near blue.
    pub fn comparison(
        &mut self,
        map: &OccupancyGrid,
        map_in_truth: &Pose2,
        truth: &OccupancyGrid,
        tolerance: f32,
    ) -> &mut Self {
        let g = self.geometry;
        let seen = PlacedGrid {
            grid: map,
            pose: *map_in_truth,
        }
        .states_on(&g);
        let truth_states = PlacedGrid::unmoved(truth).states_on(&g);
        let map_walls: Vec<bool> = seen.iter().map(|s| *s == CellState::Occupied).collect();
        let truth_walls: Vec<bool> = truth_states
            .iter()
            .map(|s| *s == CellState::Occupied)
            .collect();
        let known: Vec<bool> = seen.iter().map(|s| *s != CellState::Unknown).collect();
        let (w, h) = (g.width(), g.height());
        let to_truth = squared_distance_transform(w, h, &truth_walls);
        let to_map = squared_distance_transform(w, h, &map_walls);
        let to_known = squared_distance_transform(w, h, &known);
        let t2 = tolerance * tolerance;
        for i in 0..g.len() {
            let colour = if map_walls[i] {
                if to_truth[i] <= t2 { WALL } else { SPURIOUS }
            } else if truth_walls[i] {
                if to_known[i] <= t2 && to_map[i] > t2 {
                    MISSED
                } else {
                    TRUTH_WALL
                }
            } else if seen[i] == CellState::Free {
                FREE
            } else {
                UNKNOWN
            };
            self.cell(i % w, i / w, colour);
        }
        self.legend = vec![
            (WALL, "matched".into()),
            (SPURIOUS, "spurious".into()),
            (MISSED, "missed".into()),
            (TRUTH_WALL, "truth".into()),
        ];
        self
    }

    /// Draws a trajectory (poses in this picture's frame) and its final pose, labelled.
    pub fn trajectory(&mut self, poses: &[Pose2], colour: [u8; 3], label: &str) -> &mut Self {
        let (geometry, zoom) = (self.geometry, self.zoom as f64);
        let to_px = move |p: &Pose2| -> (f64, f64) {
            let (u, v) = geometry.to_cell_coords(&crate::pose::position(p));
            (u * zoom, (geometry.height() as f64 - v) * zoom)
        };
        self.strokes.push(Stroke::Polyline {
            points: poses.iter().map(to_px).collect(),
            colour,
            width: 1,
        });
        if let Some(last) = poses.last() {
            let (x, y) = to_px(last);
            let (_, _, th) = xy_theta(last);
            let r = (0.2 / self.geometry.resolution() * self.zoom as f64).max(4.0);
            self.strokes.push(Stroke::Circle {
                centre: (x, y),
                radius: r,
                colour,
            });
            self.strokes.push(Stroke::Polyline {
                points: vec![(x, y), (x + r * th.cos(), y - r * th.sin())],
                colour,
                width: 2,
            });
        }
        self.legend.push((colour, label.to_string()));
        self
    }

    /// Draws straight segments between points of this picture's frame (a SLAM's loop closures:
    /// closing pose to the matched submap's first pose), labelled once.
    pub fn segments(
        &mut self,
        segments: &[(Point2<f64>, Point2<f64>)],
        colour: [u8; 3],
        label: &str,
    ) -> &mut Self {
        let (geometry, zoom) = (self.geometry, self.zoom as f64);
        let to_px = move |p: &Point2<f64>| -> (f64, f64) {
            let (u, v) = geometry.to_cell_coords(p);
            (u * zoom, (geometry.height() as f64 - v) * zoom)
        };
        for (a, b) in segments {
            self.strokes.push(Stroke::Polyline {
                points: vec![to_px(a), to_px(b)],
                colour,
                width: 1,
            });
        }
        self.legend.push((colour, label.to_string()));
        self
    }

    fn line(&mut self, a: (f64, f64), b: (f64, f64), colour: [u8; 3], width: i64) {
        let steps = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).max(1);
        let (w, h) = (
            self.img.width() as i64,
            (self.img.height() - MARGIN_BOTTOM) as i64,
        );
        for s in 0..=steps {
            let t = s as f64 / steps as f64;
            let (x, y) = (
                (a.0 + t * (b.0 - a.0)) as i64,
                (a.1 + t * (b.1 - a.1)) as i64,
            );
            for dy in 0..width {
                for dx in 0..width {
                    let (px, py) = (x + dx, y + dy);
                    if px >= 0 && py >= 0 && px < w && py < h {
                        self.img.put_pixel(px as u32, py as u32, Rgb(colour));
                    }
                }
            }
        }
    }

    fn rasterise_strokes(&mut self) {
        for stroke in std::mem::take(&mut self.strokes) {
            match stroke {
                Stroke::Polyline {
                    points,
                    colour,
                    width,
                } => {
                    for w in points.windows(2) {
                        self.line(w[0], w[1], colour, width);
                    }
                }
                Stroke::Circle {
                    centre: (x, y),
                    radius: r,
                    colour,
                } => {
                    for k in 0..24 {
                        let a0 = k as f64 / 24.0 * std::f64::consts::TAU;
                        let a1 = (k + 1) as f64 / 24.0 * std::f64::consts::TAU;
                        self.line(
                            (x + r * a0.cos(), y - r * a0.sin()),
                            (x + r * a1.cos(), y - r * a1.sin()),
                            colour,
                            2,
                        );
                    }
                }
            }
        }
    }

    /// Writes the picture as PNG to `png` and, beside it with the extension `.svg`, as SVG: the
    /// map an embedded image, the trajectories, poses, scale bar, legend and title vectors.
    pub fn save_with_svg(self, title: &str, png: &Path) -> Result<()> {
        let svg = self.svg(title, png)?;
        save_png(&self.finish(title), png)?;
        write_file_atomically(&png.with_extension("svg"), svg.as_bytes())
    }

    /// The SVG text of the picture (see [`Picture::save_with_svg`]); `png` names it in errors.
    fn svg(&self, title: &str, png: &Path) -> Result<String> {
        use base64::Engine;
        use std::fmt::Write;
        let (w, h) = (self.img.width(), self.img.height() - MARGIN_BOTTOM);
        let map = image::imageops::crop_imm(&self.img, 0, 0, w, h).to_image();
        let bytes = png_bytes(&map, png)?;
        let rgb = |c: [u8; 3]| format!("rgb({},{},{})", c[0], c[1], c[2]);
        let mut out = String::new();
        let total = self.img.height();
        // Writing into a String cannot fail.
        let _ = writeln!(
            out,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{total}" viewBox="0 0 {w} {total}" font-family="DejaVu Sans, sans-serif">"#
        );
        let _ = writeln!(out, r#"<rect width="{w}" height="{total}" fill="white"/>"#);
        let _ = writeln!(
            out,
            r#"<image width="{w}" height="{h}" style="image-rendering:pixelated" href="data:image/png;base64,{}"/>"#,
            base64::engine::general_purpose::STANDARD.encode(&bytes)
        );
        for stroke in &self.strokes {
            match stroke {
                Stroke::Polyline {
                    points,
                    colour,
                    width,
                } => {
                    let pts: Vec<String> = points
                        .iter()
                        .map(|(x, y)| format!("{x:.1},{y:.1}"))
                        .collect();
                    let _ = writeln!(
                        out,
                        r#"<polyline points="{}" fill="none" stroke="{}" stroke-width="{width}" stroke-linejoin="round"/>"#,
                        pts.join(" "),
                        rgb(*colour)
                    );
                }
                Stroke::Circle {
                    centre: (x, y),
                    radius,
                    colour,
                } => {
                    let _ = writeln!(
                        out,
                        r#"<circle cx="{x:.1}" cy="{y:.1}" r="{radius:.1}" fill="none" stroke="{}" stroke-width="2"/>"#,
                        rgb(*colour)
                    );
                }
            }
        }
        let y = h + 5;
        let row = line_height(LEGEND_PX);
        let baseline = |top: u32, px: f32| top as f32 + px * 0.93;
        let bar = self.scale_bar();
        let _ = writeln!(
            out,
            r#"<rect x="4" y="{}" width="{}" height="3" fill="black"/>"#,
            y + row + 1,
            bar.pixels.min(w - 4)
        );
        let esc = |t: &str| {
            t.replace('&', "&amp;")
                .replace('<', "&lt;")
                .replace('>', "&gt;")
        };
        let _ = writeln!(
            out,
            r#"<text x="4" y="{:.1}" font-size="{LEGEND_PX}">{}</text>"#,
            baseline(y, LEGEND_PX),
            esc(&bar.label)
        );
        let mut x = 4 + bar.pixels.max(text_width(&bar.label, LEGEND_PX)) + 14;
        for (colour, label) in &self.legend {
            let _ = writeln!(
                out,
                r#"<rect x="{x}" y="{}" width="10" height="{}" fill="{}"/>"#,
                y + 3,
                row - 5,
                rgb(*colour)
            );
            let _ = writeln!(
                out,
                r#"<text x="{}" y="{:.1}" font-size="{LEGEND_PX}">{}</text>"#,
                x + 14,
                baseline(y, LEGEND_PX),
                esc(label)
            );
            x += 14 + text_width(label, LEGEND_PX) + 12;
        }
        let _ = writeln!(
            out,
            r#"<text x="4" y="{:.1}" font-size="{TITLE_PX}" fill="rgb(60,60,60)">{}</text>"#,
            baseline(y + row + 7, TITLE_PX),
            esc(title)
        );
        out.push_str("</svg>\n");
        Ok(out)
    }

    /// The map and what is drawn over it, without the strip of scale bar, legend and title (for
    /// a gallery, which captions its pictures itself).
    pub fn finish_bare(mut self) -> RgbImage {
        self.rasterise_strokes();
        let (w, h) = (self.img.width(), self.img.height() - MARGIN_BOTTOM);
        image::imageops::crop_imm(&self.img, 0, 0, w, h).to_image()
    }

    /// The finished image: the map, then a strip with the scale bar and the legend.
    pub fn finish(mut self, title: &str) -> RgbImage {
        self.rasterise_strokes();
        let h = self.img.height() - MARGIN_BOTTOM;
        let y = h + 5;
        let bar = self.scale_bar();
        let row = line_height(LEGEND_PX);
        for dx in 0..bar.pixels.min(self.img.width() - 4) {
            for dy in 0..3 {
                self.img.put_pixel(4 + dx, y + row + 1 + dy, Rgb([0, 0, 0]));
            }
        }
        draw_text(&mut self.img, 4, y, &bar.label, LEGEND_PX, [0, 0, 0]);
        let mut x = 4 + bar.pixels.max(text_width(&bar.label, LEGEND_PX)) + 14;
        for (colour, label) in std::mem::take(&mut self.legend) {
            for dy in 3..row - 2 {
                for dx in 0..10 {
                    if x + dx < self.img.width() {
                        self.img.put_pixel(x + dx, y + dy, Rgb(colour));
                    }
                }
            }
            draw_text(&mut self.img, x + 14, y, &label, LEGEND_PX, [0, 0, 0]);
            x += 14 + text_width(&label, LEGEND_PX) + 12;
        }
        draw_text(&mut self.img, 4, y + row + 7, title, TITLE_PX, [60, 60, 60]);
        self.img
    }

    /// The scale bar: the largest of 0.5, 1, 2, 5, 10, 20, 50 m that fits in a fifth of the
    /// picture's width.
    fn scale_bar(&self) -> ScaleBar {
        let px_per_m = self.zoom as f64 / self.geometry.resolution();
        let fit = self.img.width() as f64 / 5.0;
        let metres = [0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0]
            .into_iter()
            .rfind(|m| m * px_per_m <= fit)
            .unwrap_or(0.5);
        ScaleBar {
            pixels: (metres * px_per_m).round().max(1.0) as u32,
            label: if metres < 1.0 {
                format!("{metres} m")
            } else {
                format!("{metres:.0} m")
            },
        }
    }
}

struct ScaleBar {
    pixels: u32,
    label: String,
}

/// Writes `img` as PNG to `path`, atomically.
pub fn save_png(img: &RgbImage, path: &Path) -> Result<()> {
    write_file_atomically(path, &png_bytes(img, path)?)
}

/// `img` encoded as PNG; `path` names it in an error.
fn png_bytes(img: &RgbImage, path: &Path) -> Result<Vec<u8>> {
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| crate::Error::output(path, std::io::Error::other(e)))?;
    Ok(bytes)
}

/// The part of `map`'s grid that holds known cells, with a margin of `margin` cells (the whole grid
/// if nothing is known): pictures of mostly unexplored preallocated maps stay small.
pub fn known_part(map: &OccupancyGrid, margin: usize) -> GridGeometry {
    match map.known_bounds(margin) {
        Some(b) => map.sub_geometry(b),
        None => *map.geometry(),
    }
}
