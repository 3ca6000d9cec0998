//! Built scenes: the grid size, the particles and the bodies a [`SceneSpec`](super::scene_spec)
//! lays out, and the names of the built-in scene files.
//!
//! Every scene takes a resolution, the number of cells across the tank height; the cell size
//! follows, and the particle radius is `0.3·h` with hexagonal packing (spacing `2r`, rows `√3·r`
//! apart, every other row offset by `r`), as in Müller's Ten Minute Physics #18.
//!
//! The built-in scenes are files, `assets/scenes/<name>.ron`:
//! - `tank`: Müller's demo, so the two can be timed side by side: 3 m × 5.377 m, a water block of
//!   0.6 × 0.8 of the tank, an obstacle of radius 0.15 m at (3, 2). Resolution 100 gives 180×101
//!   cells and 25,752 particles.
//! - `dam_break`: a 1 m square column at the left wall of a 6 m × 2 m tank (Martin & Moyce 1952).
//! - `still`: a 2 m × 1 m tank filled to 0.5 m, at rest.
//! - `slosh`: a 1 m × 1 m tank filled to 0.5 m whose gravity tilts left and right.
//! - `float`: the still tank with a disk of half the density of water dropped into it.

use super::params::{ParamError, check_range};
use super::{FluidParams, Obstacle, Walls};
use glam::{Mat2, Vec2};
use std::f32::consts::PI;
use std::fmt;
use std::str::FromStr;

/// Smallest accepted resolution (cells across the tank height).
pub const MIN_RESOLUTION: u32 = 8;
/// Largest accepted resolution: 800 gives the tank about 1.7 million particles.
pub const MAX_RESOLUTION: u32 = 800;
/// Particle radius as a fraction of the cell size.
pub const RADIUS_PER_CELL: f32 = 0.3;

/// The built-in scenes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum SceneKind {
    /// Müller's #18 demo tank with one obstacle.
    #[default]
    Tank,
    /// Martin & Moyce's dam break.
    DamBreak,
    /// Water at rest.
    Still,
    /// A tank whose gravity tilts.
    Slosh,
    /// A disk floating in still water.
    Float,
}

impl SceneKind {
    /// All scenes, in the order of the sandbox's number keys.
    pub const ALL: [SceneKind; 5] = [
        SceneKind::Tank,
        SceneKind::DamBreak,
        SceneKind::Still,
        SceneKind::Slosh,
        SceneKind::Float,
    ];

    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            SceneKind::Tank => "tank",
            SceneKind::DamBreak => "dam_break",
            SceneKind::Still => "still",
            SceneKind::Slosh => "slosh",
            SceneKind::Float => "float",
        }
    }

    /// The scene's file name (`assets/scenes/` holds it).
    pub fn file_name(self) -> String {
        format!("{}.ron", self.name())
    }
}

impl fmt::Display for SceneKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for SceneKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        SceneKind::ALL
            .into_iter()
            .find(|k| k.name() == s || k.name().replace('_', "-") == s)
            .ok_or_else(|| {
                format!(
                    "unknown scene '{s}' (expected one of: tank, dam_break, still, slosh, float)"
                )
            })
    }
}

/// How the sloshing gravity tilts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum SloshMode {
    /// Sinusoidal tilt.
    #[default]
    Smooth,
    /// Square wave: flips abruptly each half period (the seed thesis's mode).
    Switch,
}

/// Gravity that tilts left and right.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Slosh {
    /// Smooth or switching. Default: smooth.
    pub mode: SloshMode,
    /// Full left-right-left period, s. Default: `2.0`.
    pub period: f32,
    /// Largest tilt from vertical, degrees. Default: `10.0`.
    pub tilt_degrees: f32,
}

impl Default for Slosh {
    fn default() -> Self {
        Self {
            mode: SloshMode::Smooth,
            period: 2.0,
            tilt_degrees: 10.0,
        }
    }
}

