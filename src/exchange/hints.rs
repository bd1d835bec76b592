//! Rendezvous hints: a sighting of robot b by robot a at time t, with both robots' SLAM poses at
//! t, places b's map frame in a's: T_ab = A(t) · z · B(t)⁻¹, where z is b's pose measured in a's
//! frame. The merge engine verifies a hint like any other candidate.

use crate::pose::Pose2;
use crate::robot::Sighting;
use crate::slam::TrajectoryPoint;

/// Two scans closer than this are taken as simultaneous (s): robots scan on the same clock.
const SAME_TIME_S: f64 = 0.06;

/// The pose of `trajectory` at `time`, if it has a scan then.
pub fn pose_at(trajectory: &[TrajectoryPoint], time: f64) -> Option<Pose2> {
    let k = trajectory.partition_point(|p| p.time < time - SAME_TIME_S);
    trajectory
        .get(k)
        .filter(|p| (p.time - time).abs() <= SAME_TIME_S)
        .map(|p| p.pose)
}

/// The hint for the pose of b's map frame in a's map frame from the latest sighting between
/// them (by either) for which both trajectories have a pose.
pub fn rendezvous_hint(
    a: usize,
    b: usize,
    sightings: &[&[Sighting]],
    trajectories: &[Option<&[TrajectoryPoint]>],
) -> Option<Pose2> {
    let mut best: Option<(f64, Pose2)> = None;
    for (observer, list) in sightings.iter().enumerate() {
        let target = match observer {
            o if o == a => b,
            o if o == b => a,
            _ => continue,
        };
        let Some(other) = trajectories.get(target).copied().flatten() else {
            continue;
        };
        for s in list.iter().rev() {
            if s.teammate != target || best.is_some_and(|(t, _)| t >= s.time) {
                continue;
            }
            let Some(target_pose) = pose_at(other, s.time) else {
                continue;
            };
            let hint = if observer == a {
                s.own_pose * s.relative * target_pose.inverse()
            } else {
                target_pose * s.relative.inverse() * s.own_pose.inverse()
            };
            best = Some((s.time, hint));
            break;
        }
    }
    best.map(|(_, h)| h)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::{pose, xy_theta};

    #[test]
    fn a_sighting_by_either_robot_gives_the_frames_transform() {
        // Map frames: a's at the world origin, b's at (4, 1, 90°).
        let frame_b = pose(4.0, 1.0, std::f64::consts::FRAC_PI_2);
        let world_a = pose(2.0, 2.0, 0.3);
        let world_b = pose(3.0, 3.5, -1.0);
        // Each robot's SLAM pose in its own map frame.
        let a_in_map = world_a;
        let b_in_map = frame_b.inverse() * world_b;
        let traj = |p: Pose2| {
            vec![
                TrajectoryPoint {
                    time: 9.9,
                    pose: pose(0.0, 0.0, 0.0),
                    score: None,
                },
                TrajectoryPoint {
                    time: 10.0,
                    pose: p,
                    score: None,
                },
            ]
        };
        let (ta, tb) = (traj(a_in_map), traj(b_in_map));
        let by_a = [Sighting {
            time: 10.0,
            teammate: 1,
            relative: world_a.inverse() * world_b,
            own_pose: a_in_map,
        }];
        let by_b = [Sighting {
            time: 10.0,
            teammate: 0,
            relative: world_b.inverse() * world_a,
            own_pose: b_in_map,
        }];
        let none: [Sighting; 0] = [];
        for lists in [[&by_a[..], &none[..]], [&none[..], &by_b[..]]] {
            let h = rendezvous_hint(0, 1, &lists, &[Some(&ta), Some(&tb)]).unwrap();
            let (x, y, t) = xy_theta(&(frame_b.inverse() * h));
            assert!(
                x.abs() < 1e-9 && y.abs() < 1e-9 && t.abs() < 1e-9,
                "{x} {y} {t}"
            );
        }
        // Without the other robot's pose at that time there is no hint.
        assert!(rendezvous_hint(0, 1, &[&by_a, &none], &[Some(&ta), Some(&ta[..1])]).is_none());
        assert!(rendezvous_hint(0, 1, &[&by_a, &none], &[Some(&ta), None]).is_none());
    }
}
