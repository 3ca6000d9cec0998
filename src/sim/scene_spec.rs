//! What a scene is made of, as plain data, and how it becomes a running set-up.
//!
//! A [`SceneSpec`] is what a scene file says (`assets/scenes/*.ron`, read outside the core by
//! `crate::scene_file`): the tank, the resolution, boxes of water, walls (boxes and painted
//! cells), circular bodies, gravity and sloshing, and optionally a snapshot of every particle.
//! [`SceneSpec::build`] checks every value and lays the particles out; nothing reaches the
//! solver unchecked, and every complaint names the key at fault.
//!
//! Two tank layouts exist because two conventions are in use. [`TankLayout::Open`] is the
//! physicist's: `size` is the inside of the tank, the one-cell walls lie outside it, and
//! positions are measured from the inside's lower-left corner, so a 1 m column is 1 m at any
//! resolution. [`TankLayout::Muller`] reproduces Ten Minute Physics #18: `size` is the whole
//! domain, walls included, the grid has `⌊size/h⌋ + 1` cells, and positions are measured from
//! the domain's outer corner.

use super::advection::Flow;
use super::scene::{MAX_RESOLUTION, MIN_RESOLUTION, RADIUS_PER_CELL, Scene, Slosh, hex_block};
use super::{Advection, BodyKind, FluidParams, Obstacle, Transfer, Walls};
use glam::{Mat2, Vec2};
use std::fmt;

mod build;
pub use build::muller_block;

/// Most cells a scene's grid may have.
pub const MAX_CELLS: usize = 4_000_000;
/// Most particles a scene may start with.
pub const MAX_SCENE_PARTICLES: usize = 4_000_000;

/// How `size` and positions relate to the grid (module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum TankLayout {
    /// `size` is the inside of the tank; positions from its inner corner.
    #[default]
    Open,
    /// Müller's: `size` includes the walls; positions from the outer corner.
    Muller,
}

/// How a water box is filled.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Packing {
    /// Hexagonal packing, every centre at least one radius inside the box and the tank.
    #[default]
    Hex,
    /// Müller #18's block, for the `tank` scene: one cell and one radius in from the box's
    /// corner, `⌊(w − 2h − 2r)/2r⌋` columns by `⌊(height − 2h − 2r)/(√3·r)⌋` rows, column by
    /// column, odd rows shifted by `r`.
    Muller,
}

/// A box of water.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WaterBox {
    /// Lower-left corner, m.
    pub min: Vec2,
    /// Upper-right corner, m.
    pub max: Vec2,
    /// How it is filled.
    pub packing: Packing,
}

/// Cells painted solid, at the resolution they were painted at (other resolutions resample
/// them by cell centre).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct PaintedCells {
    /// Resolution of the grid the cells index.
    pub resolution: u32,
    /// `(i, j)` grid cells (the border ring is cell 0).
    pub cells: Vec<(u32, u32)>,
}

/// A circular body.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodySpec {
    /// Centre, m.
    pub centre: Vec2,
    /// Radius, m.
    pub radius: f32,
    /// Fixed, dragged by hand, or free with a density.
    pub kind: BodyKind,
    /// Velocity at the start, m/s.
    pub velocity: Vec2,
}

/// Every particle of a saved session, to resume it exactly.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct ParticleSnapshot {
    /// Resolution it was saved at (it only resumes at that one).
    pub resolution: u32,
    /// Simulated time, s.
    pub time: f64,
    /// Steps taken.
    pub steps: u64,
    /// Positions, m, in the saved order.
    pub positions: Vec<Vec2>,
    /// Velocities, m/s.
    pub velocities: Vec<Vec2>,
    /// APIC matrices (empty when they were all zero).
    pub affine: Vec<Mat2>,
    /// The pressure the next solve starts from, one value per cell (empty: zero).
    pub pressure: Vec<f32>,
    /// The grid velocity the next sub-step's midpoint moves read (empty: none, so the first
    /// sub-step moves by Euler).
    pub flow: Flow,
}

