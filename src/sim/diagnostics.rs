//! What every step measures: the numbers the CSV, the panel and the tests read.
//!
//! Volume is judged from the particle density against the rest density (see
//! [`super::density::fluid_volume`]); the wall surface heights are read off the density grid at
//! half the rest density, which ignores lone spray particles (one particle alone in a cell
//! reaches only about a third of it). The dam-break front is measured in metres on the
//! particles ([`super::front`]).

use super::parallel::{Executor, Job};
use super::{MacGrid, density, front};
use glam::Vec2;
use std::time::Instant;

/// Milliseconds since `since`: how the stage times are taken.
pub fn elapsed_ms(since: Instant) -> f32 {
    since.elapsed().as_secs_f32() * 1000.0
}

/// Wall-clock time of each stage of one step, in milliseconds (summed over sub-steps).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageTimes {
    /// Gravity and advection.
    pub integrate: f32,
    /// Reordering particles into cell order.
    pub sort: f32,
    /// Particle separation.
    pub separate: f32,
    /// Obstacle and wall collisions, solid marking.
    pub collide: f32,
    /// Particle-to-grid transfer and cell typing.
    pub to_grid: f32,
    /// Density splat.
    pub density: f32,
    /// Pressure projection.
    pub project: f32,
    /// Grid-to-particle transfer.
    pub to_particles: f32,
    /// These diagnostics.
    pub diagnose: f32,
}

impl StageTimes {
    /// Names and values in step order.
    pub fn entries(&self) -> [(&'static str, f32); 9] {
        [
            ("integrate", self.integrate),
            ("sort", self.sort),
            ("separate", self.separate),
            ("collide", self.collide),
            ("to_grid", self.to_grid),
            ("density", self.density),
            ("project", self.project),
            ("to_particles", self.to_particles),
            ("diagnose", self.diagnose),
        ]
    }

    /// Sum of all stages.
    pub fn total(&self) -> f32 {
        self.entries().iter().map(|e| e.1).sum()
    }
}

/// One step's measurements. Lengths in metres, `x` from the left wall, heights from the floor.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepDiagnostics {
    /// Steps completed.
    pub step: u64,
    /// Simulated time, s.
    pub t: f64,
    /// Particle count.
    pub particles: usize,
    /// Kinetic energy per metre of depth, J/m (water at 1000 kg/m³).
    pub kinetic_energy: f32,
    /// RMS particle speed, m/s.
    pub rms_speed: f32,
    /// Largest particle speed, m/s.
    pub max_speed: f32,
    /// Fluid volume against the volume the particles fill at rest density; drops when the
    /// particles clump.
    pub volume_ratio: f32,
    /// Fluid cells.
    pub fluid_cells: usize,
    /// Largest divergence error after projection, 1/s.
    pub div_max: f32,
    /// RMS divergence error after projection, 1/s.
    pub div_rms: f32,
    /// Pressure-solver iterations (summed over sub-steps).
    pub solver_iterations: u32,
    /// Final relative residual of the last pressure solve.
    pub solver_residual: f32,
    /// Leaks found by the collision stage this step, summed over sub-steps, counted *before* the
    /// correction that hides them: centres past a wall face, held inside an obstacle, tunnelled
    /// through one, or left inside after correction (see [`super::boundary::LeakCount`]).
    /// Should be zero.
    pub leaks: usize,
    /// Of [`Self::leaks`], particles whose path crossed an obstacle.
    pub tunnelled: usize,
    /// Particles found with a NaN or infinite position or velocity this step (and removed).
    /// Should be zero.
    pub non_finite: usize,
    /// Dam-break front: right end of the water touching the floor, m ([`super::front`]).
    pub front_x: f32,
    /// Free-surface height next to the left wall, m.
    pub surface_left: f32,
    /// Free-surface height next to the right wall, m.
    pub surface_right: f32,
    /// Sub-steps taken.
    pub substeps: u32,
    /// Wall time of the whole step, ms.
    pub step_ms: f32,
    /// The first free body, if the scene has one ([`BodyReading`]).
    pub body: Option<BodyReading>,
    /// Per-stage times, ms.
    pub stages: StageTimes,
}

