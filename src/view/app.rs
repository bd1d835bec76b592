//! The window: the world with every robot, its beams, true and estimated poses; each robot's
//! partial map; the global map with its pairs; the exchange's events; the controls. Drawing
//! reads the [`Controller`]; everything the user does becomes a [`Command`], applied after the
//! frame is drawn.

use super::map_view::{MapView, Screen, paint_grid};
use super::textures::TextureCache;
use crate::live::control::{Command, Controller};
use crate::pictures::ROBOT_COLOURS;
use crate::pose::{Pose2, xy_theta};
use eframe::egui::{self, Color32, Key, Painter, Pos2, Stroke, Vec2};
use nalgebra::Point2;
use std::path::PathBuf;
use std::sync::mpsc;

/// A screenshot to take by itself: once the simulated time reaches `at`, save the window to
/// `path` and close it (for scripts, and for looking at the viewer on a machine without a
/// screen under Xvfb).
#[derive(Debug, Clone)]
pub struct AutoScreenshot {
    /// Simulated seconds to wait for.
    pub at: f64,
    /// Where the PNG goes.
    pub path: PathBuf,
}

/// Where a screenshot went, or why it did not.
type SavedShot = Result<PathBuf, String>;

/// How the window starts.
#[derive(Debug, Clone)]
pub struct ViewerOptions {
    /// Where "save maps" and "screenshot" write.
    pub out: PathBuf,
    /// Start playing at once.
    pub play: bool,
    /// Simulated seconds per wall second.
    pub speed: f64,
    /// See [`AutoScreenshot`].
    pub auto_screenshot: Option<AutoScreenshot>,
}

/// See the module doc.
pub struct ViewerApp {
    controller: Controller,
    textures: TextureCache,
    world_view: MapView,
    global_view: MapView,
    robot_views: Vec<MapView>,
    /// The map versions the panels were last fitted to (robots', then the global map).
    fitted_versions: Vec<u64>,
    pending: Vec<Command>,
    notice: String,
    options: ViewerOptions,
    shots: (mpsc::Sender<SavedShot>, mpsc::Receiver<SavedShot>),
    auto_requested: bool,
    frame_ms: Option<f32>,
    frames: FrameClock,
}

/// Wall-clock time between the starts of successive frames (what a user sees as smoothness,
/// rendering and presentation included), over the last [`FrameClock::KEPT`] frames.
#[derive(Debug, Default)]
struct FrameClock {
    last: Option<std::time::Instant>,
    intervals_ms: std::collections::VecDeque<f64>,
}

impl FrameClock {
    const KEPT: usize = 120;

    fn tick(&mut self) {
        let now = std::time::Instant::now();
        if let Some(last) = self.last {
            self.intervals_ms
                .push_back((now - last).as_secs_f64() * 1e3);
            if self.intervals_ms.len() > Self::KEPT {
                self.intervals_ms.pop_front();
            }
        }
        self.last = Some(now);
    }

    /// Median and largest interval (ms) of the frames kept, once there are some.
    fn summary(&self) -> Option<(f64, f64)> {
        let mut v: Vec<f64> = self.intervals_ms.iter().copied().collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        Some((v[v.len() / 2], v[v.len() - 1]))
    }
}

fn colour(i: usize) -> Color32 {
    let [r, g, b] = ROBOT_COLOURS[i % ROBOT_COLOURS.len()];
    Color32::from_rgb(r, g, b)
}

impl ViewerApp {
    /// The window's state for `controller`.
    pub fn new(mut controller: Controller, options: ViewerOptions) -> Self {
        let n = controller.robot_count();
        // Both are checked by the command line; a bad value here only leaves the default.
        let _ = controller.apply(Command::SetSpeed(options.speed));
        if options.play {
            let _ = controller.apply(Command::Play);
        }
        Self {
            controller,
            textures: TextureCache::default(),
            world_view: MapView::default(),
            global_view: MapView::default(),
            robot_views: vec![MapView::default(); n],
            fitted_versions: vec![u64::MAX; n + 1],
            pending: Vec::new(),
            notice: String::new(),
            options,
            shots: mpsc::channel(),
            auto_requested: false,
            frame_ms: None,
            frames: FrameClock::default(),
        }
    }

