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
        .build_eframe(|_| app)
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
        .build_eframe(|_| app("classroom-three", 5.0, dir.path()));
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