/// The CSV header, in the column order of [`StepDiagnostics::csv_row`].
pub const CSV_HEADER: &str = "step,t,particles,kinetic_energy,rms_speed,max_speed,volume_ratio,fluid_cells,div_max,div_rms,solver_iterations,solver_residual,leaks,tunnelled,non_finite,front_x,surface_left,surface_right,substeps,step_ms,body_x,body_y,body_radius,body_waterline";

impl StepDiagnostics {
    /// One CSV row matching [`CSV_HEADER`].
    pub fn csv_row(&self) -> String {
        let body = match self.body {
            Some(b) => format!(
                "{:.5},{:.5},{:.5},{:.5}",
                b.centre.x, b.centre.y, b.radius, b.waterline
            ),
            None => "nan,nan,nan,nan".to_string(),
        };
        format!(
            "{},{:.6},{},{:.6},{:.6},{:.6},{:.6},{},{:.6e},{:.6e},{},{:.6e},{},{},{},{:.5},{:.5},{:.5},{},{:.4},{body}",
            self.step,
            self.t,
            self.particles,
            self.kinetic_energy,
            self.rms_speed,
            self.max_speed,
            self.volume_ratio,
            self.fluid_cells,
            self.div_max,
            self.div_rms,
            self.solver_iterations,
            self.solver_residual,
            self.leaks,
            self.tunnelled,
            self.non_finite,
            self.front_x,
            self.surface_left,
            self.surface_right,
            self.substeps,
            self.step_ms
        )
    }

    /// Whether any particle was found non-finite this step, or a particle quantity is.
    pub fn has_nan(&self) -> bool {
        self.non_finite > 0
            || !(self.kinetic_energy.is_finite()
                && self.max_speed.is_finite()
                && self.volume_ratio.is_finite())
    }
}

/// Particle-side measurements: `(kinetic energy, rms speed, max speed)` for particles of `mass`.
pub fn particle_energy(velocities: &[Vec2], mass: f32) -> (f32, f32, f32) {
    // Four running sums, over every fourth particle each, so that the additions do not wait on
    // one another (one chain of f64 additions took 0.17 ms at res 200).
    let (mut sum2, mut max2) = ([0.0f64; 4], [0.0f32; 4]);
    let mut quads = velocities.chunks_exact(4);
    for q in &mut quads {
        for k in 0..4 {
            let s2 = q[k].length_squared();
            sum2[k] += s2 as f64;
            max2[k] = max2[k].max(s2);
        }
    }
    for (k, v) in quads.remainder().iter().enumerate() {
        let s2 = v.length_squared();
        sum2[k] += s2 as f64;
        max2[k] = max2[k].max(s2);
    }
    let sum2 = (sum2[0] + sum2[1]) + (sum2[2] + sum2[3]);
    let max2 = max2[0].max(max2[1]).max(max2[2].max(max2[3]));
    // A NaN anywhere must show, not vanish in `max`. A NaN or infinite component makes the sum
    // so, which spares the check for finite sums.
    if !sum2.is_finite() && velocities.iter().any(|v| !v.is_finite()) {
        return (f32::NAN, f32::NAN, f32::NAN);
    }
    let n = velocities.len().max(1) as f64;
    (
        (0.5 * mass as f64 * sum2) as f32,
        (sum2 / n).sqrt() as f32,
        max2.sqrt(),
    )
}

/// Fraction of rest density in cell `c`.
#[inline]
fn fill(grid: &MacGrid, c: usize) -> f32 {
    grid.density[c] / grid.rest_density
}

/// The half-rest-density crossing between two cell centres `a` (dense) and `b`, as a fraction of
/// a cell past `a`.
#[inline]
fn crossing(fa: f32, fb: f32) -> f32 {
    if fa <= fb {
        0.5
    } else {
        ((fa - 0.5) / (fa - fb)).clamp(0.0, 1.0)
    }
}