impl Slosh {
    /// Rejects periods outside [0.05, 1000] s and tilts outside [0, 89]°.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_range("slosh_period", self.period, 0.05, 1000.0)?;
        check_range("slosh_tilt", self.tilt_degrees, 0.0, 89.0)
    }

    /// Tilt angle at time `t`, radians (positive tilts gravity to the right).
    pub fn angle(&self, t: f64) -> f32 {
        let phase = (2.0 * std::f64::consts::PI * t / self.period as f64).sin() as f32;
        let shape = match self.mode {
            SloshMode::Smooth => phase,
            SloshMode::Switch => {
                if phase >= 0.0 {
                    1.0
                } else {
                    -1.0
                }
            }
        };
        self.tilt_degrees.to_radians() * shape
    }

    /// `base` gravity rotated by the tilt at time `t`.
    pub fn gravity(&self, base: Vec2, t: f64) -> Vec2 {
        Vec2::from_angle(self.angle(t)).rotate(base)
    }
}

/// Period of the first sloshing mode of a tank of `width` filled to `depth` from linear wave
/// theory: `ω² = g·k·tanh(k·depth)` with `k = π / width`.
pub fn resonant_period(width: f32, depth: f32, gravity: f32) -> f32 {
    let k = PI / width;
    let omega = (gravity * k * (k * depth).tanh()).sqrt();
    2.0 * PI / omega
}

/// Largest start-position jitter of an ensemble member, fraction of the particle radius.
pub const JITTER: f32 = 0.25;

/// Moves every position by up to [`JITTER`] of `particle_radius` in x and y, drawn from `seed`
/// (x then y, position by position): one member of an ensemble of runs that differ only in how
/// the water's continuum was sampled.
pub fn jitter<'a>(
    positions: impl IntoIterator<Item = &'a mut Vec2>,
    particle_radius: f32,
    seed: u64,
) {
    use rand::{RngExt, SeedableRng, rngs::StdRng};
    let mut rng = StdRng::seed_from_u64(seed);
    let amp = JITTER * particle_radius;
    for p in positions {
        *p += Vec2::new(rng.random_range(-amp..amp), rng.random_range(-amp..amp));
    }
}

/// A built scene: grid dimensions, particles, walls, bodies and the parameters to run it with.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The scene's name.
    pub name: String,
    /// Cells across the tank height.
    pub resolution: u32,
    /// Grid cells across and up, including the solid border.
    pub cells: (usize, usize),
    /// Cell size, m.
    pub cell_size: f32,
    /// Particle radius, m.
    pub particle_radius: f32,
    /// Initial particle positions.
    pub positions: Vec<Vec2>,
    /// Initial particle velocities (zero unless resumed from a snapshot).
    pub velocities: Vec<Vec2>,
    /// Initial APIC matrices.
    pub affine: Vec<Mat2>,
    /// Pressure the first solve starts from (empty: zero).
    pub pressure: Vec<f32>,
    /// Grid velocity the first sub-step's midpoint moves read (empty: none).
    pub flow: super::advection::Flow,
    /// Simulated time at the start, s (non-zero when resumed).
    pub time: f64,
    /// Steps taken at the start.
    pub steps: u64,
    /// Obstacles and bodies.
    pub obstacles: Vec<Obstacle>,
    /// The user's walls.
    pub walls: Walls,
    /// Solver parameters (gravity from the scene).
    pub params: FluidParams,
    /// Time step, s.
    pub dt: f32,
    /// Gravity tilt, if this scene sloshes.
    pub slosh: Option<Slosh>,
}

/// How far, m, a centre of [`hex_block`] may lie beyond `r` inside its box: rounding, not room.
const HEX_FIT: f32 = 1e-6;

