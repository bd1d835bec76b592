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
        pw.integration_parameters.dt = (dt / substeps as f64) as f32;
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

    /// Advances by one time step (in substeps, velocities held) and updates the contact flags.
    pub fn step(&mut self) {
        for _ in 0..self.substeps {
            self.world.step();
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
