//! The scene file format: RON, one struct per file, every key documented in the README.
//!
//! These types are the file's schema and nothing else; [`parse`] turns a file into the core's
//! [`SceneSpec`] and [`write()`] turns one back. Unknown keys are refused (a typo must not be
//! silently ignored), optional keys have the defaults the README gives, and every value with a
//! range of its own is checked while it is read, so the error carries its line and column.
//! Checks that need two keys at once (a box's corners, a body inside the tank) are made by
//! [`SceneSpec::build`], whose errors name the key.

use crate::sim::advection::Flow;
use crate::sim::scene::{MAX_RESOLUTION, MIN_RESOLUTION};
use crate::sim::scene_spec::{
    BodySpec, Packing, PaintedCells, ParticleSnapshot, TankLayout, WaterBox,
};
use crate::sim::{
    Advection as SimAdvection, BodyKind, SceneSpec, Slosh, SloshMode, Transfer as SimTransfer,
};
use glam::{Mat2, Vec2};
use serde::{Deserialize, Deserializer, Serialize, de::Error as _};
use std::fmt;

mod convert;
pub use convert::{parse, write};

/// A point or vector, `(x, y)`, m or m/s.
type Pair = (f32, f32);

/// Defines a deserializer that refuses a number outside `[lo, hi]` (and NaN), naming the unit.
macro_rules! ranged {
    ($name:ident, $ty:ty, $lo:expr, $hi:expr, $unit:expr) => {
        fn $name<'de, D: Deserializer<'de>>(d: D) -> Result<$ty, D::Error> {
            let v = <$ty>::deserialize(d)?;
            #[allow(clippy::manual_range_contains, trivial_numeric_casts)]
            if !((v as f64) >= $lo as f64 && (v as f64) <= $hi as f64) {
                return Err(D::Error::custom(format!(
                    "{v} is out of range: expected {} to {} {}",
                    $lo, $hi, $unit
                )));
            }
            Ok(v)
        }
    };
}

ranged!(size_m, f32, 0.05, 100.0, "m");
ranged!(resolution, u32, MIN_RESOLUTION, MAX_RESOLUTION, "cells");
ranged!(gravity, f32, 0.0, 100.0, "m/s²");
ranged!(radius, f32, 1e-4, 50.0, "m");
ranged!(density, f32, 1.0, 100_000.0, "kg/m³");
ranged!(period, f32, 0.05, 1000.0, "s");
ranged!(tilt, f32, 0.0, 89.0, "degrees");
ranged!(
    separation_distance,
    f32,
    crate::sim::params::MIN_SEPARATION_DISTANCE,
    crate::sim::params::MAX_SEPARATION_DISTANCE,
    "particle diameters"
);

/// A pair of finite numbers.
fn point<'de, D: Deserializer<'de>>(d: D) -> Result<Pair, D::Error> {
    let p = Pair::deserialize(d)?;
    if !(p.0.is_finite() && p.1.is_finite()) {
        return Err(D::Error::custom(format!(
            "({}, {}) is not a pair of finite numbers",
            p.0, p.1
        )));
    }
    Ok(p)
}

fn size<'de, D: Deserializer<'de>>(d: D) -> Result<Pair, D::Error> {
    #[derive(Deserialize)]
    struct Size(
        #[serde(deserialize_with = "size_m")] f32,
        #[serde(deserialize_with = "size_m")] f32,
    );
    let Size(w, h) = Size::deserialize(d)?;
    Ok((w, h))
}

fn default_gravity() -> f32 {
    crate::sim::params::STANDARD_GRAVITY
}

fn default_separation_distance() -> f32 {
    1.0
}

fn is_one(v: &f32) -> bool {
    *v == 1.0
}

fn is_zero(p: &Pair) -> bool {
    *p == (0.0, 0.0)
}

