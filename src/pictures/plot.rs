//! Plots over time, drawn by plotters into a PNG and an SVG of the same figure: one or more
//! panels stacked over a shared time axis, each with its own quantity, lines (solid, dashed, or
//! steps that hold a value until the next point) and markers, a legend per panel, text in the
//! pictures' font.

use super::save_png;
use super::text::FONT_BYTES;
use crate::error::{Error, Result};
use crate::io::atomic::write_file_atomically;
use image::RgbImage;
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::element::{DashedPathElement, Drawable, PointCollection};
use plotters::prelude::*;
use std::ops::Range;
use std::path::Path;
use std::sync::Once;

/// How a series joins its points.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Line {
    /// Not joined: markers only.
    None,
    /// Straight segments.
    Solid,
    /// Straight segments, dashed.
    Dashed,
    /// A value holds until the next point (and from the last to the figure's end).
    Step,
    /// Steps, dashed.
    DashedStep,
}

/// The mark drawn at each point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Marker {
    /// None.
    None,
    /// A filled disc.
    Dot,
    /// A circle.
    Ring,
    /// A filled triangle.
    Triangle,
    /// A cross.
    Cross,
}

/// One series of (time, value) points, in time order.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text (none when empty).
    pub label: String,
    /// Colour.
    pub colour: [u8; 3],
    /// How the points are joined.
    pub line: Line,
    /// The mark at each point.
    pub marker: Marker,
    /// (time, value) points.
    pub points: Vec<(f64, f64)>,
}

impl Series {
    /// A series of `points` joined by `line`, without markers.
    pub fn line(
        label: impl Into<String>,
        colour: [u8; 3],
        line: Line,
        points: Vec<(f64, f64)>,
    ) -> Self {
        Self {
            label: label.into(),
            colour,
            line,
            marker: Marker::None,
            points,
        }
    }

    /// The same series with `marker` at each point.
    pub fn with_marker(mut self, marker: Marker) -> Self {
        self.marker = marker;
        self
    }
}

/// One panel: a quantity against time.
#[derive(Debug, Clone)]
pub struct Panel {
    /// The quantity, with its unit.
    pub y_label: String,
    /// The value axis; `None` fits the values (from 0 when none is negative).
    pub y_range: Option<(f64, f64)>,
    /// Names of whole-number rows (an event timeline's robots) written on the value axis in
    /// place of numbers; the values are then row indices.
    pub rows: Vec<String>,
    /// The series.
    pub series: Vec<Series>,
}

impl Panel {
    /// A panel of `y_label` with a fitted value axis.
    pub fn new(y_label: impl Into<String>, series: Vec<Series>) -> Self {
        Self {
            y_label: y_label.into(),
            y_range: None,
            rows: Vec::new(),
            series,
        }
    }

    /// The same panel with a fixed value axis.
    pub fn with_range(mut self, low: f64, high: f64) -> Self {
        self.y_range = Some((low, high));
        self
    }
}

/// A figure: panels stacked over one time axis from 0 to `end` seconds.
#[derive(Debug, Clone)]
pub struct Figure {
    /// Title, above the panels.
    pub title: String,
    /// Time axis end (s).
    pub end: f64,
    /// The panels, top to bottom.
    pub panels: Vec<Panel>,
}

const WIDTH: u32 = 960;
const PANEL_HEIGHT: u32 = 330;
const TITLE_HEIGHT: u32 = 34;
const LEGEND_WIDTH: u32 = 230;

impl Figure {
    /// Pixel size of the figure.
    pub fn size(&self) -> (u32, u32) {
        (
            WIDTH,
            TITLE_HEIGHT + PANEL_HEIGHT * self.panels.len().max(1) as u32,
        )
    }
}

/// Where a panel's plotting area lies in the picture: pixel ranges of the time axis (left to
/// right) and of the value axis (top to bottom), and the values at their ends.
#[derive(Debug, Clone, PartialEq)]
pub struct PanelFrame {
    /// Pixel columns of the plotting area.
    pub x_px: Range<i32>,
    /// Pixel rows of the plotting area.
    pub y_px: Range<i32>,
    /// Values at the bottom and the top.
    pub y_values: (f64, f64),
}

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // Our own font, checked by the text module's test: a failure leaves plotters without
        // text, which the drawing then reports as an error.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT_BYTES);
    });
}