/// Where the first free body is, and the water beside it; heights above the floor and
/// positions from the tank's inner wall, like the surface heights.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BodyReading {
    /// Centre, m.
    pub centre: glam::Vec2,
    /// Radius, m.
    pub radius: f32,
    /// The free surface beside the body: the mean of the surface heights two radii to its
    /// left and right (where there is water), m.
    pub waterline: f32,
}

/// Reads `body` against the water of `grid`.
pub fn read_body(grid: &MacGrid, body: &super::Obstacle) -> BodyReading {
    let origin = grid.interior_min();
    let h = grid.cell_size;
    let column = |x: f32| ((x / h) as usize).clamp(2, grid.nx - 3);
    let heights: Vec<f32> = [-2.0, 2.0]
        .iter()
        .map(|s| surface_height(grid, column(body.position.x + s * body.radius)))
        .filter(|&y| y > 0.0)
        .collect();
    BodyReading {
        centre: body.position - origin,
        radius: body.radius,
        waterline: if heights.is_empty() {
            0.0
        } else {
            heights.iter().sum::<f32>() / heights.len() as f32
        },
    }
}

/// Free-surface height above the floor in column `i`: the half-rest-density level, scanning up
/// from the floor through dense cells. Reads the column 2½ cells from the wall, the nearest whose
/// density the wall does not thin.
///
/// The scan steps over a single sparse cell with dense water above it: a one-cell gap in the
/// particles inside the water, not the surface. Stopping there read the slosh tank's right
/// surface 0.05–0.35 m low for one step in a few hundred at res 200, which the amplitude kept
/// (a peak-to-peak) took as a wave four times the height.
pub fn surface_height(grid: &MacGrid, i: usize) -> f32 {
    if grid.rest_density <= 0.0 {
        return 0.0;
    }
    let h = grid.cell_size;
    let mut j = 2;
    if fill(grid, grid.index(i, j)) < 0.5 {
        return 0.0;
    }
    let top = grid.ny - 1;
    let dense = |j: usize| j < top && fill(grid, grid.index(i, j)) >= 0.5;
    loop {
        if dense(j + 1) {
            j += 1;
        } else if dense(j + 2) {
            j += 2;
        } else {
            break;
        }
    }
    let (fa, fb) = (
        fill(grid, grid.index(i, j)),
        fill(grid, grid.index(i, j + 1)),
    );
    (j as f32 + 0.5 + crossing(fa, fb)) * h - h
}

/// Particles from which [`measure`] runs its three passes side by side on the executor (on the
/// 16-core device CPU the serial measure took 0.7 ms of a 19 ms step at res 200).
pub const PARALLEL_MEASURE_PARTICLES: usize = 16_384;

