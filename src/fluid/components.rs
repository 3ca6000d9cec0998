//! Per-entity state: particles and obstacles are entities.
//!
//! Every particle has exactly [`Particle`], [`Position`], [`Velocity`] and [`AffineVelocity`]
//! (plus whatever the sandbox registers as required for drawing), so all particles share one
//! archetype and one table, and `Query::contiguous_iter_mut` hands the core one slice of each.
//! The newtypes are `#[repr(transparent)]`, so a `&mut [Position]` is viewed as `&mut [Vec2]`
//! without copying (`bytemuck::TransparentWrapper`).

use crate::sim;
use bevy::prelude::*;
use bytemuck::TransparentWrapper;

/// Marks a water particle.
#[derive(Component, Reflect, Clone, Copy, Debug, Default)]
#[reflect(Component)]
#[require(Position, Velocity, AffineVelocity)]
pub struct Particle;

/// Particle centre in simulation metres (origin at the outer corner of the tank's wall cells).
#[derive(Component, Reflect, TransparentWrapper, Clone, Copy, Debug, Default, PartialEq)]
#[reflect(Component)]
#[repr(transparent)]
pub struct Position(pub Vec2);

/// Particle velocity, m/s.
#[derive(Component, Reflect, TransparentWrapper, Clone, Copy, Debug, Default, PartialEq)]
#[reflect(Component)]
#[repr(transparent)]
pub struct Velocity(pub Vec2);

/// APIC affine velocity (columns: gradients of `u` and `v`); zero with PIC/FLIP.
#[derive(Component, Reflect, TransparentWrapper, Clone, Copy, Debug, PartialEq)]
#[reflect(Component)]
#[repr(transparent)]
pub struct AffineVelocity(pub Mat2);

impl Default for AffineVelocity {
    fn default() -> Self {
        Self(Mat2::ZERO)
    }
}

/// A circular solid the fluid flows around; dragged with the mouse in the sandbox.
#[derive(Component, TransparentWrapper, Clone, Copy, Debug, PartialEq)]
#[repr(transparent)]
pub struct ObstacleBody(pub sim::Obstacle);