    /// The model (for tests and for whoever embeds the viewer).
    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// The texture cache (its upload count shows whether textures are re-sent).
    pub fn textures(&self) -> &TextureCache {
        &self.textures
    }

    fn request_screenshot(&mut self, ctx: &egui::Context, path: PathBuf) {
        let tx = self.shots.0.clone();
        ctx.request_screenshot(move |image| {
            let _ = tx.send(save_screenshot(&image, &path).map(|_| path.clone()));
        });
    }

    fn controls(&mut self, ui: &mut egui::Ui, ctx: &egui::Context) {
        let c = &self.controller;
        let mut screenshot = false;
        ui.horizontal_wrapped(|ui| {
            let play = if c.playing() { "Pause" } else { "Play" };
            if ui.button(play).clicked() {
                self.pending.push(Command::TogglePlay);
            }
            if ui.button("Step").clicked() {
                self.pending.push(Command::Step);
            }
            let mut speed = c.speed();
            let slider = egui::Slider::new(&mut speed, 0.25..=50.0)
                .logarithmic(true)
                .suffix("×")
                .text("speed");
            if ui.add(slider).changed() {
                self.pending.push(Command::SetSpeed(speed));
            }
            ui.separator();
            ui.monospace(format!("t = {:7.1} s", c.time()));
            ui.separator();
            ui.label("drive:");
            if ui
                .selectable_label(c.selected().is_none(), "none")
                .clicked()
            {
                self.pending.push(Command::Select(None));
            }
            for (i, name) in c.session().names().iter().enumerate() {
                let text = egui::RichText::new(name).color(colour(i));
                if ui.selectable_label(c.selected() == Some(i), text).clicked() {
                    self.pending.push(Command::Select(Some(i)));
                }
            }
            ui.separator();
            if ui.button("Merge now").clicked() {
                self.pending.push(Command::MergeNow);
            }
            if ui.button("Save maps").clicked() {
                let dir = self
                    .options
                    .out
                    .join(format!("maps-{:.1}s", self.controller.time()));
                self.pending.push(Command::SaveMaps(dir));
            }
            screenshot = ui.button("Screenshot").clicked();
            if let (Some(cpu), Some((median, _))) = (self.frame_ms, self.frames.summary()) {
                ui.separator();
                ui.small(format!("frame {median:.1} ms (CPU {cpu:.1} ms)"));
            }
        });
        if screenshot {
            let path = self
                .options
                .out
                .join(format!("screenshot-{:.1}s.png", self.controller.time()));
            self.request_screenshot(ctx, path);
        }
        let message = self.controller.message();
        if !self.notice.is_empty() || !message.is_empty() {
            ui.small(if self.notice.is_empty() {
                message
            } else {
                &self.notice
            });
        }
    }

