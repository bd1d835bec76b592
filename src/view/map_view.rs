//! A map panel with pan (drag), zoom (scroll or pinch, about the pointer; double-click fits) and
//! a scale bar. Coordinates are metres in the panel's frame, y up.

use crate::grid::OccupancyGrid;
use eframe::egui::{self, Color32, Painter, Pos2, Rect, Sense, Stroke, Vec2, epaint};
use nalgebra::Point2;

/// Where a panel looks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapView {
    /// The point of the frame at the panel's centre (m).
    pub centre: [f64; 2],
    /// Screen points per metre.
    pub scale: f64,
    fitted: bool,
    touched: bool,
}

impl Default for MapView {
    fn default() -> Self {
        Self {
            centre: [0.0, 0.0],
            scale: 50.0,
            fitted: false,
            touched: false,
        }
    }
}

/// Frame → screen for one frame of drawing.
#[derive(Debug, Clone, Copy)]
pub struct Screen {
    rect: Rect,
    centre: [f64; 2],
    scale: f64,
}

impl Screen {
    /// The screen position of a point of the frame.
    pub fn pos(&self, p: &Point2<f64>) -> Pos2 {
        let c = self.rect.center();
        Pos2::new(
            c.x + ((p.x - self.centre[0]) * self.scale) as f32,
            c.y - ((p.y - self.centre[1]) * self.scale) as f32,
        )
    }

    /// Screen points per metre.
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// The panel's rectangle.
    pub fn rect(&self) -> Rect {
        self.rect
    }
}

impl MapView {
    /// Fits the box `lo`–`hi` (m) at the next frame.
    pub fn refit(&mut self) {
        self.fitted = false;
    }

    /// Whether the user has not panned or zoomed yet (then a growing map may be refitted).
    pub fn untouched(&self) -> bool {
        !self.touched
    }

    /// A panel of `size`; `fit` gives the box (min, max) to show when first shown or refitted
    /// (called only then); `draw` paints in it.
    pub fn show(
        &mut self,
        ui: &mut egui::Ui,
        size: Vec2,
        fit: impl FnOnce() -> (Point2<f64>, Point2<f64>),
        draw: impl FnOnce(&Painter, &Screen),
    ) -> egui::Response {
        let (response, painter) = ui.allocate_painter(size, Sense::click_and_drag());
        let rect = response.rect;
        if !self.fitted || response.double_clicked() {
            let (lo, hi) = fit();
            let span =
                ((hi.x - lo.x) / rect.width() as f64).max((hi.y - lo.y) / rect.height() as f64);
            self.scale = 0.95 / span.max(1e-9);
            self.centre = [(lo.x + hi.x) / 2.0, (lo.y + hi.y) / 2.0];
            self.fitted = true;
        }
        if response.dragged() {
            self.touched = true;
            let d = response.drag_delta();
            self.centre[0] -= d.x as f64 / self.scale;
            self.centre[1] += d.y as f64 / self.scale;
        }
        if response.hovered() {
            let (scroll, pinch, pointer) = ui.input(|i| {
                (
                    i.smooth_scroll_delta.y,
                    i.zoom_delta(),
                    i.pointer.hover_pos(),
                )
            });
            let factor = pinch as f64 * (scroll as f64 / 200.0).exp();
            if (factor - 1.0).abs() > 1e-6
                && let Some(at) = pointer
            {
                // Zoom about the pointer: the point under it stays under it.
                self.touched = true;
                let before = self.frame_point(rect, at);
                self.scale = (self.scale * factor).clamp(0.5, 5000.0);
                let after = self.frame_point(rect, at);
                self.centre[0] += before[0] - after[0];
                self.centre[1] += before[1] - after[1];
            }
        }
        let painter = painter.with_clip_rect(rect);
        // No backdrop of its own over the panel's: with software rendering (lavapipe) every
        // full-panel layer costs about 20 ms a frame.
        let screen = Screen {
            rect,
            centre: self.centre,
            scale: self.scale,
        };
        draw(&painter, &screen);
        scale_bar(&painter, &screen);
        response
    }

    /// The point of the map's frame under screen position `at` of a panel drawn in `rect`.
    pub fn frame_point(&self, rect: Rect, at: Pos2) -> [f64; 2] {
        let c = rect.center();
        [
            self.centre[0] + (at.x - c.x) as f64 / self.scale,
            self.centre[1] - (at.y - c.y) as f64 / self.scale,
        ]
    }
}

/// Paints `texture` (the grid's image, top row first) where the grid lies, its origin pose
/// included.
pub fn paint_grid(
    painter: &Painter,
    screen: &Screen,
    grid: &OccupancyGrid,
    texture: egui::TextureId,
) {
    let g = grid.geometry();
    let (w, h) = g.extent();
    let mut mesh = epaint::Mesh::with_texture(texture);
    // Corners bottom-left, bottom-right, top-right, top-left in the grid frame; the image's
    // v runs from the top row down.
    let corners = [
        (0.0, 0.0, 0.0, 1.0),
        (w, 0.0, 1.0, 1.0),
        (w, h, 1.0, 0.0),
        (0.0, h, 0.0, 0.0),
    ];
    for (x, y, u, v) in corners {
        mesh.vertices.push(epaint::Vertex {
            pos: screen.pos(&(g.origin() * Point2::new(x, y))),
            uv: Pos2::new(u, v),
            color: Color32::WHITE,
        });
    }
    mesh.add_triangle(0, 1, 2);
    mesh.add_triangle(0, 2, 3);
    painter.add(egui::Shape::mesh(mesh));
}

/// The longest round length (1, 2 or 5 × 10ᵏ m) at most a sixth of the panel wide.
pub fn bar_length(rect: Rect, scale: f64) -> f64 {
    let target = (rect.width() as f64 / 6.0) / scale;
    let base = 10f64.powf(target.log10().floor());
    [5.0, 2.0, 1.0]
        .into_iter()
        .map(|m| m * base)
        .find(|l| *l <= target)
        .unwrap_or(base)
}

/// A bar of a round length, bottom left, labelled.
fn scale_bar(painter: &Painter, screen: &Screen) {
    let length = bar_length(screen.rect, screen.scale);
    let px = (length * screen.scale) as f32;
    let start = screen.rect.left_bottom() + Vec2::new(12.0, -14.0);
    let end = start + Vec2::new(px, 0.0);
    let stroke = Stroke::new(3.0, Color32::from_rgb(230, 120, 20));
    painter.line_segment([start, end], stroke);
    for x in [start, end] {
        painter.line_segment([x + Vec2::new(0.0, -5.0), x + Vec2::new(0.0, 5.0)], stroke);
    }
    let label = if length >= 1.0 {
        format!("{length} m")
    } else {
        format!("{} cm", (length * 100.0).round())
    };
    painter.text(
        start + Vec2::new(px / 2.0, -8.0),
        egui::Align2::CENTER_BOTTOM,
        label,
        egui::FontId::proportional(12.0),
        Color32::from_rgb(230, 120, 20),
    );
}