/// Something plotters draws: a figure over time or a bar chart.
pub trait Chart {
    /// What the drawing tells besides the picture (where a figure's panels lie).
    type Frames;
    /// Pixel size.
    fn size(&self) -> (u32, u32);
    /// Draws onto `root`.
    fn draw_on<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> std::result::Result<Self::Frames, String>;
}

impl Chart for Figure {
    type Frames = Vec<PanelFrame>;
    fn size(&self) -> (u32, u32) {
        Figure::size(self)
    }
    fn draw_on<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> std::result::Result<Vec<PanelFrame>, String> {
        draw(root, self)
    }
}

/// Writes `figure` as `<stem>.png` and `<stem>.svg`, each atomically.
pub fn save_figure(figure: &Figure, stem: &Path) -> Result<()> {
    save_chart(figure, stem)
}

/// Writes `chart` as `<stem>.png` and `<stem>.svg`, each atomically.
fn save_chart(chart: &impl Chart, stem: &Path) -> Result<()> {
    let png = stem.with_extension("png");
    let (img, _) = render_png(chart).map_err(|e| Error::output(&png, std::io::Error::other(e)))?;
    save_png(&img, &png)?;
    let svg_path = stem.with_extension("svg");
    let svg = render_svg(chart).map_err(|e| Error::output(&svg_path, std::io::Error::other(e)))?;
    write_file_atomically(&svg_path, svg.as_bytes())
}

/// The chart as an image, and what its drawing told.
pub fn render_png<C: Chart>(chart: &C) -> std::result::Result<(RgbImage, C::Frames), String> {
    let (w, h) = chart.size();
    let mut buffer = vec![255u8; (w * h * 3) as usize];
    let frames = {
        let root = BitMapBackend::with_buffer(&mut buffer, (w, h)).into_drawing_area();
        let frames = chart.draw_on(&root)?;
        root.present().map_err(|e| e.to_string())?;
        frames
    };
    let img = RgbImage::from_raw(w, h, buffer).ok_or("the plot's buffer has the wrong size")?;
    Ok((img, frames))
}

/// The chart as SVG text: lines, markers, bars and text as vectors.
pub fn render_svg(chart: &impl Chart) -> std::result::Result<String, String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, chart.size()).into_drawing_area();
        chart.draw_on(&root)?;
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(svg)
}

fn colour(c: [u8; 3]) -> RGBColor {
    RGBColor(c[0], c[1], c[2])
}

