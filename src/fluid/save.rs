//! Saving what is running as a scene file: the tank, the walls as they are now, every obstacle
//! and body where it is now, and optionally every particle (a snapshot that resumes exactly).

use super::{
    AffineVelocity, FluidGrid, FluidMessages, LoadedScene, ObstacleBody, Particle, Position,
    SimClock, SloshSettings, Velocity,
};
use crate::scene_file::save::{SaveError, write_file};
use crate::sim::scene_spec::{BodySpec, PaintedCells, ParticleSnapshot};
use crate::sim::{Advection, SceneSpec, Slosh, SloshMode, Transfer};
use bevy::prelude::*;
use std::path::PathBuf;

pub(super) fn plugin(app: &mut App) {
    app.add_message::<SaveRequest>()
        .init_resource::<SaveOutcome>()
        .add_systems(PostUpdate, save_requested);
}

/// Save the running scene to `path`.
#[derive(Message, Clone, Debug, PartialEq)]
pub struct SaveRequest {
    /// Where.
    pub path: PathBuf,
    /// Also every particle, so the session resumes exactly.
    pub snapshot: bool,
    /// Replace an existing file (the user confirmed).
    pub overwrite: bool,
}

/// What the last save did.
#[derive(Resource, Clone, Debug, Default, PartialEq)]
pub struct SaveOutcome {
    /// `Ok(path)` or why not.
    pub last: Option<Result<PathBuf, SaveError>>,
}

/// The running scene as a spec: walls as painted cells at the running resolution, obstacles and
/// bodies where they are, and with `snapshot` every particle, the pressure the next solve starts
/// from and the clock.
pub fn current_spec(world: &mut World, snapshot: bool) -> Option<SceneSpec> {
    let loaded = world.get_resource::<LoadedScene>()?.clone();
    let origin = loaded.layout.origin;
    let grid = &world.get_resource::<FluidGrid>()?.0;
    let walls = &grid.walls;
    let cells = (0..walls.ny)
        .flat_map(|j| (0..walls.nx).map(move |i| (i, j)))
        .filter(|&(i, j)| walls.cells[i + j * walls.nx])
        .map(|(i, j)| (i as u32, j as u32))
        .collect();
    let pressure = grid.grid.pressure.clone();
    let flow = grid.splat.flow();
    let bodies = world
        .query::<&ObstacleBody>()
        .iter(world)
        .map(|b| BodySpec {
            centre: b.0.position - origin,
            radius: b.0.radius,
            kind: b.0.kind,
            velocity: b.0.velocity,
        })
        .collect();
    let slosh = world.resource::<SloshSettings>().clone();
    let fluid = world.resource::<super::FluidSettings>();
    let (gravity, sub_cell_surface) = (fluid.gravity, fluid.sub_cell_surface);
    let transfer = if fluid.apic {
        Transfer::Apic
    } else {
        Transfer::Flip
    };
    let mut spec = SceneSpec {
        resolution: loaded.resolution,
        walls: Vec::new(),
        painted: PaintedCells {
            resolution: loaded.resolution,
            cells,
        },
        bodies,
        gravity,
        sub_cell_surface,
        cut_solid_faces: fluid.cut_solid_faces,
        transfer,
        advection: if fluid.midpoint_advection {
            Advection::Midpoint
        } else {
            Advection::Euler
        },
        separation_distance: fluid.separation_distance,
        slosh: slosh.enabled.then_some(Slosh {
            mode: if slosh.switch {
                SloshMode::Switch
            } else {
                SloshMode::Smooth
            },
            period: slosh.period,
            tilt_degrees: slosh.tilt_degrees,
        }),
        snapshot: None,
        ..loaded.spec
    };
    if snapshot {
        let clock = *world.resource::<SimClock>();
        let mut q =
            world.query_filtered::<(&Position, &Velocity, &AffineVelocity), With<Particle>>();
        let (mut positions, mut velocities, mut affine) = (Vec::new(), Vec::new(), Vec::new());
        for (p, v, a) in q.iter(world) {
            positions.push(p.0);
            velocities.push(v.0);
            affine.push(a.0);
        }
        spec.snapshot = Some(ParticleSnapshot {
            resolution: loaded.resolution,
            time: clock.time,
            steps: clock.steps,
            positions,
            velocities,
            affine,
            pressure,
            flow,
        });
    }
    Some(spec)
}

/// Writes the scene for each [`SaveRequest`]; never over a file unless asked, never half a file.
fn save_requested(world: &mut World) {
    let requests: Vec<SaveRequest> = world
        .resource_mut::<Messages<SaveRequest>>()
        .drain()
        .collect();
    for request in requests {
        let outcome = match current_spec(world, request.snapshot) {
            None => Err(SaveError::Io(
                request.path.clone(),
                "no scene is running".into(),
            )),
            Some(spec) => {
                let what = if request.snapshot {
                    "scene with every particle (a snapshot)"
                } else {
                    "scene"
                };
                let comment = format!(
                    "A flipbox {what}, saved at t = {:.2} s. Open it with `flipbox --scene-file`.",
                    world.resource::<SimClock>().time
                );
                crate::scene_file::write(&spec, &comment)
                    .map_err(|e| SaveError::Io(request.path.clone(), e))
                    .and_then(|text| write_file(&request.path, &text, request.overwrite))
                    .map(|()| request.path.clone())
            }
        };
        let message = match &outcome {
            Ok(path) => format!("saved {}", path.display()),
            Err(e) => e.to_string(),
        };
        world.resource_mut::<FluidMessages>().push(message);
        world.resource_mut::<SaveOutcome>().last = Some(outcome);
    }
}
