//! Scenes as plain data, shared by the sandbox, the CLI and the tests.
//!
//! Every scene takes a resolution, the number of cells across the tank height; the cell size
//! follows, and the particle radius is `0.3·h` with hexagonal packing (spacing `2r`, rows `√3·r`
//! apart, every other row offset by `r`), as in Müller's Ten Minute Physics #18.
//!
//! - `tank`: Müller's demo, so the two can be timed side by side: 3 m × 5.377 m, a water block of
//!   0.6 × 0.8 of the tank, an obstacle of radius 0.15 m at (3, 2). Resolution 100 gives 180×101
//!   cells and 25,752 particles.
//! - `dam_break`: a 1 m square column at the left wall of a 6 m × 2 m tank (Martin & Moyce 1952).
//! - `still`: a 2 m × 1 m tank filled to 0.5 m, at rest.
//! - `slosh`: a 1 m × 1 m tank filled to 0.5 m whose gravity tilts left and right.

use super::params::{ParamError, check, check_range};
use super::{FluidParams, Obstacle};
use glam::Vec2;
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
}

impl SceneKind {
    /// All scenes, in the order of the sandbox's number keys.
    pub const ALL: [SceneKind; 4] = [
        SceneKind::Tank,
        SceneKind::DamBreak,
        SceneKind::Still,
        SceneKind::Slosh,
    ];

    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            SceneKind::Tank => "tank",
            SceneKind::DamBreak => "dam_break",
            SceneKind::Still => "still",
            SceneKind::Slosh => "slosh",
        }
    }

    /// The resolution a scene uses unless told otherwise.
    pub fn default_resolution(self) -> u32 {
        match self {
            SceneKind::Tank => 100,
            SceneKind::DamBreak => 64,
            SceneKind::Still => 50,
            SceneKind::Slosh => 50,
        }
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
                format!("unknown scene '{s}' (expected one of: tank, dam_break, still, slosh)")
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

/// What to build.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct SceneConfig {
    /// Which scene.
    pub kind: SceneKind,
    /// Cells across the tank height; `None` for the scene's default.
    pub resolution: Option<u32>,
    /// Sloshing settings (used by `slosh`; the sandbox can switch sloshing on in any scene).
    pub slosh: Slosh,
}

/// A built scene: grid dimensions, particles, obstacles and the parameters to run it with.
#[derive(Clone, Debug)]
pub struct Scene {
    /// Which scene this is.
    pub kind: SceneKind,
    /// Cells across the tank height.
    pub resolution: u32,
    /// Grid cells across and up, including the solid border.
    pub cells: (usize, usize),
    /// Cell size, m.
    pub cell_size: f32,
    /// Particle radius, m.
    pub particle_radius: f32,
    /// Initial particle positions (velocities start at zero).
    pub positions: Vec<Vec2>,
    /// Obstacles.
    pub obstacles: Vec<Obstacle>,
    /// Solver parameters.
    pub params: FluidParams,
    /// Time step, s.
    pub dt: f32,
    /// Gravity tilt, if this scene sloshes.
    pub slosh: Option<Slosh>,
}

/// Hexagonally packed particles filling `[min, max]` (centres at least `r` inside).
pub fn hex_block(min: Vec2, max: Vec2, r: f32) -> Vec<Vec2> {
    let (dx, dy) = (2.0 * r, 3f32.sqrt() * r);
    let nx = ((max.x - min.x - 2.0 * r) / dx).floor().max(-1.0) as i64 + 1;
    let ny = ((max.y - min.y - 2.0 * r) / dy).floor().max(-1.0) as i64 + 1;
    let mut out = Vec::with_capacity((nx.max(0) * ny.max(0)) as usize);
    for j in 0..ny {
        for i in 0..nx {
            let x = min.x + r + dx * i as f32 + if j % 2 == 1 { r } else { 0.0 };
            if x <= max.x - r + 1e-6 {
                out.push(Vec2::new(x, min.y + r + dy * j as f32));
            }
        }
    }
    out
}