/// The value range of `panel`: its own, or its values' with a margin (from 0 unless a value is
/// negative; a flat series still gets a range).
fn value_range(panel: &Panel) -> (f64, f64) {
    if let Some(r) = panel.y_range {
        return r;
    }
    if !panel.rows.is_empty() {
        return (-0.5, panel.rows.len() as f64 - 0.5);
    }
    let values = panel
        .series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.1))
        .filter(|v| v.is_finite());
    let (lo, hi) = values.fold((0.0f64, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    let hi = if hi.is_finite() && hi > lo {
        hi
    } else {
        lo + 1.0
    };
    (lo, hi + 0.08 * (hi - lo))
}

/// `points` as drawn by `line`: steps hold each value until the next time, the last until `end`.
fn joined(points: &[(f64, f64)], line: Line, end: f64) -> Vec<(f64, f64)> {
    if !matches!(line, Line::Step | Line::DashedStep) {
        return points.to_vec();
    }
    let mut out = Vec::with_capacity(points.len() * 2 + 1);
    for (i, p) in points.iter().enumerate() {
        if i > 0 {
            out.push((p.0, points[i - 1].1));
        }
        out.push(*p);
    }
    if let Some(last) = points.last()
        && last.0 < end
    {
        out.push((end, last.1));
    }
    out
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    figure: &Figure,
) -> std::result::Result<Vec<PanelFrame>, String> {
    register_font();
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    let titled = root
        .titled(&figure.title, ("sans-serif", 20).into_font().color(&BLACK))
        .map_err(err)?;
    let areas = titled.split_evenly((figure.panels.len().max(1), 1));
    let end = figure.end.max(1e-9);
    let mut frames = Vec::new();
    for (panel, area) in figure.panels.iter().zip(areas) {
        let (lo, hi) = value_range(panel);
        // The legend has a column of its own, right of the plot, so it never hides the data.
        let labels: Vec<&Series> = panel
            .series
            .iter()
            .filter(|s| !s.label.is_empty())
            .collect();
        let (area, legend) = if labels.is_empty() {
            (area, None)
        } else {
            let (plot, legend) = area.split_horizontally(WIDTH - LEGEND_WIDTH);
            (plot, Some(legend))
        };
        let mut chart = ChartBuilder::on(&area)
            .margin_left(8)
            .margin_right(12)
            .margin_top(8)
            .margin_bottom(4)
            .x_label_area_size(40)
            .y_label_area_size(if panel.rows.is_empty() { 64 } else { 90 })
            .build_cartesian_2d(0.0..end, lo..hi)
            .map_err(err)?;
        let rows = panel.rows.clone();
        let row_name = move |v: &f64| {
            let i = v.round();
            if (v - i).abs() < 1e-6 && i >= 0.0 {
                rows.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        };
        let seconds = |v: &f64| {
            if end >= 10.0 {
                format!("{v:.0}")
            } else {
                format!("{v:.1}")
            }
        };
        let mut mesh = chart.configure_mesh();
        mesh.x_desc("time (s)")
            .y_desc(panel.y_label.as_str())
            .x_label_formatter(&seconds)
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 15))
            .light_line_style(RGBColor(238, 238, 238))
            .bold_line_style(RGBColor(205, 205, 205));
        if !panel.rows.is_empty() {
            mesh.y_labels(panel.rows.len() * 2 + 1)
                .y_label_formatter(&row_name);
        }
        mesh.draw().map_err(err)?;
        for s in &panel.series {
            let c = colour(s.colour);
            let style = line_style(s, c);
            match s.marker {
                Marker::None => {}
                Marker::Dot => draw_marks(&mut chart, &s.points, |p| dot(p, c)).map_err(err)?,
                Marker::Ring => draw_marks(&mut chart, &s.points, |p| ring(p, c)).map_err(err)?,
                Marker::Triangle => {
                    draw_marks(&mut chart, &s.points, |p| triangle(p, c)).map_err(err)?
                }
                Marker::Cross => draw_marks(&mut chart, &s.points, |p| cross(p, c)).map_err(err)?,
            }
            let points = joined(&s.points, s.line, end);
            match s.line {
                Line::None => {}
                Line::Solid | Line::Step => {
                    chart
                        .draw_series(LineSeries::new(points, style))
                        .map_err(err)?;
                }
                Line::Dashed | Line::DashedStep => {
                    chart
                        .draw_series(DashedLineSeries::new(points, 7, 5, style))
                        .map_err(err)?;
                }
            }
        }
        if let Some(legend) = legend {
            draw_legend(&legend, &labels).map_err(err)?;
        }
        let (x_px, y_px) = chart.plotting_area().get_pixel_range();
        frames.push(PanelFrame {
            x_px,
            y_px,
            y_values: (lo, hi),
        });
    }
    Ok(frames)
}

/// The stroke of a series' line: thin for dense series, whose sharp turns would otherwise get
/// long mitred spikes.
fn line_style(s: &Series, c: RGBColor) -> ShapeStyle {
    ShapeStyle::from(&c).stroke_width(if s.points.len() > 150 { 1 } else { 2 })
}

