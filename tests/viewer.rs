//! The viewer, driven as a user would (egui_kittest): select a robot, hold a key, press the
//! buttons; and one frame rendered by wgpu (Mesa lavapipe on CI) against a committed snapshot.
#![cfg(feature = "viewer-tests")]

use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use mrmap::live::LiveSession;
use mrmap::live::control::Controller;
use mrmap::pose::xy_theta;
use mrmap::scenario::builtin;
use mrmap::view::{ViewerApp, ViewerOptions};

fn app(scenario: &str, speed: f64, out: &std::path::Path) -> ViewerApp {
    let s = builtin::builtin(scenario).unwrap().unwrap();
    let controller = Controller::new(LiveSession::new(s).unwrap());
    ViewerApp::new(
        controller,
        ViewerOptions {
            out: out.to_path_buf(),
            play: false,
            speed,
            auto_screenshot: None,
        },
    )
}

fn harness<'a>(app: ViewerApp) -> Harness<'a, ViewerApp> {
    Harness::builder()
        .with_size([1400.0, 900.0])
        .with_step_dt(1.0 / 30.0)
        .build_ui_state(|ui, app: &mut ViewerApp| app.frame(ui), app)
}

fn position(h: &Harness<ViewerApp>, i: usize) -> (f64, f64) {
    let (x, y, _) = xy_theta(&h.state().controller().true_pose(i));
    (x, y)
}

#[test]
fn a_selected_robot_moves_while_a_key_is_held_and_stops_when_released() {
    let dir = tempfile::tempdir().unwrap();
    // arena1-two: robot_1 has no script and would stay where it is.
    let mut h = harness(app("arena1-two", 2.0, dir.path()));
    h.run_steps(2);
    h.get_by_label("robot_1").click();
    h.get_by_label("Play").click();
    h.run_steps(2);
    assert_eq!(h.state().controller().selected(), Some(1));
    let start = position(&h, 1);
    h.key_down(eframe::egui::Key::ArrowUp);
    h.run_steps(30);
    h.key_up(eframe::egui::Key::ArrowUp);
    h.run_steps(1);
    let driven = position(&h, 1);
    let moved = (driven.0 - start.0).hypot(driven.1 - start.1);
    // 30 frames of 1/30 s at 2× are 2 s of forward drive, bounded by the acceleration limit.
    assert!(moved > 0.3, "robot_1 moved {moved:.3} m");
    // Facing 90° (the scenario's start): forward is +y.
    assert!(driven.1 - start.1 > 0.3 && (driven.0 - start.0).abs() < 0.05);
    // Released, it is back on its (empty) script: it brakes and stays.
    h.run_steps(30);
    let later = position(&h, 1);
    let coasted = (later.0 - driven.0).hypot(later.1 - driven.1);
    h.run_steps(30);
    let last = position(&h, 1);
    assert!(coasted < 0.3, "coasted {coasted:.3} m");
    assert!((last.0 - later.0).hypot(last.1 - later.1) < 1e-6);
    // A robot that is not selected ignores the keys.
    h.get_by_label("none").click();
    h.run_steps(1);
    h.key_down(eframe::egui::Key::ArrowUp);
    h.run_steps(10);
    h.key_up(eframe::egui::Key::ArrowUp);
    let untouched = position(&h, 1);
    assert!((untouched.0 - last.0).hypot(untouched.1 - last.1) < 1e-6);
}

#[test]
fn merge_now_shows_the_global_map_with_its_pairs() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = harness(app("arena1-two", 20.0, dir.path()));
    h.run_steps(2);
    assert!(h.query_by_label_contains("none yet").is_some());
    h.get_by_label("Play").click();
    // 20× at 30 frames per second: 12 s of simulation in 18 frames (robot_0 tours the arena).
    while h.state().controller().time() < 12.0 {
        h.step();
    }
    h.get_by_label("Pause").click();
    h.run_steps(1);
    assert!(
        h.state()
            .controller()
            .global()
            .is_none_or(|g| g.made_by != "merge now")
    );
    h.get_by_label("Merge now").click();
    h.run_steps(2);
    let g = h
        .state()
        .controller()
        .global()
        .cloned()
        .expect("a global map after Merge now");
    assert_eq!(g.made_by, "merge now");
    assert_eq!(g.contributors, vec![0, 1], "both arena maps join");
    assert_eq!(g.pairs.len(), 1);
    assert!(g.pairs[0].acceptance.is_some_and(|a| a > 0.9));
    assert!(h.query_by_label_contains("by merge now").is_some());
    assert!(
        h.query_by_label_contains("holds robot_0, robot_1")
            .is_some()
    );
    // Saving writes map_server maps of both robots and the global map.
    h.get_by_label("Save maps").click();
    h.run_steps(1);
    let saved: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(saved.len(), 1);
    let maps = saved[0].as_ref().unwrap().path();
    for f in [
        "robots/robot_0/map.yaml",
        "robots/robot_1/map.yaml",
        "global.yaml",
        "view.json",
    ] {
        assert!(maps.join(f).is_file(), "{f} missing in {}", maps.display());
    }
    let global = mrmap::grid::MapServerMap::load(&maps.join("global.yaml")).unwrap();
    assert_eq!(global.geometry.width(), g.map.geometry().width());
}

