//! The built-in scenes for the core's own tests, as specs.
//!
//! The core reads no files, so its tests build the set-ups of `assets/scenes/*.ron` here; a
//! test in `crate::scene_file` parses each file and checks it equals the spec below, so the two
//! cannot drift apart.

use super::scene_spec::{BodySpec, Packing, SceneSpec, TankLayout, WaterBox};
use super::{Advection, BodyKind, SceneKind, Simulation, Slosh, Transfer};
use glam::Vec2;

/// The spec `assets/scenes/<kind>.ron` holds.
pub(crate) fn spec(kind: SceneKind) -> SceneSpec {
    match kind {
        SceneKind::Tank => SceneSpec {
            layout: TankLayout::Muller,
            water: vec![WaterBox {
                min: Vec2::ZERO,
                max: Vec2::new(3.2262, 2.4),
                packing: Packing::Muller,
            }],
            bodies: vec![BodySpec {
                centre: Vec2::new(3.0, 2.0),
                radius: 0.15,
                kind: BodyKind::Draggable,
                velocity: Vec2::ZERO,
            }],
            advection: Advection::Midpoint,
            ..SceneSpec::open_tank("tank", Vec2::new(5.377, 3.0), 100, Vec2::ZERO)
        },
        SceneKind::DamBreak => SceneSpec {
            transfer: Transfer::Apic,
            ..SceneSpec::open_tank("dam_break", Vec2::new(6.0, 2.0), 64, Vec2::new(1.0, 1.0))
        },
        SceneKind::Still => SceneSpec {
            sub_cell_surface: true,
            ..SceneSpec::open_tank("still", Vec2::new(2.0, 1.0), 50, Vec2::new(2.0, 0.5))
        },
        SceneKind::Slosh => SceneSpec {
            slosh: Some(Slosh::default()),
            sub_cell_surface: true,
            transfer: Transfer::Apic,
            separation_distance: 0.95,
            ..SceneSpec::open_tank("slosh", Vec2::new(1.0, 1.0), 100, Vec2::new(1.0, 0.5))
        },
        SceneKind::Float => SceneSpec {
            bodies: vec![BodySpec {
                centre: Vec2::new(1.0, 0.8),
                radius: 0.1,
                kind: BodyKind::Free { density: 500.0 },
                velocity: Vec2::ZERO,
            }],
            sub_cell_surface: true,
            ..SceneSpec::open_tank("float", Vec2::new(2.0, 1.0), 50, Vec2::new(2.0, 0.5))
        },
    }
}

/// A simulation of the built-in `kind` at `resolution`.
pub(crate) fn simulation(kind: SceneKind, resolution: u32) -> Simulation {
    Simulation::new(spec(kind).build(Some(resolution)).expect("valid scene"))
}