/// A whole scene file.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// Shown in the panel and the log.
    pub name: String,
    /// Tank width and height, m, each in [0.05, 100].
    #[serde(deserialize_with = "size")]
    pub size: Pair,
    /// `Open` (default: `size` is the inside, positions from its inner corner) or `Muller`.
    #[serde(default)]
    pub layout: Layout,
    /// Cells across the tank height, 8 to 800.
    #[serde(deserialize_with = "resolution")]
    pub resolution: u32,
    /// Boxes of water.
    #[serde(default)]
    pub water: Vec<Water>,
    /// Boxes of wall.
    #[serde(default)]
    pub walls: Vec<WallBox>,
    /// Cells painted solid.
    #[serde(default, skip_serializing_if = "Painted::is_empty")]
    pub painted: Painted,
    /// Circular bodies.
    #[serde(default)]
    pub bodies: Vec<Body>,
    /// Gravity, m/s² downwards, 0 to 100 (default 9.81).
    #[serde(default = "default_gravity", deserialize_with = "gravity")]
    pub gravity: f32,
    /// Tilting gravity (default `None`).
    #[serde(default)]
    pub slosh: Option<SloshFile>,
    /// Where the pressure solve puts the free surface: `Cell` (default) or `SubCell`.
    #[serde(default)]
    pub surface: Surface,
    /// How obstacles meet the pressure solve: `Voxel` (default: a cell is solid when its
    /// centre is inside) or `Cut` (each face weighted by its share outside the obstacle; see
    /// [`FluidParams::cut_solid_faces`](crate::sim::FluidParams::cut_solid_faces)).
    #[serde(default, skip_serializing_if = "SolidFaces::is_voxel")]
    pub solid_faces: SolidFaces,
    /// Grid-to-particle transfer: `Flip` (the PIC/FLIP blend, default) or `Apic`.
    #[serde(default)]
    pub transfer: Transfer,
    /// How particles move over a sub-step: `Euler` (default) or `Midpoint` (through the grid
    /// velocity; see [`crate::sim::advection`]).
    #[serde(default)]
    pub advection: Advection,
    /// Distance, in particle diameters from 0.5 to 1, below which particle separation pushes a
    /// pair apart (default 1, Müller #18's; see
    /// [`FluidParams::separation_distance`](crate::sim::FluidParams::separation_distance)).
    #[serde(
        default = "default_separation_distance",
        deserialize_with = "separation_distance",
        skip_serializing_if = "is_one"
    )]
    pub separation_distance: f32,
    /// Every particle of a saved session (default `None`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub snapshot: Option<Snapshot>,
}

/// See [`TankLayout`].
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Default)]
pub enum Layout {
    /// `size` is the inside of the tank.
    #[default]
    Open,
    /// Müller's: `size` includes the walls.
    Muller,
}

/// Where the pressure solve puts the free surface.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Default)]
pub enum Surface {
    /// At the first air cell's centre.
    #[default]
    Cell,
    /// Inside its cell, where the density falls to half (ghost fluid).
    SubCell,
}

/// How obstacles meet the pressure solve.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Default)]
pub enum SolidFaces {
    /// A cell is solid when its centre is inside an obstacle.
    #[default]
    Voxel,
    /// Obstacles cut the faces they cross (fractional face weights).
    Cut,
}

impl SolidFaces {
    /// Whether this is the default, which a saved file leaves out.
    fn is_voxel(&self) -> bool {
        *self == SolidFaces::Voxel
    }
}

/// How particles move, see [`SimAdvection`].
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Default)]
pub enum Advection {
    /// Forward Euler with each particle's own velocity.
    #[default]
    Euler,
    /// The midpoint rule through the grid velocity.
    Midpoint,
}

/// Grid-to-particle transfer, see [`SimTransfer`].
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Default)]
pub enum Transfer {
    /// The PIC/FLIP blend.
    #[default]
    Flip,
    /// Affine PIC (Jiang et al. 2015).
    Apic,
}

/// See [`Packing`].
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Default)]
pub enum Fill {
    /// Hexagonal packing inside the box.
    #[default]
    Hex,
    /// Müller #18's block.
    Muller,
}