#[test]
fn pause_stops_the_clock_and_a_step_moves_it_by_one_tick() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = harness(app("classroom-two", 3.0, dir.path()));
    h.run_steps(5);
    assert_eq!(h.state().controller().time(), 0.0, "starts paused");
    h.get_by_label("Play").click();
    h.run_steps(10);
    let playing = h.state().controller().time();
    assert!(playing > 0.5, "{playing}");
    h.get_by_label("Pause").click();
    h.run_steps(1);
    let paused = h.state().controller().time();
    h.run_steps(20);
    assert_eq!(h.state().controller().time(), paused);
    h.get_by_label("Step").click();
    h.run_steps(1);
    let dt = h.state().controller().session().sim().dt();
    assert!((h.state().controller().time() - paused - dt).abs() < 1e-9);
    // Space plays and pauses too.
    h.key_press(eframe::egui::Key::Space);
    h.run_steps(5);
    assert!(h.state().controller().playing());
    assert!(h.state().controller().time() > paused + dt);
}

#[test]
fn map_textures_are_uploaded_only_when_the_maps_change() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = harness(app("classroom-three", 5.0, dir.path()));
    h.get_by_label("Play").click();
    h.run_steps(10);
    let after_play = h.state().textures().uploads();
    assert!(
        after_play >= 4,
        "the world and three robot maps: {after_play}"
    );
    h.get_by_label("Pause").click();
    h.run_steps(1);
    let paused = h.state().textures().uploads();
    h.run_steps(30);
    assert_eq!(
        h.state().textures().uploads(),
        paused,
        "nothing changed, nothing sent"
    );
    h.get_by_label("Play").click();
    h.run_steps(10);
    assert!(h.state().textures().uploads() > paused);
}

#[test]
fn the_window_looks_as_it_did() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = Harness::builder()
        .with_size([1400.0, 900.0])
        .with_step_dt(1.0 / 30.0)
        .wgpu()
        .build_ui_state(
            |ui, app: &mut ViewerApp| app.frame(ui),
            app("classroom-three", 5.0, dir.path()),
        );
    h.get_by_label("Play").click();
    while h.state().controller().time() < 32.0 {
        h.step();
    }
    h.get_by_label("Pause").click();
    h.run_steps(3);
    h.snapshot("viewer_classroom_three_32s");
}

/// `mrmap ARGS` run where there is no display.
fn without_display(args: &[&std::ffi::OsStr]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_mrmap"))
        .args(args)
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap()
}