fn draw_marks<DB: DrawingBackend, E>(
    chart: &mut ChartContext<DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    points: &[(f64, f64)],
    mark: impl Fn((f64, f64)) -> E,
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>>
where
    E: Drawable<DB> + 'static,
    for<'b> &'b E: PointCollection<'b, (f64, f64)>,
{
    chart.draw_series(points.iter().map(|&p| mark(p)))?;
    Ok(())
}

/// The legend column: each labelled series' line sample (or its marker) and label.
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    labels: &[&Series],
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    for (k, s) in labels.iter().enumerate() {
        let y = 22 + 19 * k as i32;
        let c = colour(s.colour);
        let style = ShapeStyle::from(&c).stroke_width(2);
        let sample = vec![(4, y), (30, y)];
        match s.line {
            Line::None => {}
            Line::Solid | Line::Step => area.draw(&PathElement::new(sample, style))?,
            Line::Dashed | Line::DashedStep => {
                area.draw(&DashedPathElement::new(sample, 7, 5, style))?
            }
        }
        let at = (17, y);
        match s.marker {
            Marker::None => {}
            Marker::Dot => area.draw(&dot(at, c))?,
            Marker::Ring => area.draw(&ring(at, c))?,
            Marker::Triangle => area.draw(&triangle(at, c))?,
            Marker::Cross => area.draw(&cross(at, c))?,
        }
        area.draw(&Text::new(
            s.label.clone(),
            (38, y - 8),
            ("sans-serif", 13).into_font().color(&BLACK),
        ))?;
    }
    Ok(())
}

fn dot<C>(p: C, c: RGBColor) -> Circle<C, i32> {
    Circle::new(p, 4, ShapeStyle::from(&c).filled())
}

fn ring<C>(p: C, c: RGBColor) -> Circle<C, i32> {
    Circle::new(p, 5, ShapeStyle::from(&c).stroke_width(2))
}

fn triangle<C>(p: C, c: RGBColor) -> TriangleMarker<C, i32> {
    TriangleMarker::new(p, 6, ShapeStyle::from(&c).filled())
}

fn cross<C>(p: C, c: RGBColor) -> Cross<C, i32> {
    Cross::new(p, 5, ShapeStyle::from(&c).stroke_width(2))
}

/// Bars: for each category (an overlap band) one bar per group (success, wrong, refused), side
/// by side.
#[derive(Debug, Clone)]
pub struct BarChart {
    /// Title.
    pub title: String,
    /// The quantity, with its unit.
    pub y_label: String,
    /// Category names, left to right.
    pub categories: Vec<String>,
    /// Each group's label, colour and value per category.
    pub groups: Vec<(String, [u8; 3], Vec<f64>)>,
}

impl Chart for BarChart {
    type Frames = ();
    fn size(&self) -> (u32, u32) {
        (WIDTH, TITLE_HEIGHT + PANEL_HEIGHT + 40)
    }
    fn draw_on<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> std::result::Result<(), String> {
        draw_bars(root, self)
    }
}

/// Writes `chart` as `<stem>.png` and `<stem>.svg`, each atomically.
pub fn save_bar_chart(chart: &BarChart, stem: &Path) -> Result<()> {
    save_chart(chart, stem)
}

