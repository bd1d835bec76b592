//! The viewer's model without a window: the clock, teleop, "merge now" and saving, as commands.

use mrmap::live::LiveSession;
use mrmap::live::control::{Command, Controller};
use mrmap::pose::xy_theta;
use mrmap::scenario::builtin;

fn controller(name: &str) -> Controller {
    Controller::new(LiveSession::new(builtin::builtin(name).unwrap().unwrap()).unwrap())
}

fn at(c: &Controller, i: usize) -> (f64, f64) {
    let (x, y, _) = xy_theta(&c.true_pose(i));
    (x, y)
}

#[test]
fn the_clock_runs_at_the_chosen_speed_only_while_playing_and_never_owes_a_backlog() {
    let mut c = controller("arena1-two");
    c.apply(Command::Advance(1.0)).unwrap();
    assert_eq!(c.time(), 0.0, "paused");
    c.apply(Command::Play).unwrap();
    c.apply(Command::SetSpeed(2.0)).unwrap();
    c.apply(Command::Advance(0.5)).unwrap();
    assert!((c.time() - 1.0).abs() < 1e-9, "{}", c.time());
    // A frame that took 10 s of wall time cannot be caught up: at most max_steps_per_frame.
    c.max_steps_per_frame = 5;
    c.apply(Command::Advance(10.0)).unwrap();
    assert!((c.time() - 1.5).abs() < 1e-9, "{}", c.time());
    c.apply(Command::Advance(0.05)).unwrap();
    assert!(
        c.time() <= 1.7 + 1e-9,
        "the dropped time is not owed: {}",
        c.time()
    );
    assert!(c.apply(Command::SetSpeed(f64::NAN)).is_err());
    assert!(c.apply(Command::SetSpeed(0.0)).is_err());
    c.apply(Command::Pause).unwrap();
    let t = c.time();
    c.apply(Command::Step).unwrap();
    assert!((c.time() - t - 0.1).abs() < 1e-9);
}

#[test]
fn keys_drive_the_selected_robot_and_releasing_them_hands_it_back_to_its_script() {
    let mut c = controller("arena1-two");
    c.apply(Command::Play).unwrap();
    let start = at(&c, 1);
    // Nothing selected: a drive command goes nowhere.
    c.apply(Command::Drive {
        forward: 1.0,
        turn: 0.0,
    })
    .unwrap();
    c.apply(Command::Advance(1.0)).unwrap();
    assert_eq!(at(&c, 1), start);
    c.apply(Command::Select(Some(1))).unwrap();
    for _ in 0..20 {
        c.apply(Command::Drive {
            forward: 1.0,
            turn: 0.0,
        })
        .unwrap();
        c.apply(Command::Advance(0.1)).unwrap();
    }
    let driven = at(&c, 1);
    assert!(driven.1 - start.1 > 0.3, "{driven:?} from {start:?}");
    c.apply(Command::Drive {
        forward: 0.0,
        turn: 0.0,
    })
    .unwrap();
    c.apply(Command::Advance(3.0)).unwrap();
    let stopped = at(&c, 1);
    c.apply(Command::Advance(1.0)).unwrap();
    assert_eq!(at(&c, 1), stopped, "robot_1 has no script: it stays");
    // Selecting another robot releases the first.
    c.apply(Command::Drive {
        forward: 1.0,
        turn: 0.0,
    })
    .unwrap();
    c.apply(Command::Select(Some(0))).unwrap();
    let released = at(&c, 1);
    c.apply(Command::Advance(3.0)).unwrap();
    let after = at(&c, 1);
    assert!((after.0 - released.0).hypot(after.1 - released.1) < 0.3);
}

#[test]
fn merge_now_needs_two_maps_and_then_joins_them() {
    let mut c = controller("arena1-two");
    c.apply(Command::MergeNow).unwrap();
    assert!(c.global().is_none());
    assert!(c.message().contains("fewer than two"), "{}", c.message());
    c.apply(Command::Play).unwrap();
    c.apply(Command::SetSpeed(10.0)).unwrap();
    c.max_steps_per_frame = 1000;
    c.apply(Command::Advance(1.5)).unwrap();
    c.apply(Command::MergeNow).unwrap();
    let g = c.global().expect("a global map");
    assert_eq!(g.made_by, "merge now");
    assert_eq!(g.contributors, vec![0, 1], "{}", c.message());
}

#[test]
fn saved_maps_appear_all_at_once_and_never_replace_a_stranger() {
    let dir = tempfile::tempdir().unwrap();
    let mut c = controller("arena1-two");
    c.apply(Command::Step).unwrap();
    let out = dir.path().join("maps");
    c.apply(Command::SaveMaps(out.clone())).unwrap();
    for f in [
        "robots/robot_0/map.yaml",
        "robots/robot_1/map.yaml",
        "view.json",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    assert!(!out.join("global.yaml").exists(), "no global map yet");
    // The session so far as a bag: each scan, and each robot's map at the save.
    let count = |topic: &str| {
        let bag = mrmap::ros2::Bag::open(&out.join("run.mcap"), Default::default()).unwrap();
        bag.topic(topic).map_or(0, |t| t.count)
    };
    let scans = c.session().robots()[0].scans();
    assert!(scans > 0);
    assert_eq!(count("/robot_0/scan"), scans);
    assert_eq!(count("/robot_1/map"), 1);
    // Saving again replaces the earlier save, with the steps since; a folder of something else
    // is refused.
    for _ in 0..10 {
        c.apply(Command::Step).unwrap();
    }
    c.apply(Command::SaveMaps(out.clone())).unwrap();
    assert_eq!(count("/robot_0/scan"), c.session().robots()[0].scans());
    assert!(c.session().robots()[0].scans() > scans);
    let other = dir.path().join("thesis");
    std::fs::create_dir_all(&other).unwrap();
    std::fs::write(other.join("chapter1.tex"), "years of work").unwrap();
    let err = c.apply(Command::SaveMaps(other.clone())).unwrap_err();
    assert!(err.is_bad_input(), "{err}");
    assert!(other.join("chapter1.tex").is_file());
}