#[test]
fn without_a_display_it_says_so_in_one_line_and_exits_2() {
    let out = without_display(&["view".as_ref(), "classroom-three".as_ref()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("no display"), "{err}");
    assert!(out.stdout.is_empty());
}

#[test]
fn a_global_map_over_the_size_limit_is_refused_before_anything_opens() {
    let dir = tempfile::tempdir().unwrap();
    let mut pgm = b"P5\n40 40\n255\n".to_vec();
    pgm.extend(std::iter::repeat_n(254u8, 1600));
    std::fs::write(dir.path().join("big.pgm"), pgm).unwrap();
    std::fs::write(
        dir.path().join("big.yaml"),
        "image: big.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
    )
    .unwrap();
    let big = dir.path().join("big.yaml");
    let out = without_display(&[
        "view".as_ref(),
        "classroom-three".as_ref(),
        "--max-cells".as_ref(),
        "1000".as_ref(),
        "--global".as_ref(),
        big.as_os_str(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("big.yaml") && err.contains("40 × 40 cells is over the limit of 1000"),
        "{err}"
    );
}

// The map panel alone: pan, zoom, refit, and its scale bar.
mod map_panel {
    use eframe::egui::{self, Pos2, Rect, Vec2};
    use egui::{Event, Modifiers, PointerButton};
    use egui_kittest::Harness;
    use mrmap::grid::OccupancyGrid;
    use mrmap::grid::{CellState, GridGeometry};
    use mrmap::pose::Pose2;
    use mrmap::view::map_view::{MapView, bar_length};

    /// A 10 × 5 m free map, shown in a 400 × 300 panel; the state is the view and its rectangle.
    fn map_harness<'a>() -> Harness<'a, (MapView, Rect)> {
        let g = GridGeometry::new(0.1, Pose2::identity(), 100, 50).unwrap();
        let grid = OccupancyGrid::from_states(g, &vec![CellState::Free; g.len()]);
        Harness::builder().with_size([420.0, 320.0]).build_ui_state(
            move |ui, (view, rect): &mut (MapView, Rect)| {
                *rect = view
                    .show(
                        ui,
                        Vec2::new(400.0, 300.0),
                        || grid.geometry().bounds(),
                        |_, _| {},
                    )
                    .rect;
            },
            (MapView::default(), Rect::NOTHING),
        )
    }

    fn under(view: &MapView, rect: Rect, at: Pos2) -> [f64; 2] {
        view.frame_point(rect, at)
    }

    #[test]
    fn a_drag_pans_a_scroll_zooms_about_the_pointer_and_a_refit_fits() {
        let mut h = map_harness();
        h.run_steps(2);
        let (fitted, rect) = *h.state();
        assert!((fitted.centre[0] - 5.0).abs() < 1e-9 && (fitted.centre[1] - 2.5).abs() < 1e-9);
        // 10 m across 400 points, with a margin.
        assert!(
            (fitted.scale - 0.95 * 40.0).abs() < 1e-6,
            "{}",
            fitted.scale
        );

        let start = rect.center();
        let press = |pos: Pos2, pressed: bool| Event::PointerButton {
            pos,
            button: PointerButton::Primary,
            pressed,
            modifiers: Modifiers::default(),
        };
        h.event(Event::PointerMoved(start));
        h.event(press(start, true));
        h.step();
        for k in 1..=10 {
            h.event(Event::PointerMoved(start + Vec2::new(10.0 * k as f32, 0.0)));
            h.step();
        }
        h.event(press(start + Vec2::new(100.0, 0.0), false));
        h.step();
        let (panned, _) = *h.state();
        // Dragged 100 points right: the view looks 100 points' worth further left (egui keeps
        // the first few points of a press as a click).
        let moved = (fitted.centre[0] - panned.centre[0]) * fitted.scale;
        assert!((90.0..=100.5).contains(&moved), "{moved}");
        assert!((panned.centre[1] - fitted.centre[1]).abs() < 1e-9);

        let pointer = rect.center() + Vec2::new(60.0, -40.0);
        h.event(Event::PointerMoved(pointer));
        h.step();
        let before = under(&h.state().0, rect, pointer);
        h.event(Event::MouseWheel {
            unit: egui::MouseWheelUnit::Point,
            delta: Vec2::new(0.0, 120.0),
            phase: egui::TouchPhase::Move,
            source: egui::MouseWheelSource::Wheel,
            modifiers: Modifiers::default(),
        });
        h.run_steps(60);
        let (zoomed, _) = *h.state();
        assert!(
            zoomed.scale > 1.5 * panned.scale,
            "{} → {}",
            panned.scale,
            zoomed.scale
        );
        let after = under(&zoomed, rect, pointer);
        assert!((before[0] - after[0]).abs() < 1e-6 && (before[1] - after[1]).abs() < 1e-6);

        h.state_mut().0.refit();
        h.run_steps(1);
        let (refitted, _) = *h.state();
        assert!((refitted.scale - fitted.scale).abs() < 1e-9);
        assert!((refitted.centre[0] - 5.0).abs() < 1e-9);
    }

    #[test]
    fn the_scale_bar_is_a_round_length() {
        for scale in [3.0, 17.0, 38.0, 120.0, 900.0] {
            let rect = Rect::from_min_size(Pos2::ZERO, Vec2::new(400.0, 300.0));
            let length = bar_length(rect, scale);
            let mantissa = length / 10f64.powf(length.log10().floor());
            assert!(
                [1.0, 2.0, 5.0].iter().any(|m| (mantissa - m).abs() < 1e-9),
                "{length}"
            );
            let px = length * scale;
            assert!(
                (26.0..=67.0).contains(&px),
                "{length} m is {px} points at {scale}"
            );
        }
    }
}