/// Hexagonally packed particles filling `[min, max]` (centres at least `r` inside).
///
/// A box whose width is a whole number of diameters (the 1 m slosh tank at res 150, or any
/// resolution divisible by 3) holds a particle at both ends of every even row. The counts are taken with
/// the same `HEX_FIT` of slack as the test that keeps each centre inside, so that rounding the
/// quotient down (0.996 m over 4 mm came out at 248.99998 in f32) does not drop the last column: that
/// left a gap of a diameter along the right wall, into which the water kept settling, and the
/// resting slosh tank moved at 1.2 mm/s RMS, 4 mm/s beside that wall.
pub fn hex_block(min: Vec2, max: Vec2, r: f32) -> Vec<Vec2> {
    let (dx, dy) = (2.0 * r, 3f32.sqrt() * r);
    let count =
        |span: f32, step: f32| ((span - 2.0 * r + HEX_FIT) / step).floor().max(-1.0) as i64 + 1;
    let nx = count(max.x - min.x, dx);
    let ny = count(max.y - min.y, dy);
    let mut out = Vec::with_capacity((nx.max(0) * ny.max(0)) as usize);
    for j in 0..ny {
        for i in 0..nx {
            let x = min.x + r + dx * i as f32 + if j % 2 == 1 { r } else { 0.0 };
            if x <= max.x - r + HEX_FIT {
                out.push(Vec2::new(x, min.y + r + dy * j as f32));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_box_a_whole_number_of_diameters_wide_is_packed_to_both_walls() {
        // The 1 m slosh tank at res 150: r = 2 mm, 250 diameters across. Rounding the count
        // down dropped the last column of every even row, a diameter-wide gap along the right
        // wall only.
        let h = 1.0 / 150.0;
        let r = RADIUS_PER_CELL * h;
        let (min, max) = (Vec2::splat(h), Vec2::new(1.0, 0.5) + h);
        let block = hex_block(min, max, r);
        let bottom: Vec<f32> = block
            .iter()
            .filter(|p| p.y < min.y + 1.5 * r)
            .map(|p| p.x)
            .collect();
        assert_eq!(bottom.len(), 250);
        let left = bottom.iter().copied().fold(f32::MAX, f32::min) - min.x;
        let right = max.x - bottom.iter().copied().fold(f32::MIN, f32::max);
        assert!(
            (left - r).abs() < 1e-5 && (right - r).abs() < 1e-5,
            "gaps {left} / {right}"
        );
        // Half a diameter narrower, the last column no longer fits.
        let narrower = hex_block(min, max - Vec2::new(r, 0.0), r);
        assert_eq!(
            narrower.iter().filter(|p| p.y < min.y + 1.5 * r).count(),
            249
        );
    }

    #[test]
    fn hex_block_packs_at_rest_spacing_inside_its_box() {
        let r = 0.01;
        let block = hex_block(Vec2::ZERO, Vec2::new(1.0, 0.5), r);
        assert!(
            block
                .iter()
                .all(|p| p.x >= r - 1e-6 && p.x <= 1.0 - r + 1e-6)
        );
        assert!(
            block
                .iter()
                .all(|p| p.y >= r - 1e-6 && p.y <= 0.5 - r + 1e-6)
        );
        // One particle per 2√3·r² of area, less the rim lost to the box edges.
        let packed = 0.5 / (2.0 * 3f32.sqrt() * r * r);
        let n = block.len() as f32;
        assert!(n < packed && n > 0.93 * packed, "{n} vs {packed}");
    }

    #[test]
    fn unknown_scene_names_are_refused_and_dashes_accepted() {
        assert!(
            "pool"
                .parse::<SceneKind>()
                .unwrap_err()
                .contains("unknown scene")
        );
        assert_eq!("dam-break".parse::<SceneKind>(), Ok(SceneKind::DamBreak));
        assert_eq!(SceneKind::Float.file_name(), "float.ron");
        let bad = Slosh {
            period: -1.0,
            ..Default::default()
        };
        assert!(bad.validate().is_err());
    }

    #[test]
    fn switch_slosh_flips_and_smooth_slosh_sweeps() {
        let s = Slosh {
            mode: SloshMode::Switch,
            period: 2.0,
            tilt_degrees: 10.0,
        };
        let g = Vec2::new(0.0, -9.81);
        assert!(s.gravity(g, 0.5).x < 0.0 || s.gravity(g, 0.5).x > 0.0);
        assert_eq!(s.angle(0.5), -s.angle(1.5));
        let smooth = Slosh::default();
        assert!(smooth.angle(0.0).abs() < 1e-6);
        assert!((smooth.angle(0.5) - 10f32.to_radians()).abs() < 1e-5);
        assert!((smooth.gravity(g, 0.5).length() - 9.81).abs() < 1e-4);
    }

    #[test]
    fn resonant_period_of_a_shallow_tank_approaches_the_long_wave_limit() {
        // Shallow water: T ≈ 2L/√(g·h).
        let t = resonant_period(10.0, 0.1, 9.81);
        assert!((t / (20.0 / (9.81f32 * 0.1).sqrt()) - 1.0).abs() < 0.01);
        // The slosh tank: 1 m wide, 0.5 m deep.
        assert!((resonant_period(1.0, 0.5, 9.81) - 1.1818).abs() < 1e-3);
    }
}