    fn side(&self, ui: &mut egui::Ui) {
        let c = &self.controller;
        let names = c.session().names();
        ui.heading("Global map");
        match c.global() {
            None => {
                ui.label("none yet: press \"Merge now\" or wait for an exchange");
            }
            Some(g) => {
                ui.label(format!(
                    "by {} at {:.1} s, in {}'s frame",
                    g.made_by, g.time, names[g.frame_of]
                ));
                let held: Vec<&str> = g.contributors.iter().map(|&i| names[i].as_str()).collect();
                ui.label(format!("holds {}", held.join(", ")));
                egui::Grid::new("pairs").striped(true).show(ui, |ui| {
                    for h in ["pair", "verdict", "acceptance", "state"] {
                        ui.strong(h);
                    }
                    ui.end_row();
                    for p in &g.pairs {
                        ui.label(format!("{}–{}", names[p.a], names[p.b]));
                        ui.label(format!("{:?}", p.status).to_lowercase());
                        ui.label(p.acceptance.map_or("–".into(), |a| format!("{a:.3}")));
                        ui.label(
                            p.state
                                .map_or("–".into(), |s| format!("{s:?}").to_lowercase()),
                        );
                        ui.end_row();
                    }
                });
                egui::CollapsingHeader::new("Hypotheses")
                    .default_open(false)
                    .show(ui, |ui| {
                        for p in &g.pairs {
                            ui.small(format!("{}–{}:", names[p.a], names[p.b]));
                            for h in &p.hypotheses {
                                ui.small(format!(
                                    "  ({:.2} m, {:.2} m, {:.1}°) acceptance {:.3}, shared wall {:.1} m, contradicting {:.1} m{}",
                                    h.x,
                                    h.y,
                                    h.theta.to_degrees(),
                                    h.acceptance,
                                    h.matched_wall_m,
                                    h.contradicting_wall_m,
                                    if h.valid { ", valid" } else { "" }
                                ));
                            }
                        }
                    });
            }
        }
        ui.separator();
        ui.heading("Exchange events");
        egui::ScrollArea::vertical()
            .stick_to_bottom(true)
            .auto_shrink([false, false])
            .show(ui, |ui| {
                for line in c.log() {
                    ui.small(line);
                }
            });
    }

    fn world_panel(&mut self, ui: &mut egui::Ui, size: Vec2) {
        let ctx = ui.ctx().clone();
        let c = &self.controller;
        let truth = c.truth_map();
        let texture = self.textures.grid(&ctx, "world", 0, truth).id();
        let selected = c.selected();
        self.world_view.show(
            ui,
            size,
            || truth.geometry().bounds(),
            |painter, screen| {
                paint_grid(painter, screen, truth, texture);
                for i in 0..c.robot_count() {
                    if let Some((origin, ends)) = c.beams(i) {
                        let from = screen.pos(&origin);
                        let hit = colour(i).gamma_multiply(0.35);
                        let miss = colour(i).gamma_multiply(0.12);
                        for (end, h) in ends {
                            painter.line_segment(
                                [from, screen.pos(&end)],
                                Stroke::new(1.0, if h { hit } else { miss }),
                            );
                        }
                    }
                }
                for i in 0..c.robot_count() {
                    let r = c.radius(i);
                    robot_marker(painter, screen, &c.true_pose(i), r, colour(i), true);
                    robot_marker(painter, screen, &c.estimated_pose(i), r, colour(i), false);
                    if selected == Some(i) {
                        let p = c.true_pose(i) * Point2::origin();
                        painter.circle_stroke(
                            screen.pos(&p),
                            (r * screen.scale()) as f32 + 4.0,
                            Stroke::new(2.0, Color32::YELLOW),
                        );
                    }
                }
                caption(
                    painter,
                    screen,
                    "world: filled = true pose, ring = SLAM estimate",
                );
            },
        );
    }

    fn robot_panel(&mut self, ui: &mut egui::Ui, i: usize, size: Vec2) {
        let ctx = ui.ctx().clone();
        let c = &self.controller;
        let name = &c.session().names()[i];
        let Some((map, version)) = c.robot_map(i) else {
            let (_, painter) = ui.allocate_painter(size, egui::Sense::hover());
            painter.text(
                painter.clip_rect().center(),
                egui::Align2::CENTER_CENTER,
                format!("{name}: no map yet"),
                egui::FontId::proportional(13.0),
                Color32::GRAY,
            );
            return;
        };
        let texture = self
            .textures
            .grid(&ctx, &format!("robot {i}"), version, map)
            .id();
        let robot = &c.session().robots()[i];
        let trajectory: Vec<Point2<f64>> = robot
            .trajectory()
            .iter()
            .map(|p| p.pose * Point2::origin())
            .collect();
        let pose = *robot.slam().pose();
        // The known part, not the preallocated grid, is what a first look should frame.
        let known = || {
            map.sub_geometry(map.known_bounds(4).unwrap_or((0, 0, 0, 0)))
                .bounds()
        };
        self.robot_views[i].show(ui, size, known, |painter, screen| {
            paint_grid(painter, screen, map, texture);
            let line: Vec<Pos2> = trajectory.iter().map(|p| screen.pos(p)).collect();
            painter.add(egui::Shape::line(line, Stroke::new(1.5, colour(i))));
            robot_marker(painter, screen, &pose, c.radius(i), colour(i), true);
            caption(painter, screen, &format!("{name}'s map"));
        });
    }

