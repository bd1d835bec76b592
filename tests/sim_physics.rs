//! The simulator's physics and sensors against geometry worked out by hand.

use mrmap::pose::{normalize_angle, position, xy_theta};
use mrmap::scenario::Scenario;
use mrmap::sim::Simulation;
use mrmap::world::{World, drawing::Canvas};
use std::path::Path;

/// A 10 × 6 m room at 0.02 m with 0.1 m walls: the inner faces are at x = 0.1 and x = 9.9.
fn room() -> World {
    let mut c = Canvas::new(10.0, 6.0, 0.02);
    c.border(0.1);
    c.into_world()
}

fn scenario(robots: &str) -> Scenario {
    let text =
        format!("world = {{ image = \"unused.png\", resolution = 0.02 }}\nduration = 60\n{robots}");
    Scenario::parse(Path::new("test.toml"), &text).unwrap()
}

fn run_for(sim: &mut Simulation, seconds: f64) {
    let steps = (seconds / sim.dt()).round() as usize;
    for _ in 0..steps {
        sim.step();
    }
}

#[test]
fn straight_drive_of_two_seconds_at_half_a_metre_per_second_ends_one_metre_away() {
    for theta in [0, 37, 90, 200] {
        let s = scenario(&format!(
            "[[robots]]\nname = \"a\"\nstart = {{ x = 5.0, y = 3.0, theta_deg = {theta} }}\nlimits = {{ a_max = 2.0 }}\nscript = [{{ v = 0.5, duration = 2.0 }}]\n"
        ));
        let mut sim = Simulation::new(&s, &room()).unwrap();
        run_for(&mut sim, 4.0); // the drive, then time to brake
        let t = sim.truth(0);
        let moved = (position(&t.pose) - position(&s.robots[0].start)).norm();
        assert!(
            (moved - 1.0).abs() <= 0.02,
            "heading {theta}°: moved {moved} m"
        );
        let heading_change =
            normalize_angle(t.pose.rotation.angle() - s.robots[0].start.rotation.angle());
        assert!(
            heading_change.abs() < 1e-3,
            "heading {theta}°: turned {heading_change}"
        );
        assert!((t.distance - moved).abs() < 1e-3);
    }
}

#[test]
fn robot_driven_into_a_wall_stops_at_it() {
    let s = scenario(
        "[[robots]]\nname = \"a\"\nstart = { x = 8.0, y = 3.0 }\nscript = [{ v = 0.5, duration = 10.0 }]\n",
    );
    let mut sim = Simulation::new(&s, &room()).unwrap();
    run_for(&mut sim, 12.0);
    let t = sim.truth(0);
    let (x, y, _) = xy_theta(&t.pose);
    // Body of radius 0.18 against the face at x = 9.9: centre at 9.72, within one cell.
    assert!((x - 9.72).abs() <= 0.02, "stopped at x = {x}");
    assert!((y - 3.0).abs() < 0.01, "slid to y = {y}");
    assert!(t.collisions >= 1, "the contact is counted");
}

#[test]
fn beam_towards_a_known_wall_returns_the_geometric_distance() {
    let s = scenario(
        "[[robots]]\nname = \"a\"\nstart = { x = 3.0, y = 2.0 }\nlidar = { beams = 360, fov_deg = 360, noise_sigma = 0.0, max_range = 12.0 }\n",
    );
    let mut sim = Simulation::new(&s, &room()).unwrap();
    let scan = &sim.step()[0];
    let (first, inc) = s.robots[0].lidar.beam_angles();
    for (bearing_deg, expected) in [(0.0, 6.9), (180.0, 2.9), (90.0, 3.9), (-90.0, 1.9)] {
        let i = ((f64::to_radians(bearing_deg) - first) / inc).round() as usize % 360;
        let r = scan.ranges[i] as f64;
        assert!(
            (r - expected).abs() <= 0.02,
            "bearing {bearing_deg}°: {r} m, expected {expected} m"
        );
    }
}

#[test]
fn teammate_appears_in_the_scan_at_its_range_and_bearing() {
    let s = scenario(
        "[[robots]]\nname = \"a\"\nstart = { x = 3.0, y = 3.0, theta_deg = 30 }\nlidar = { beams = 720, fov_deg = 360, noise_sigma = 0.0 }\n\
         [[robots]]\nname = \"b\"\nstart = { x = 5.0, y = 4.0 }\nradius = 0.25\nlidar = { beams = 720, fov_deg = 360, noise_sigma = 0.0 }\n",
    );
    let mut sim = Simulation::new(&s, &room()).unwrap();
    let scans = sim.step();
    let a = scans.iter().find(|r| r.robot == 0).unwrap();
    let (first, inc) = s.robots[0].lidar.beam_angles();
    // b is √5 m away at world bearing atan2(1, 2); relative to a's heading, minus 30°.
    let bearing = normalize_angle(1f64.atan2(2.0) - 30f64.to_radians());
    let i = ((bearing - first) / inc).round() as usize;
    let expected = 5f64.sqrt() - 0.25;
    assert!(
        (a.ranges[i] as f64 - expected).abs() < 0.01,
        "range {} vs {expected}",
        a.ranges[i]
    );
    // And the other way round: b sees a's body (radius 0.18) at the reverse bearing.
    let b = scans.iter().find(|r| r.robot == 1).unwrap();
    let (first_b, inc_b) = s.robots[1].lidar.beam_angles();
    let back = normalize_angle(1f64.atan2(2.0) + std::f64::consts::PI);
    let j = ((back - first_b) / inc_b).round() as usize;
    assert!(
        (b.ranges[j] as f64 - (5f64.sqrt() - 0.18)).abs() < 0.03,
        "range {}",
        b.ranges[j]
    );
}

#[test]
fn robots_never_pass_through_each_other() {
    let s = scenario(
        "[[robots]]\nname = \"a\"\nstart = { x = 3.0, y = 3.0 }\nscript = [{ v = 0.5, duration = 8.0 }]\n\
         [[robots]]\nname = \"b\"\nstart = { x = 7.0, y = 3.0, theta_deg = 180 }\nscript = [{ v = 0.5, duration = 8.0 }]\n",
    );
    let mut sim = Simulation::new(&s, &room()).unwrap();
    for _ in 0..100 {
        sim.step();
        let gap = (position(&sim.truth(0).pose) - position(&sim.truth(1).pose)).norm();
        assert!(gap >= 0.36 - 0.01, "bodies overlap: centres {gap} m apart");
    }
    assert!(position(&sim.truth(0).pose).x < position(&sim.truth(1).pose).x);
}
