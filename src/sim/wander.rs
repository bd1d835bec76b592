//! Stage's example controller `wander` (`examples/ctrl/wander.cc`), decided on each of the robot's
//! own laser scans: cruise straight at 0.4 m/s; when something is closer than 1 m in the middle
//! third of the scan, or closer than 0.3 m anywhere, creep (or stop, for the latter) and turn at
//! 0.5 rad/s away from the nearer side, keeping that turn for 10–19 scans (drawn at random).

use super::{Stream, rng_for};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

const CRUISE_SPEED: f64 = 0.4;
const AVOID_SPEED: f64 = 0.05;
const AVOID_TURN: f64 = 0.5;
const MIN_FRONT_DISTANCE: f32 = 1.0;
const STOP_DISTANCE: f32 = 0.3;
const AVOID_SCANS: u32 = 10;

/// One robot's wander controller.
#[derive(Debug, Clone)]
pub struct Wander {
    avoid_left: u32,
    command: (f64, f64),
    rng: ChaCha8Rng,
}

impl Wander {
    /// The controller of robot `robot`, seeded from the scenario's seed.
    pub fn new(seed: u64, robot: usize) -> Self {
        Self {
            avoid_left: 0,
            command: (0.0, 0.0),
            rng: rng_for(seed, robot, Stream::Wander),
        }
    }

    /// Decides on a new scan (ranges from the right edge of the fan to the left; no return is
    /// infinite).
    pub fn on_scan(&mut self, ranges: &[f32]) {
        let n = ranges.len();
        if n == 0 {
            return;
        }
        // The front third (beams strictly between n/3 and n − n/3), the right half (up to n/2)
        // and the left: slices, so each test is one loop the compiler can vectorise.
        let nearest = |beams: &[f32]| beams.iter().fold(f32::INFINITY, |m, &r| m.min(r));
        let front = &ranges[(n / 3 + 1).min(n - n / 3)..n - n / 3];
        let obstruction = front.iter().any(|&r| r < MIN_FRONT_DISTANCE);
        let stop = ranges.iter().any(|&r| r < STOP_DISTANCE);
        let (right, left) = ranges.split_at(n / 2 + 1);
        let (min_left, min_right) = (nearest(left), nearest(right));
        if obstruction || stop || self.avoid_left > 0 {
            let v = if stop { 0.0 } else { AVOID_SPEED };
            let mut w = self.command.1;
            if self.avoid_left == 0 {
                self.avoid_left = self.rng.random_range(AVOID_SCANS..2 * AVOID_SCANS);
                w = if min_left < min_right {
                    -AVOID_TURN
                } else {
                    AVOID_TURN
                };
            }
            self.avoid_left -= 1;
            self.command = (v, w);
        } else {
            self.command = (CRUISE_SPEED, 0.0);
        }
    }

    /// The command (v, ω) decided on the last scan.
    pub fn command(&self) -> (f64, f64) {
        self.command
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cruises_in_the_open_and_turns_away_from_the_nearer_side() {
        let mut w = Wander::new(1, 0);
        w.on_scan(&[f32::INFINITY; 180]);
        assert_eq!(w.command(), (CRUISE_SPEED, 0.0));
        // A wall ahead, nearer on the left (high indices).
        let ranges: Vec<f32> = (0..180).map(|i| if i > 100 { 0.8 } else { 2.0 }).collect();
        w.on_scan(&ranges);
        assert_eq!(w.command(), (AVOID_SPEED, -AVOID_TURN));
        // It keeps turning the same way for 10–19 scans, even once the way is clear.
        let mut turning = 1;
        loop {
            w.on_scan(&[f32::INFINITY; 180]);
            if w.command() == (CRUISE_SPEED, 0.0) {
                break;
            }
            assert_eq!(w.command(), (AVOID_SPEED, -AVOID_TURN));
            turning += 1;
        }
        assert!((10..20).contains(&turning), "{turning}");
        // Something within 0.3 m stops it while it turns, towards the open right this time.
        let close: Vec<f32> = (0..180).map(|i| if i < 20 { 0.25 } else { 5.0 }).collect();
        w.on_scan(&close);
        assert_eq!(w.command(), (0.0, AVOID_TURN));
    }

    #[test]
    fn the_turn_lengths_come_from_the_seed() {
        let run = |seed| {
            let mut w = Wander::new(seed, 2);
            let wall = vec![0.5f32; 90];
            (0..200)
                .map(|_| {
                    w.on_scan(&wall);
                    w.avoid_left
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(run(5), run(5));
        assert_ne!(run(5), run(6));
    }
}