    fn global_panel(&mut self, ui: &mut egui::Ui, size: Vec2) {
        let ctx = ui.ctx().clone();
        let Some(g) = self.controller.global() else {
            let (_, painter) = ui.allocate_painter(size, egui::Sense::hover());
            painter.rect_filled(painter.clip_rect(), 0.0, Color32::from_gray(40));
            painter.text(
                painter.clip_rect().center(),
                egui::Align2::CENTER_CENTER,
                "no global map yet",
                egui::FontId::proportional(14.0),
                Color32::GRAY,
            );
            return;
        };
        let texture = self.textures.grid(&ctx, "global", g.version, &g.map).id();
        let n = self.robot_views.len();
        if self.global_view.untouched() && self.fitted_versions[n] != g.version {
            self.global_view.refit();
            self.fitted_versions[n] = g.version;
        }
        let caption_text = format!(
            "global map ({} × {} at {} m)",
            g.map.geometry().width(),
            g.map.geometry().height(),
            g.map.geometry().resolution()
        );
        let map = &g.map;
        self.global_view.show(
            ui,
            size,
            || map.geometry().bounds(),
            |painter, screen| {
                paint_grid(painter, screen, map, texture);
                caption(painter, screen, &caption_text);
            },
        );
    }

    /// The keys held for the selected robot, as a drive command (every frame: releasing them
    /// hands the robot back to its script).
    fn keys(&mut self, ctx: &egui::Context) {
        let typing = ctx.memory(|m| m.focused().is_some());
        let (forward, turn, toggle, step, merge) = ctx.input(|i| {
            let held = |a: Key, b: Key| i.key_down(a) || i.key_down(b);
            let axis = |plus: bool, minus: bool| f64::from(i8::from(plus) - i8::from(minus));
            (
                axis(held(Key::ArrowUp, Key::W), held(Key::ArrowDown, Key::S)),
                axis(held(Key::ArrowLeft, Key::A), held(Key::ArrowRight, Key::D)),
                i.key_pressed(Key::Space),
                i.key_pressed(Key::N),
                i.key_pressed(Key::M),
            )
        });
        if self.controller.selected().is_some() {
            self.pending.push(Command::Drive { forward, turn });
        }
        if typing {
            return;
        }
        if toggle {
            self.pending.push(Command::TogglePlay);
        }
        if step {
            self.pending.push(Command::Step);
        }
        if merge {
            self.pending.push(Command::MergeNow);
        }
    }
}

impl eframe::App for ViewerApp {
    fn logic(&mut self, ctx: &egui::Context, frame: &mut eframe::Frame) {
        self.logic_pass(ctx, frame.info().cpu_usage);
    }

    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.ui_pass(ui);
    }
}

// The passes take an egui context and a Ui, not eframe's Frame, so that the tests drive the app
// through egui alone: kittest's eframe harness would bring accesskit's D-Bus stack into the test
// build, whose proc-macro features then rebuild every dependency a second time in CI.
impl ViewerApp {
    /// One frame as eframe runs it (the logic pass, then the drawing) in a `Ui` of egui's own: how
    /// the tests and benchmarks drive the app.
    pub fn frame(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        self.logic_pass(&ctx, None);
        self.ui_pass(ui);
    }