/// A box of water.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Water {
    /// Lower-left corner, m.
    #[serde(deserialize_with = "point")]
    pub min: Pair,
    /// Upper-right corner, m.
    #[serde(deserialize_with = "point")]
    pub max: Pair,
    /// `Hex` (default) or `Muller`.
    #[serde(default)]
    pub packing: Fill,
}

/// A box of wall.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct WallBox {
    /// Lower-left corner, m.
    #[serde(deserialize_with = "point")]
    pub min: Pair,
    /// Upper-right corner, m.
    #[serde(deserialize_with = "point")]
    pub max: Pair,
}

/// Painted cells.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct Painted {
    /// The resolution the cell indices are at.
    #[serde(deserialize_with = "resolution")]
    pub resolution: u32,
    /// `(i, j)` cells; the tank's border ring is cell 0.
    pub cells: Vec<(u32, u32)>,
}

impl Painted {
    fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }
}

/// How a body moves.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Default)]
pub enum Motion {
    /// Fixed.
    Static,
    /// Moved with the mouse.
    #[default]
    Draggable,
    /// Moved by the water.
    Free {
        /// kg/m³, 1 to 100000 (water is 1000).
        #[serde(deserialize_with = "density")]
        density: f32,
    },
}

/// A circular body.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Body {
    /// Centre, m.
    #[serde(deserialize_with = "point")]
    pub centre: Pair,
    /// Radius, m.
    #[serde(deserialize_with = "radius")]
    pub radius: f32,
    /// `Static`, `Draggable` (default) or `Free(density: …)`.
    #[serde(default)]
    pub kind: Motion,
    /// Velocity at the start, m/s (default `(0, 0)`).
    #[serde(default, deserialize_with = "point", skip_serializing_if = "is_zero")]
    pub velocity: Pair,
}

/// Tilting gravity.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SloshFile {
    /// `Smooth` (sinusoid) or `Switch` (square wave).
    pub mode: SloshShape,
    /// Full period, s, 0.05 to 1000.
    #[serde(deserialize_with = "period")]
    pub period: f32,
    /// Largest tilt, degrees, 0 to 89.
    #[serde(deserialize_with = "tilt")]
    pub tilt: f32,
}

/// See [`SloshMode`].
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
pub enum SloshShape {
    /// Sinusoid.
    Smooth,
    /// Square wave.
    Switch,
}

/// Saved particles.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Snapshot {
    /// Resolution they were saved at.
    #[serde(deserialize_with = "resolution")]
    pub resolution: u32,
    /// Simulated time, s.
    pub time: f64,
    /// Steps taken.
    pub steps: u64,
    /// Positions, m.
    pub positions: Vec<Pair>,
    /// Velocities, m/s.
    pub velocities: Vec<Pair>,
    /// APIC matrices, column-major (empty when all zero).
    #[serde(default)]
    pub affine: Vec<[f32; 4]>,
    /// Pressure per cell, the next solve's start (empty: zero).
    #[serde(default)]
    pub pressure: Vec<f32>,
    /// The grid velocity the next sub-step's midpoint moves read (absent: none).
    #[serde(default)]
    pub flow: Option<FlowFile>,
}

/// A snapshot's grid velocity ([`crate::sim::advection::Flow`]), one value per cell each.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FlowFile {
    /// Velocity on each cell's left face, m/s.
    pub u: Vec<f32>,
    /// Velocity on each cell's bottom face, m/s.
    pub v: Vec<f32>,
    /// Which of the two faces is known: bit 0 for `u`, bit 1 for `v`.
    pub known: Vec<u8>,
}

/// A file that could not be read: where, and what was expected.
#[derive(Clone, Debug, PartialEq)]
pub struct FileError {
    /// Line, from 1 (0 when the problem has no one place).
    pub line: usize,
    /// Column, from 1.
    pub column: usize,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for FileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line > 0 {
            write!(f, "{}:{}: {}", self.line, self.column, self.message)
        } else {
            f.write_str(&self.message)
        }
    }
}

impl std::error::Error for FileError {}
