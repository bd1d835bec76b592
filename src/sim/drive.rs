//! Differential drive and the teleop script that drives it.

use super::wander::Wander;
use crate::pose::{Pose2, normalize_angle, xy_theta};
use crate::scenario::{DriveLimits, ScriptStep};

/// Commanded velocities, ramped within the acceleration limits and clipped to the speed limits.
#[derive(Debug, Clone, Copy)]
pub struct DiffDrive {
    limits: DriveLimits,
    v: f64,
    w: f64,
}

impl DiffDrive {
    /// A base at rest.
    pub fn new(limits: DriveLimits) -> Self {
        Self {
            limits,
            v: 0.0,
            w: 0.0,
        }
    }

    /// Moves the actual velocities towards the command for one step of `dt`; returns (v, ω).
    pub fn update(&mut self, cmd_v: f64, cmd_w: f64, dt: f64) -> (f64, f64) {
        let l = &self.limits;
        let target_v = cmd_v.clamp(-l.v_max, l.v_max);
        let target_w = cmd_w.clamp(-l.w_max, l.w_max);
        self.v += (target_v - self.v).clamp(-l.a_max * dt, l.a_max * dt);
        self.w += (target_w - self.w).clamp(-l.alpha_max * dt, l.alpha_max * dt);
        (self.v, self.w)
    }

    /// The current forward speed (m/s).
    pub fn speed(&self) -> f64 {
        self.v
    }
}

/// Plays a teleop script: velocity segments as a person at the keyboard, and waypoints reached with
/// a turn-then-drive controller (what a person steering towards a point does).
#[derive(Debug, Clone)]
pub struct Teleop {
    steps: Vec<ScriptStep>,
    index: usize,
    elapsed: f64,
    limits: DriveLimits,
    wander: Wander,
}

impl Teleop {
    /// A player for `steps`; `wander` drives its wander steps.
    pub fn new(steps: Vec<ScriptStep>, limits: DriveLimits, wander: Wander) -> Self {
        Self {
            steps,
            index: 0,
            elapsed: 0.0,
            limits,
            wander,
        }
    }

    /// True once every step has ended.
    pub fn finished(&self) -> bool {
        self.index >= self.steps.len()
    }

    /// The command (v, ω) for the next `dt`, given where the robot is and the scan its laser took
    /// now, if it took one (a wandering robot decides on its scans).
    pub fn command(&mut self, pose: &Pose2, dt: f64, scan: Option<&[f32]>) -> (f64, f64) {
        while let Some(step) = self.steps.get(self.index) {
            match *step {
                ScriptStep::Wander { duration } => {
                    if self.elapsed + 0.5 * dt < duration {
                        self.elapsed += dt;
                        if let Some(ranges) = scan {
                            self.wander.on_scan(ranges);
                        }
                        return self.wander.command();
                    }
                }
                ScriptStep::Velocity { v, w, duration } => {
                    // Half a step of slack, so that a 2 s segment at dt = 0.1 is exactly 20 steps.
                    if self.elapsed + 0.5 * dt < duration {
                        self.elapsed += dt;
                        return (v, w);
                    }
                }
                ScriptStep::Goto {
                    x,
                    y,
                    tolerance,
                    timeout,
                } => {
                    let (px, py, theta) = xy_theta(pose);
                    let (dx, dy) = (x - px, y - py);
                    let dist = dx.hypot(dy);
                    if dist > tolerance && self.elapsed < timeout {
                        self.elapsed += dt;
                        return self.steer(normalize_angle(dy.atan2(dx) - theta), dist);
                    }
                }
            }
            self.index += 1;
            self.elapsed = 0.0;
        }
        (0.0, 0.0)
    }

    fn steer(&self, heading_error: f64, dist: f64) -> (f64, f64) {
        let w = (2.0 * heading_error).clamp(-self.limits.w_max, self.limits.w_max);
        // Turn on the spot when far off; slow down over the last 0.4 m.
        let v = if heading_error.abs() < 0.6 {
            self.limits.v_max * heading_error.cos() * (dist / 0.4).clamp(0.15, 1.0)
        } else {
            0.0
        };
        (v, w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::pose;

    #[test]
    fn ramps_within_acceleration_limits() {
        let mut d = DiffDrive::new(DriveLimits {
            v_max: 0.5,
            w_max: 1.0,
            a_max: 1.0,
            alpha_max: 2.0,
        });
        let (v, w) = d.update(2.0, -3.0, 0.1);
        assert!((v - 0.1).abs() < 1e-12 && (w + 0.2).abs() < 1e-12);
        for _ in 0..20 {
            d.update(2.0, -3.0, 0.1);
        }
        let (v, w) = d.update(2.0, -3.0, 0.1);
        assert_eq!((v, w), (0.5, -1.0));
    }

    #[test]
    fn velocity_segments_last_their_duration() {
        let steps = vec![
            ScriptStep::Velocity {
                v: 0.5,
                w: 0.0,
                duration: 2.0,
            },
            ScriptStep::Velocity {
                v: 0.0,
                w: 1.0,
                duration: 0.3,
            },
        ];
        let mut t = Teleop::new(steps, DriveLimits::default(), Wander::new(0, 0));
        let p = pose(0.0, 0.0, 0.0);
        let cmds: Vec<_> = (0..25).map(|_| t.command(&p, 0.1, None)).collect();
        assert!(cmds[..20].iter().all(|&c| c == (0.5, 0.0)));
        assert!(cmds[20..23].iter().all(|&c| c == (0.0, 1.0)));
        assert_eq!(cmds[23], (0.0, 0.0));
        assert!(t.finished());
    }

    #[test]
    fn goto_turns_towards_the_target_then_ends_on_arrival() {
        let steps = vec![ScriptStep::Goto {
            x: 0.0,
            y: 1.0,
            tolerance: 0.05,
            timeout: 10.0,
        }];
        let mut t = Teleop::new(steps, DriveLimits::default(), Wander::new(0, 0));
        let (v, w) = t.command(&pose(0.0, 0.0, 0.0), 0.1, None);
        assert_eq!(v, 0.0);
        assert!(w > 0.0, "turns left towards +y");
        let (v, _) = t.command(&pose(0.0, 0.0, std::f64::consts::FRAC_PI_2), 0.1, None);
        assert!(v > 0.0);
        t.command(&pose(0.0, 0.99, std::f64::consts::FRAC_PI_2), 0.1, None);
        assert!(t.finished());
    }
}
