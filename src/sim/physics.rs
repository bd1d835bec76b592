//! Rigid-body physics with rapier2d: robots are disc bodies driven by velocity commands, walls are
//! static boxes covering the raster's wall cells. This file is the only boundary between mrmap's
//! f64 nalgebra poses and rapier/parry's f32 glam types.

use crate::pose::{Pose2, pose};
use crate::world::{World, colliders::wall_rectangles};
use nalgebra::Point2;
use rapier2d::prelude::*;

/// A point for parry/rapier.
pub fn to_glam(p: &Point2<f64>) -> Vector {
    Vector::new(p.x as f32, p.y as f32)
}

/// Longest physics step (s): contacts are resolved at this period or faster, so that bodies
/// closing at 1 m/s overlap by no more than a few millimetres.
const MAX_SUBSTEP: f64 = 0.02;

/// The physical world of walls and robot bodies.
pub struct Physics {
    world: PhysicsWorld,
    substeps: usize,
    /// The whole time step and the substep (s).
    dt: f32,
    substep_dt: f32,
    bodies: Vec<RigidBodyHandle>,
    colliders: Vec<ColliderHandle>,
    touching: Vec<bool>,
}

impl Physics {
    /// Walls of `world` and one disc per (start pose, radius).
    pub fn new(world: &World, dt: f64, robots: &[(Pose2, f64)]) -> Self {
        let mut pw = PhysicsWorld::new();
        pw.gravity = Vector::ZERO;
        let substeps = (dt / MAX_SUBSTEP).ceil().max(1.0) as usize;
        let substep_dt = (dt / substeps as f64) as f32;
        pw.integration_parameters.dt = substep_dt;
        let g = world.geometry();
        let walls = pw.insert_body(RigidBodyBuilder::fixed());
        for r in wall_rectangles(world) {
            let lo = g.from_cell_coords(r.col0 as f64, r.row0 as f64);
            let hi = g.from_cell_coords(r.col1 as f64, r.row1 as f64);
            let half = (hi - lo) / 2.0;
            let center = lo + half;
            let collider = ColliderBuilder::cuboid(half.x as f32, half.y as f32)
                .translation(to_glam(&center))
                .friction(0.0)
                .restitution(0.0);
            pw.insert_collider(collider, Some(walls));
        }
        let mut bodies = Vec::new();
        let mut colliders = Vec::new();
        for (start, radius) in robots {
            let body = RigidBodyBuilder::dynamic()
                .translation(Vector::new(
                    start.translation.x as f32,
                    start.translation.y as f32,
                ))
                .rotation(start.rotation.angle() as f32)
                .can_sleep(false)
                .ccd_enabled(true);
            let collider = ColliderBuilder::ball(*radius as f32)
                .friction(0.0)
                .restitution(0.0)
                .density(1.0);
            let (b, c) = pw.insert(body, collider);
            bodies.push(b);
            colliders.push(c);
        }
        let n = bodies.len();
        Self {
            world: pw,
            substeps,
            dt: dt as f32,
            substep_dt,
            bodies,
            colliders,
            touching: vec![false; n],
        }
    }

    /// Commands robot `i` to move at `v` (m/s) along its heading and turn at `w` (rad/s).
    pub fn set_velocity(&mut self, i: usize, v: f64, w: f64) {
        let body = &mut self.world.bodies[self.bodies[i]];
        let heading = body.rotation().angle();
        body.set_linvel(Vector::new(heading.cos(), heading.sin()) * v as f32, true);
        body.set_angvel(w as f32, true);
    }

    /// Advances by one time step, velocities held, and updates the contact flags. The step is
    /// cut into substeps unless `clear`: the caller's word that no body can reach a wall or
    /// another body within it, when there are no contacts to resolve and one step of free motion
    /// at constant velocity lands where the substeps would (to rounding), for a fifth of the cost.
    pub fn step(&mut self, clear: bool) {
        if clear {
            self.world.integration_parameters.dt = self.dt;
            self.world.step();
            self.world.integration_parameters.dt = self.substep_dt;
        } else {
            for _ in 0..self.substeps {
                self.world.step();
            }
        }
        for (i, &c) in self.colliders.iter().enumerate() {
            self.touching[i] = self
                .world
                .narrow_phase
                .contact_pairs_with(c)
                .any(|pair| pair.has_any_active_contact());
        }
    }

    /// Pose of robot `i`.
    pub fn pose(&self, i: usize) -> Pose2 {
        let p = self.world.bodies[self.bodies[i]].position();
        pose(
            p.translation.x as f64,
            p.translation.y as f64,
            p.rotation.angle() as f64,
        )
    }

    /// True while robot `i` touches a wall or another robot.
    pub fn touching(&self, i: usize) -> bool {
        self.touching[i]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_whole_step_in_free_space_lands_where_the_substeps_do() {
        let world = World::walled_square(200, 0.05); // 10 m × 10 m
        for (v, w) in [(0.5, 0.0), (0.4, 0.8), (0.0, -1.2), (0.3, -0.5)] {
            let start = [(pose(5.0, 5.0, 0.3), 0.2)];
            let mut cut = Physics::new(&world, 0.1, &start);
            let mut whole = Physics::new(&world, 0.1, &start);
            assert_eq!(cut.substeps, 5);
            for _ in 0..20 {
                cut.set_velocity(0, v, w);
                cut.step(false);
                whole.set_velocity(0, v, w);
                whole.step(true);
            }
            let (a, b) = (cut.pose(0), whole.pose(0));
            let apart = (a.translation.vector - b.translation.vector).norm();
            let turned = crate::pose::normalize_angle(a.rotation.angle() - b.rotation.angle());
            // Rapier integrates a turn to first order within a step, so the whole step turns by
            // about 1e-5 rad a step less than its five parts (7e-5 m and 2e-4 rad over these 2 s
            // at 0.8 rad/s); far below the odometry's noise.
            assert!(
                apart < 5e-4 && turned.abs() < 1e-3,
                "{v} {w}: {apart} m, {turned} rad"
            );
            // And both moved as commanded: 2 s along an arc of radius v/w, whose chord this is.
            let moved = (a.translation.vector - start[0].0.translation.vector).norm();
            let chord: f64 = if w == 0.0 {
                2.0 * v
            } else {
                (2.0 * v / w * (w * 2.0 / 2.0).sin()).abs()
            };
            assert!(
                (moved - chord).abs() < 0.02,
                "{v} {w}: moved {moved} m, not {chord}"
            );
            assert!(!cut.touching(0) && !whole.touching(0));
        }
    }
}