/// Everything but the timings, the solver figures and the fault counts, which the step fills
/// in (the collision stage counts leaks before it repairs them; a count taken here, after the
/// repair, would always read zero).
pub fn measure(
    grid: &MacGrid,
    positions: &[Vec2],
    velocities: &[Vec2],
    particle_mass: f32,
    rest_volume: f32,
    exec: &impl Executor,
) -> StepDiagnostics {
    // Three independent passes, each whole on one thread (so the same sums in the same order
    // whatever the executor): the velocities, the front over the positions, and the grid.
    let mut energy = (0.0, 0.0, 0.0);
    let mut front_x = 0.0;
    let mut grid_figures = (0.0, 0.0, 0.0);
    let particle_area = if positions.is_empty() {
        0.0
    } else {
        rest_volume / positions.len() as f32
    };
    let jobs: Vec<Job> = vec![
        Box::new(|| energy = particle_energy(velocities, particle_mass)),
        Box::new(|| {
            front_x = front::front_position(
                positions,
                particle_area,
                grid.cell_size,
                grid.cell_size * (grid.nx - 1) as f32,
                grid.cell_size,
            )
        }),
        Box::new(|| {
            grid_figures = (
                density::fluid_volume(grid),
                surface_height(grid, 2),
                surface_height(grid, grid.nx - 3),
            )
        }),
    ];
    if positions.len() >= PARALLEL_MEASURE_PARTICLES {
        exec.run(jobs);
    } else {
        jobs.into_iter().for_each(|job| job());
    }
    let (kinetic_energy, rms_speed, max_speed) = energy;
    let (volume, surface_left, surface_right) = grid_figures;
    StepDiagnostics {
        particles: positions.len(),
        kinetic_energy,
        rms_speed,
        max_speed,
        volume_ratio: if rest_volume > 0.0 {
            volume / rest_volume
        } else {
            0.0
        },
        fluid_cells: grid.fluid_cells.len(),
        front_x,
        surface_left,
        surface_right,
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::SceneKind;
    use crate::sim::parallel::{ScopedThreads, Serial};

    #[test]
    fn kinetic_energy_is_half_m_v_squared_and_a_nan_or_infinity_in_any_lane_shows() {
        // Eleven particles: two full groups of four and three left over. |v| = 5 for ten of
        // them and 13 for one: KE = ½·m·(10·25 + 169), RMS = √(419/11), max 13.
        let mut v = vec![Vec2::new(3.0, 4.0); 11];
        v[6] = Vec2::new(5.0, 12.0);
        let (ke, rms, max) = particle_energy(&v, 2.0);
        assert_eq!(ke, 419.0);
        assert!((rms - (419.0f32 / 11.0).sqrt()).abs() < 1e-6, "{rms}");
        assert_eq!(max, 13.0);
        for at in [0, 5, 9, 10] {
            for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
                let mut w = v.clone();
                w[at].y = bad;
                let (ke, rms, max) = particle_energy(&w, 2.0);
                assert!(ke.is_nan() && rms.is_nan() && max.is_nan(), "{bad} at {at}");
            }
        }
    }

    #[test]
    fn measuring_on_many_threads_gives_the_one_thread_figures() {
        // 25,752 particles: above the split, so the three passes run on their own threads.
        let mut sim = crate::sim::test_scenes::simulation(SceneKind::Tank, 100);
        assert!(sim.positions.len() >= PARALLEL_MEASURE_PARTICLES);
        for _ in 0..20 {
            sim.step(1.0 / 60.0);
        }
        let rest_volume = sim.positions.len() as f32 * sim.state.particle_area();
        let (grid, mass) = (&sim.state.grid, sim.state.particle_mass());
        let (p, v) = (&sim.positions, &sim.velocities);
        let one = measure(grid, p, v, mass, rest_volume, &Serial);
        let many = measure(grid, p, v, mass, rest_volume, &ScopedThreads);
        assert_eq!(one, many);
        // Every pass delivered: none of its figures is left at zero.
        assert!(one.kinetic_energy > 0.0 && one.rms_speed > 0.0 && one.max_speed > 0.0);
        assert!(one.front_x > 1.0, "front {}", one.front_x);
        assert!(one.volume_ratio > 0.9, "volume {}", one.volume_ratio);
        // The grid pass (the water has run away from the right wall by now).
        assert!(one.surface_left > 0.5, "{one:?}");
    }

    #[test]
    fn a_one_cell_gap_inside_the_water_is_not_the_surface() {
        // A column 20 cells deep at the rest density, then half a cell of surface.
        let mut grid = MacGrid::new(8, 40, 0.1);
        grid.rest_density = 4.0;
        let i = 3;
        for j in 1..=20 {
            let c = grid.index(i, j);
            grid.density[c] = 4.0;
        }
        let c = grid.index(i, 21);
        grid.density[c] = 0.0;
        let full = surface_height(&grid, i);
        // The surface crosses half the rest density at the face between rows 20 and 21.
        assert!((full - 2.0).abs() < 1e-5, "{full}");
        // A sparse cell at row 10 changes nothing.
        let gap = grid.index(i, 10);
        grid.density[gap] = 1.0;
        assert_eq!(surface_height(&grid, i), full);
        // Two sparse cells on top of each other are air: the surface is below them.
        let above = grid.index(i, 11);
        grid.density[above] = 1.0;
        assert!(
            surface_height(&grid, i) < 1.0,
            "{}",
            surface_height(&grid, i)
        );
    }
}