fn draw_bars<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    chart: &BarChart,
) -> std::result::Result<(), String> {
    register_font();
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    let titled = root
        .titled(&chart.title, ("sans-serif", 20).into_font().color(&BLACK))
        .map_err(err)?;
    let (area, legend) = titled.split_horizontally(WIDTH - LEGEND_WIDTH);
    let n = chart.categories.len().max(1);
    let top = chart
        .groups
        .iter()
        .flat_map(|g| g.2.iter().copied())
        .fold(1.0f64, f64::max);
    let categories = chart.categories.clone();
    let name = move |v: &f64| {
        let i = (v - 0.5).round();
        if (v - 0.5 - i).abs() < 1e-6 && i >= 0.0 {
            categories.get(i as usize).cloned().unwrap_or_default()
        } else {
            String::new()
        }
    };
    let mut c = ChartBuilder::on(&area)
        .margin_left(8)
        .margin_right(12)
        .margin_top(8)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d(0.0..n as f64, 0.0..top * 1.1)
        .map_err(err)?;
    c.configure_mesh()
        .disable_x_mesh()
        .x_labels(2 * n + 1)
        .x_label_formatter(&name)
        .y_label_formatter(&|v| format!("{v:.0}"))
        .y_desc(chart.y_label.as_str())
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 15))
        .light_line_style(RGBColor(238, 238, 238))
        .bold_line_style(RGBColor(205, 205, 205))
        .draw()
        .map_err(err)?;
    let k = chart.groups.len().max(1) as f64;
    let width = 0.8 / k;
    for (g, (_, rgb, values)) in chart.groups.iter().enumerate() {
        let fill = colour(*rgb).filled();
        c.draw_series(values.iter().enumerate().map(|(i, &v)| {
            let x0 = i as f64 + 0.1 + g as f64 * width;
            Rectangle::new([(x0, 0.0), (x0 + width * 0.92, v)], fill)
        }))
        .map_err(err)?;
    }
    let labels: Vec<Series> = chart
        .groups
        .iter()
        .map(|(label, rgb, _)| {
            Series::line(label.clone(), *rgb, Line::None, Vec::new()).with_marker(Marker::Dot)
        })
        .collect();
    let refs: Vec<&Series> = labels.iter().collect();
    draw_legend(&legend, &refs).map_err(err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn figure() -> Figure {
        Figure {
            title: "test figure".into(),
            end: 100.0,
            panels: vec![
                Panel::new(
                    "value",
                    vec![Series::line(
                        "held",
                        [255, 0, 0],
                        Line::Step,
                        vec![(0.0, 0.0), (50.0, 1.0)],
                    )],
                )
                .with_range(0.0, 1.0),
                Panel::new(
                    "error (m)",
                    vec![
                        Series::line(
                            "b",
                            [0, 0, 255],
                            Line::Dashed,
                            vec![(0.0, 2.0), (80.0, 3.0)],
                        )
                        .with_marker(Marker::Ring),
                    ],
                ),
            ],
        }
    }

    #[test]
    fn a_held_value_is_drawn_where_its_value_and_times_say() {
        let (img, frames) = render_png(&figure()).unwrap();
        assert_eq!(frames.len(), 2);
        let f = &frames[0];
        let px = |t: f64| f.x_px.start + ((f.x_px.end - f.x_px.start) as f64 * t / 100.0) as i32;
        let red_near = |x: i32, y: i32| {
            (y - 2..=y + 2).any(|yy| {
                let p = img.get_pixel(x as u32, yy as u32).0;
                p[0] > 200 && p[1] < 90 && p[2] < 90
            })
        };
        // 1 is held from t = 50 to the end, along the top of the plotting area...
        assert!(red_near(px(75.0), f.y_px.start));
        assert!(red_near(px(99.0), f.y_px.start));
        // ...and 0 before it, along the bottom.
        assert!(red_near(px(25.0), f.y_px.end - 1));
        assert!(!red_near(px(25.0), f.y_px.start));
        // The second panel fits its values: 0 to above 3.
        assert_eq!(frames[1].y_values.0, 0.0);
        assert!(frames[1].y_values.1 > 3.0 && frames[1].y_values.1 < 3.5);
        assert!(frames[1].y_px.start > f.y_px.end);
    }

    #[test]
    fn the_svg_holds_the_text_and_the_lines_as_vectors() {
        let svg = render_svg(&figure()).unwrap();
        assert!(svg.starts_with("<svg"), "{}", &svg[..80.min(svg.len())]);
        for text in ["test figure", "held", "error (m)", "time (s)"] {
            assert!(svg.contains(text), "{text} missing");
        }
        assert!(svg.contains("<polyline"), "no polyline");
        assert!(svg.contains("<circle"), "no markers");
    }

    #[test]
    fn steps_hold_each_value_until_the_next_time_and_the_last_to_the_end() {
        let p = [(0.0, 1.0), (2.0, 3.0)];
        assert_eq!(
            joined(&p, Line::Step, 5.0),
            vec![(0.0, 1.0), (2.0, 1.0), (2.0, 3.0), (5.0, 3.0)]
        );
        assert_eq!(joined(&p, Line::Solid, 5.0), p.to_vec());
    }
}