    /// What happens before drawing: frame timing, finished screenshots, the automatic screenshot.
    pub fn logic_pass(&mut self, ctx: &egui::Context, cpu_seconds: Option<f32>) {
        self.frames.tick();
        self.frame_ms = cpu_seconds.map(|s| s * 1e3);
        while let Ok(result) = self.shots.1.try_recv() {
            self.notice = match result {
                Ok(p) => format!("screenshot saved: {}", p.display()),
                Err(e) => format!("screenshot failed: {e}"),
            };
            if self.auto_requested {
                if let Some((median, max)) = self.frames.summary() {
                    eprintln!(
                        "mrmap view: last {} frames: median {median:.1} ms, longest {max:.1} ms",
                        self.frames.intervals_ms.len()
                    );
                }
                ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            }
        }
        if let Some(auto) = self.options.auto_screenshot.clone()
            && !self.auto_requested
            && self.controller.time() >= auto.at
        {
            self.auto_requested = true;
            let _ = self.controller.apply(Command::Pause);
            self.request_screenshot(ctx, auto.path);
        }
    }

    /// Draws the window and then advances the model by the frame's time.
    pub fn ui_pass(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        egui::Panel::top("controls").show(ui, |ui| self.controls(ui, &ctx));
        egui::Panel::right("side")
            .resizable(true)
            .default_size(330.0)
            .show(ui, |ui| self.side(ui));
        let n = self.controller.robot_count();
        egui::Panel::bottom("partial maps")
            .resizable(true)
            .default_size(250.0)
            .show(ui, |ui| {
                let gap = ui.spacing().item_spacing.x;
                let width =
                    ((ui.available_width() - gap * (n as f32 - 1.0)) / n.max(1) as f32).max(50.0);
                let height = ui.available_height().max(50.0);
                ui.horizontal(|ui| {
                    for i in 0..n {
                        self.robot_panel(ui, i, Vec2::new(width, height));
                    }
                });
            });
        egui::CentralPanel::default().show(ui, |ui| {
            let gap = ui.spacing().item_spacing.x;
            let size = Vec2::new((ui.available_width() - gap) / 2.0, ui.available_height());
            ui.horizontal(|ui| {
                self.world_panel(ui, size);
                self.global_panel(ui, size);
            });
        });
        self.keys(&ctx);
        // The frame is drawn: now the model moves.
        let dt = f64::from(ctx.input(|i| i.stable_dt).min(0.1));
        self.pending.push(Command::Advance(dt));
        for command in std::mem::take(&mut self.pending) {
            if let Err(e) = self.controller.apply(command) {
                self.notice = e.to_string();
            }
        }
        if self.controller.playing() || self.options.auto_screenshot.is_some() {
            ctx.request_repaint();
        }
    }
}

/// A robot: a disc (filled for the truth, a ring for an estimate) with a heading line.
fn robot_marker(
    painter: &Painter,
    screen: &Screen,
    pose: &Pose2,
    radius: f64,
    c: Color32,
    filled: bool,
) {
    let (x, y, th) = xy_theta(pose);
    let centre = screen.pos(&Point2::new(x, y));
    let r = ((radius * screen.scale()) as f32).max(3.0);
    let tip = screen.pos(&Point2::new(x + radius * th.cos(), y + radius * th.sin()));
    if filled {
        painter.circle_filled(centre, r, c);
        painter.line_segment([centre, tip], Stroke::new(2.0, Color32::WHITE));
    } else {
        painter.circle_stroke(centre, r, Stroke::new(2.0, c));
        painter.line_segment([centre, tip], Stroke::new(2.0, c));
    }
}

fn caption(painter: &Painter, screen: &Screen, text: &str) {
    painter.text(
        screen.rect().left_top() + Vec2::new(8.0, 6.0),
        egui::Align2::LEFT_TOP,
        text,
        egui::FontId::proportional(13.0),
        Color32::from_rgb(250, 210, 60),
    );
}

fn save_screenshot(image: &egui::ColorImage, path: &std::path::Path) -> Result<(), String> {
    let [w, h] = image.size;
    let bytes: Vec<u8> = image.pixels.iter().flat_map(|p| p.to_array()).collect();
    let rgba = image::RgbaImage::from_raw(w as u32, h as u32, bytes)
        .ok_or_else(|| "the screenshot has the wrong size".to_string())?;
    let mut png = Vec::new();
    rgba.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| e.to_string())?;
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    crate::io::atomic::write_file_atomically(path, &png).map_err(|e| e.to_string())
}