/// A scene as data.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneSpec {
    /// Name shown in the panel and logs.
    pub name: String,
    /// Tank width and height, m (see [`TankLayout`]).
    pub size: Vec2,
    /// How `size` and positions relate to the grid.
    pub layout: TankLayout,
    /// Cells across the tank height unless told otherwise.
    pub resolution: u32,
    /// Boxes of water.
    pub water: Vec<WaterBox>,
    /// Boxes of wall: every cell whose centre lies inside is solid.
    pub walls: Vec<(Vec2, Vec2)>,
    /// Cells painted solid.
    pub painted: PaintedCells,
    /// Circular bodies.
    pub bodies: Vec<BodySpec>,
    /// Gravity, m/s² downwards.
    pub gravity: f32,
    /// Tilting gravity, if the scene sloshes.
    pub slosh: Option<Slosh>,
    /// Free surface inside its cell (ghost fluid) rather than at the air cell's centre.
    pub sub_cell_surface: bool,
    /// Obstacles cut the grid's faces rather than being voxelised
    /// ([`FluidParams::cut_solid_faces`]).
    pub cut_solid_faces: bool,
    /// Grid-to-particle transfer the scene is meant to run with.
    pub transfer: Transfer,
    /// How the scene's particles move over a sub-step.
    pub advection: Advection,
    /// [`FluidParams::separation_distance`] the scene is meant to run with.
    pub separation_distance: f32,
    /// Saved particles; when present they replace the water boxes.
    pub snapshot: Option<ParticleSnapshot>,
}

/// A value in a scene that cannot be used: which key, and why.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneError {
    /// The key, as in the file (`water[1].max`).
    pub key: String,
    /// What is wrong with it.
    pub reason: String,
}

impl fmt::Display for SceneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.key, self.reason)
    }
}

impl std::error::Error for SceneError {}

fn fail<T>(key: impl Into<String>, reason: impl Into<String>) -> Result<T, SceneError> {
    Err(SceneError {
        key: key.into(),
        reason: reason.into(),
    })
}

fn finite(key: &str, v: Vec2) -> Result<(), SceneError> {
    if v.is_finite() {
        Ok(())
    } else {
        fail(key, format!("({}, {}) is not a finite point", v.x, v.y))
    }
}

/// The grid a spec gives at a resolution: cells, cell size, and where positions start (world).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridLayout {
    /// Cells across and up, border included.
    pub cells: (usize, usize),
    /// Cell size, m.
    pub cell_size: f32,
    /// World position of the spec's origin, m.
    pub origin: Vec2,
}

impl SceneSpec {
    /// An open tank of interior `size` with one box of water from its lower-left corner to
    /// `water`, at rest under standard gravity.
    pub fn open_tank(name: &str, size: Vec2, resolution: u32, water: Vec2) -> Self {
        Self {
            name: name.to_string(),
            size,
            layout: TankLayout::Open,
            resolution,
            water: vec![WaterBox {
                min: Vec2::ZERO,
                max: water,
                packing: Packing::Hex,
            }],
            walls: Vec::new(),
            painted: PaintedCells::default(),
            bodies: Vec::new(),
            gravity: super::params::STANDARD_GRAVITY,
            slosh: None,
            sub_cell_surface: false,
            cut_solid_faces: false,
            transfer: Transfer::Flip,
            advection: Advection::Euler,
            separation_distance: 1.0,
            snapshot: None,
        }
    }

    /// The grid at `resolution` (unchecked: [`Self::build`] checks).
    pub fn grid_at(&self, resolution: u32) -> GridLayout {
        let h = self.size.y / resolution as f32;
        match self.layout {
            TankLayout::Open => GridLayout {
                cells: (
                    (self.size.x / h).round() as usize + 2,
                    resolution as usize + 2,
                ),
                cell_size: h,
                origin: Vec2::splat(h),
            },
            TankLayout::Muller => GridLayout {
                cells: (
                    (self.size.x / h).floor() as usize + 1,
                    (self.size.y / h).floor() as usize + 1,
                ),
                cell_size: h,
                origin: Vec2::ZERO,
            },
        }
    }
}

#[cfg(test)]
mod tests;