impl SceneConfig {
    /// The scene, or a message naming what is out of range.
    pub fn build(&self) -> Result<Scene, ParamError> {
        let resolution = self.resolution.unwrap_or(self.kind.default_resolution());
        check(
            (MIN_RESOLUTION..=MAX_RESOLUTION).contains(&resolution),
            "resolution",
            || {
                format!(
                    "{resolution} must lie in [{MIN_RESOLUTION}, {MAX_RESOLUTION}] cells across the tank height"
                )
            },
        )?;
        self.slosh.validate()?;
        let res = resolution as f32;
        let params = FluidParams::default();
        let dt = 1.0 / 60.0;
        let scene = match self.kind {
            SceneKind::Tank => {
                // Müller #18 verbatim: the tank includes its wall cells, the block sits inside them.
                let (height, width) = (3.0f32, 5.377f32);
                let h = height / res;
                let r = RADIUS_PER_CELL * h;
                let cells = (
                    (width / h).floor() as usize + 1,
                    (height / h).floor() as usize + 1,
                );
                let (dx, dy) = (2.0 * r, 3f32.sqrt() * r);
                let num_x = ((0.6 * width - 2.0 * h - 2.0 * r) / dx).floor() as usize;
                let num_y = ((0.8 * height - 2.0 * h - 2.0 * r) / dy).floor() as usize;
                let mut positions = Vec::with_capacity(num_x * num_y);
                for i in 0..num_x {
                    for j in 0..num_y {
                        let offset = if j % 2 == 0 { 0.0 } else { r };
                        positions.push(Vec2::new(
                            h + r + dx * i as f32 + offset,
                            h + r + dy * j as f32,
                        ));
                    }
                }
                let obstacles = vec![Obstacle::at_rest(Vec2::new(3.0, 2.0), 0.15)];
                Scene {
                    kind: self.kind,
                    resolution,
                    cells,
                    cell_size: h,
                    particle_radius: r,
                    positions,
                    obstacles,
                    params,
                    dt,
                    slosh: None,
                }
            }
            SceneKind::DamBreak => open_tank(
                self.kind,
                resolution,
                Vec2::new(6.0, 2.0),
                Vec2::new(1.0, 1.0),
                params,
                dt,
                None,
            ),
            SceneKind::Still => open_tank(
                self.kind,
                resolution,
                Vec2::new(2.0, 1.0),
                Vec2::new(2.0, 0.5),
                params,
                dt,
                None,
            ),
            SceneKind::Slosh => open_tank(
                self.kind,
                resolution,
                Vec2::new(1.0, 1.0),
                Vec2::new(1.0, 0.5),
                params,
                dt,
                Some(self.slosh),
            ),
        };
        Ok(scene)
    }
}

/// A tank of interior `size` with a water block of `water` in its lower-left corner.
fn open_tank(
    kind: SceneKind,
    resolution: u32,
    size: Vec2,
    water: Vec2,
    params: FluidParams,
    dt: f32,
    slosh: Option<Slosh>,
) -> Scene {
    let h = size.y / resolution as f32;
    let r = RADIUS_PER_CELL * h;
    let cells = ((size.x / h).round() as usize + 2, resolution as usize + 2);
    let wall = Vec2::splat(h);
    let positions = hex_block(wall, wall + water, r);
    Scene {
        kind,
        resolution,
        cells,
        cell_size: h,
        particle_radius: r,
        positions,
        obstacles: Vec::new(),
        params,
        dt,
        slosh,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tank_matches_mullers_demo() {
        let scene = SceneConfig {
            kind: SceneKind::Tank,
            resolution: Some(100),
            ..Default::default()
        }
        .build()
        .unwrap();
        assert_eq!(scene.cells, (180, 101));
        assert_eq!(scene.positions.len(), 25_752);
        let big = SceneConfig {
            kind: SceneKind::Tank,
            resolution: Some(200),
            ..Default::default()
        }
        .build()
        .unwrap();
        assert!(
            (106_000..108_000).contains(&big.positions.len()),
            "{}",
            big.positions.len()
        );
    }

    #[test]
    fn dam_break_column_is_one_metre_square() {
        let scene = SceneConfig {
            kind: SceneKind::DamBreak,
            resolution: Some(50),
            ..Default::default()
        }
        .build()
        .unwrap();
        let h = scene.cell_size;
        let max = scene.positions.iter().fold(Vec2::ZERO, |m, &p| m.max(p));
        assert!((max.x + scene.particle_radius - h - 1.0).abs() < 2.0 * scene.particle_radius);
        assert!((max.y + scene.particle_radius - h - 1.0).abs() < 2.0 * scene.particle_radius);
        assert_eq!(scene.cells, (152, 52));
    }

    #[test]
    fn bad_resolution_and_slosh_are_rejected() {
        for res in [0, 3, 100_000] {
            let err = SceneConfig {
                resolution: Some(res),
                ..Default::default()
            }
            .build()
            .unwrap_err();
            assert_eq!(err.field, "resolution");
        }
        let slosh = Slosh {
            period: -1.0,
            ..Default::default()
        };
        assert!(
            SceneConfig {
                slosh,
                ..Default::default()
            }
            .build()
            .is_err()
        );
        assert!(
            "pool"
                .parse::<SceneKind>()
                .unwrap_err()
                .contains("unknown scene")
        );
        assert_eq!("dam-break".parse::<SceneKind>(), Ok(SceneKind::DamBreak));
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
