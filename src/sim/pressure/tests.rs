//! Tests of the projection: the ghost-fluid surface, the same bits on a team, the divergence left, PCG against SOR.

use super::super::parallel::Serial;
use super::gradient::{GRADIENT_PARALLEL_FLUID, apply_pressure_gradient};
use super::*;
use glam::Vec2;

#[test]
fn free_surface_sits_where_the_density_falls_to_half() {
    let mut grid = MacGrid::new(5, 5, 0.1);
    grid.rest_density = 4.0;
    let (c, up) = (grid.index(2, 2), grid.index(2, 3));
    // Full cell under an empty one: half way, on the face between them.
    grid.density[c] = 4.0;
    grid.density[up] = 0.0;
    assert!((surface_fraction(&grid, c, up) - 0.5).abs() < 1e-6);
    // Three quarters full below, a quarter above: the half level is at the midpoint too.
    grid.density[c] = 3.0;
    grid.density[up] = 1.0;
    assert!((surface_fraction(&grid, c, up) - 0.5).abs() < 1e-6);
    // Barely wet: clamped, never zero (the weight 1/θ stays finite).
    grid.density[c] = 1.0;
    grid.density[up] = 0.0;
    assert_eq!(surface_fraction(&grid, c, up), MIN_SURFACE_FRACTION);
}

#[test]
fn the_surface_by_a_wall_sits_level_with_the_open_waters() {
    // Two columns of the same water: one in the open, one beside a wall, where the splat
    // reads a quarter low (part of each kernel lies in the wall). Both surfaces must sit at
    // the same height; against the rest density the wall's sat 0.24 cells lower.
    let mut grid = MacGrid::new(6, 6, 0.1);
    grid.rest_density = 4.0;
    let mut surface = |i: usize, scale: f32| {
        for (j, d, t) in [
            (1, 4.0, CellType::Fluid),
            (2, 3.2, CellType::Fluid),
            (3, 0.4, CellType::Air),
        ] {
            let c = grid.index(i, j);
            grid.density[c] = scale * d;
            grid.cell_type[c] = t;
        }
        surface_fraction(&grid, grid.index(i, 2), grid.index(i, 3))
    };
    let (open, by_wall) = (surface(3, 1.0), surface(1, 0.75));
    // (0.8 − 0.5) / (0.8 − 0.1) in both columns.
    assert!((open - 3.0 / 7.0).abs() < 1e-6, "open water {open}");
    assert!((by_wall - open).abs() < 1e-6, "by the wall {by_wall}");
    // Where there is no water beyond the cell, the rest density is the reference.
    let lone = grid.index(3, 1);
    grid.cell_type[lone] = CellType::Air;
    let c = grid.index(3, 2);
    let against_rest = (0.8 - 0.5) / (0.8 - 0.1);
    assert!((surface_fraction(&grid, c, grid.index(3, 3)) - against_rest).abs() < 1e-6);
}

#[test]
fn a_sparse_or_packed_cell_beyond_moves_the_reference_only_within_its_range() {
    let rest = 4.0;
    let (lo, hi) = SURFACE_REFERENCE_RANGE;
    assert_eq!(surface_reference(CellType::Fluid, 0.1, rest), lo * rest);
    assert_eq!(surface_reference(CellType::Fluid, 40.0, rest), hi * rest);
    assert_eq!(surface_reference(CellType::Fluid, 3.0, rest), 3.0);
    assert_eq!(surface_reference(CellType::Solid, 3.0, rest), rest);
    assert_eq!(surface_reference(CellType::Air, 3.0, rest), rest);
}

/// The default parameters with the free surface at the air cells' centres, then inside its
/// cell.
fn with_each_surface() -> [(bool, FluidParams); 2] {
    [false, true].map(|sub_cell| {
        let params = FluidParams {
            sub_cell_surface: sub_cell,
            ..FluidParams::default()
        };
        (sub_cell, params)
    })
}

/// A box of fluid cells with a random-ish velocity field, open at the top.
fn messy_grid() -> MacGrid {
    let mut grid = MacGrid::new(24, 20, 0.05);
    let positions: Vec<Vec2> = (1..23)
        .flat_map(|i| {
            (1..14).map(move |j| Vec2::new((i as f32 + 0.5) * 0.05, (j as f32 + 0.5) * 0.05))
        })
        .collect();
    super::super::transfer::classify_cells(&mut grid, &positions);
    for c in 0..grid.len() {
        grid.u[c] = ((c * 7919 % 113) as f32 / 113.0 - 0.5) * 2.0;
        grid.v[c] = ((c * 104_729 % 97) as f32 / 97.0 - 0.5) * 2.0;
    }
    grid.enforce_solid_velocities();
    grid
}

/// A wide pool with a ragged surface (more fluid cells than the parallel thresholds), with
/// scrambled velocities, densities and pressures.
fn ragged_pool() -> MacGrid {
    let (nx, ny) = (150, 110);
    let mut grid = MacGrid::new(nx, ny, 0.01);
    let positions: Vec<Vec2> = (1..nx - 1)
        .flat_map(|i| {
            let top = 60 + (i * 37 % 23);
            (1..top).map(move |j| Vec2::new((i as f32 + 0.5) * 0.01, (j as f32 + 0.5) * 0.01))
        })
        .collect();
    super::super::transfer::classify_cells(&mut grid, &positions);
    grid.rest_density = 4.0;
    for c in 0..grid.len() {
        grid.u[c] = ((c * 7919 % 113) as f32 / 113.0 - 0.5) * 2.0;
        grid.v[c] = ((c * 104_729 % 97) as f32 / 97.0 - 0.5) * 2.0;
        grid.density[c] = (c * 31 % 17) as f32 / 3.0;
        grid.pressure[c] = if grid.cell_type[c] == CellType::Fluid {
            (c * 13 % 29) as f32 / 29.0
        } else {
            0.0
        };
    }
    grid
}

#[test]
fn the_pressure_gradient_is_the_same_bits_on_a_team_as_on_one_thread() {
    let grid = ragged_pool();
    assert!(grid.fluid_cells.len() >= GRADIENT_PARALLEL_FLUID);
    let team = crate::sim::team::Team::new(3);
    for sub_cell in [false, true] {
        let mut serial = grid.clone();
        apply_pressure_gradient(&mut serial, sub_cell, &Serial);
        let mut threaded = grid.clone();
        apply_pressure_gradient(&mut threaded, sub_cell, &team);
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert!(
            bits(&serial.u) == bits(&threaded.u),
            "u differs, sub-cell {sub_cell}"
        );
        assert!(
            bits(&serial.v) == bits(&threaded.v),
            "v differs, sub-cell {sub_cell}"
        );
        // The gradient did something: faces between fluid cells moved by the difference.
        let c = grid.fluid_cells[grid.fluid_cells.len() / 2] as usize;
        assert_eq!(grid.cell_type[c - 1], CellType::Fluid);
        let want = grid.u[c] - (grid.pressure[c] - grid.pressure[c - 1]);
        assert_eq!(serial.u[c], want);
    }
}

#[test]
fn a_whole_projection_is_the_same_bits_on_a_team_as_on_one_thread() {
    let mut grid = ragged_pool();
    // A fluid cell walled in on all four sides, holding a stale pressure: no equation, and
    // its pressure must come out zero from whichever piece holds it.
    let (nx, n) = (grid.nx, grid.len());
    let walled = 40 + 20 * nx;
    for c in [walled - 1, walled + 1, walled - nx, walled + nx] {
        grid.cell_type[c] = CellType::Solid;
    }
    grid.pressure[walled] = 0.7;
    grid.fluid_cells = (0..n as u32)
        .filter(|&c| grid.cell_type[c as usize] == CellType::Fluid)
        .collect();
    assert!(grid.fluid_cells.len() >= ASSEMBLY_PARALLEL_FLUID);
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let team = crate::sim::team::Team::new(3);
    for (sub_cell, params) in with_each_surface() {
        // The team's workspace starts with last step's leftovers in every cell: each piece
        // must clear its own stretch.
        let mut stale = PressureWorkspace::default();
        for v in [
            &mut stale.system.diag,
            &mut stale.system.inv_diag,
            &mut stale.system.rhs,
        ] {
            *v = (0..n).map(|c| 1.0 + (c % 5) as f32).collect();
        }
        let (mut serial, mut threaded) = (grid.clone(), grid.clone());
        let mut fresh = PressureWorkspace::default();
        let a = project(&mut serial, &mut fresh, &params, 1.0 / 60.0, true, &Serial);
        let b = project(&mut threaded, &mut stale, &params, 1.0 / 60.0, true, &team);
        assert_eq!(a, b, "stats, sub-cell {sub_cell}");
        for (name, x, y) in [
            ("pressure", &serial.pressure, &threaded.pressure),
            ("u", &serial.u, &threaded.u),
            ("v", &serial.v, &threaded.v),
            ("diag", &fresh.system.diag, &stale.system.diag),
            ("inv_diag", &fresh.system.inv_diag, &stale.system.inv_diag),
            ("rhs", &fresh.system.rhs, &stale.system.rhs),
        ] {
            assert!(bits(x) == bits(y), "{name} differs, sub-cell {sub_cell}");
        }
        assert_eq!(
            threaded.pressure[walled], 0.0,
            "the walled-in cell kept a pressure"
        );
        assert_eq!(stale.system.diag[walled], 0.0);
        // Outside the fluid the system is zero, whatever was there before.
        let air = (0..n)
            .find(|&c| grid.cell_type[c] == CellType::Air)
            .unwrap();
        assert_eq!(stale.system.rhs[air], 0.0);
        assert!(a.iterations > 0, "the solve did nothing");
    }
}

fn max_div(grid: &MacGrid) -> f32 {
    grid.fluid_cells
        .iter()
        .map(|&c| grid.divergence(c as usize).abs())
        .fold(0.0, f32::max)
}

#[test]
fn projection_leaves_divergence_below_the_solver_tolerance() {
    for (solver, iterations, tolerance) in [
        (PressureSolver::Pcg, 200, 1e-4),
        (PressureSolver::Sor, 2000, 1e-3),
    ] {
        let mut grid = messy_grid();
        let before = max_div(&grid);
        let params = FluidParams {
            solver,
            sor_iterations: iterations,
            tolerance,
            drift_compensation: false,
            ..Default::default()
        };
        let stats = project(
            &mut grid,
            &mut PressureWorkspace::default(),
            &params,
            1.0 / 60.0,
            true,
            &Serial,
        );
        let after = max_div(&grid);
        assert!(
            after <= tolerance * before * 1.01,
            "{solver:?}: {after} vs {before}"
        );
        assert!(
            stats.residual <= tolerance,
            "{solver:?} residual {}",
            stats.residual
        );
        assert!((stats.div_max - after * grid.inv_cell_size).abs() < 1e-3);
    }
}

#[test]
fn pcg_needs_far_fewer_iterations_than_sor_for_the_same_residual() {
    let mut grid = messy_grid();
    let params = FluidParams {
        tolerance: 1e-4,
        drift_compensation: false,
        ..Default::default()
    };
    let pcg = project(
        &mut grid,
        &mut PressureWorkspace::default(),
        &params,
        1.0 / 60.0,
        true,
        &Serial,
    );
    let mut grid = messy_grid();
    let sor = FluidParams {
        solver: PressureSolver::Sor,
        sor_iterations: pcg.iterations,
        ..params
    };
    let sor = project(
        &mut grid,
        &mut PressureWorkspace::default(),
        &sor,
        1.0 / 60.0,
        true,
        &Serial,
    );
    assert!(pcg.iterations < 60, "PCG took {}", pcg.iterations);
    assert!(
        sor.residual > 10.0 * pcg.residual,
        "SOR {} vs PCG {}",
        sor.residual,
        pcg.residual
    );
}

/// [`ragged_pool`] with a disk moving through it that cuts the faces it crosses: the cells it
/// covers whole are solid, its rim cells fluid (the water is all round them).
fn pool_with_cut_disk() -> MacGrid {
    use crate::sim::{Obstacle, Walls, boundary};
    let mut grid = ragged_pool();
    let disk = Obstacle {
        velocity: Vec2::new(0.8, -0.3),
        ..Obstacle::at_rest(Vec2::new(0.7137, 0.3052), 0.1234)
    };
    boundary::mark_solids(&mut grid, &[disk], &Walls::default(), true);
    for c in 0..grid.len() {
        if grid.solid[c] {
            grid.cell_type[c] = CellType::Solid;
        }
    }
    grid.fluid_cells = (0..grid.len() as u32)
        .filter(|&c| grid.cell_type[c as usize] == CellType::Fluid)
        .collect();
    grid.enforce_solid_velocities();
    grid
}

#[test]
fn a_projection_with_cut_faces_leaves_no_flux_through_the_disk() {
    let template = pool_with_cut_disk();
    let cut = &template.cut;
    assert!(
        cut.open_u.iter().any(|&w| w > 0.0 && w < 1.0),
        "no face is cut"
    );
    assert!(
        cut.open_v.iter().any(|&w| w > 0.0 && w < 1.0),
        "no face is cut"
    );
    // The divergence that counts is the cut one: each face's open share at the water's
    // velocity, the rest at the disk's (`MacGrid::divergence` reads the cut faces).
    let div_max = |g: &MacGrid, diag: &[f32]| {
        g.fluid_cells
            .iter()
            .map(|&c| c as usize)
            .filter(|&c| diag[c] > 0.0)
            .map(|c| g.divergence(c).abs())
            .fold(0.0, f32::max)
    };
    for (solver, preconditioner, tolerance) in [
        (
            PressureSolver::Pcg,
            crate::sim::Preconditioner::Multigrid,
            1e-4,
        ),
        (PressureSolver::Pcg, crate::sim::Preconditioner::Mic0, 1e-4),
        (
            PressureSolver::Sor,
            crate::sim::Preconditioner::Multigrid,
            2e-3,
        ),
    ] {
        let mut grid = template.clone();
        let params = FluidParams {
            solver,
            preconditioner,
            sor_iterations: 3000,
            tolerance,
            max_iterations: 500,
            drift_compensation: false,
            ..Default::default()
        };
        let mut workspace = PressureWorkspace::default();
        let before = template
            .fluid_cells
            .iter()
            .map(|&c| template.divergence(c as usize).abs())
            .fold(0.0, f32::max);
        let stats = project(
            &mut grid,
            &mut workspace,
            &params,
            1.0 / 60.0,
            true,
            &Serial,
        );
        let after = div_max(&grid, &workspace.system.diag);
        assert!(
            after <= 1.5 * tolerance * before,
            "{solver:?}/{preconditioner:?}: {after} against {before} ({} iterations)",
            stats.iterations
        );
        assert!((stats.div_max - after * grid.inv_cell_size).abs() < 1e-2);
        // A face the disk closes whole takes the disk's velocity, whatever the pressure: such
        // faces are rare (both neighbours must poke out), so one of the rim's is closed here.
        let mut closed = template.clone();
        let f = (0..closed.len())
            .find(|&c| {
                let w = closed.cut.open_u[c];
                w > 0.0 && w < 1.0 && closed.cell_type[c] == CellType::Fluid
            })
            .unwrap();
        closed.cut.open_u[f] = 0.0;
        project(
            &mut closed,
            &mut workspace,
            &params,
            1.0 / 60.0,
            false,
            &Serial,
        );
        assert_eq!(closed.u[f], closed.cut.solid_u[f]);
        assert_eq!(closed.u[f], 0.8);
        // The same solve blind to the open shares leaves flux through the disk's rim.
        let mut blind = template.clone();
        let shares = std::mem::take(&mut blind.cut);
        project(
            &mut blind,
            &mut workspace,
            &params,
            1.0 / 60.0,
            false,
            &Serial,
        );
        blind.cut = shares;
        let left = div_max(&blind, &workspace.system.diag);
        assert!(
            left > 20.0 * after,
            "blind to the cut faces: {left} against {after}"
        );
    }
}

#[test]
fn a_projection_with_cut_faces_is_the_same_bits_on_a_team_as_on_one_thread() {
    let grid = pool_with_cut_disk();
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let team = crate::sim::team::Team::new(3);
    for (sub_cell, params) in with_each_surface() {
        let (mut serial, mut threaded) = (grid.clone(), grid.clone());
        let (mut a_ws, mut b_ws) = (PressureWorkspace::default(), PressureWorkspace::default());
        let a = project(&mut serial, &mut a_ws, &params, 1.0 / 60.0, true, &Serial);
        let b = project(&mut threaded, &mut b_ws, &params, 1.0 / 60.0, true, &team);
        assert_eq!(a, b, "stats, sub-cell {sub_cell}");
        assert!(a.iterations > 0, "the solve did nothing");
        for (name, x, y) in [
            ("pressure", &serial.pressure, &threaded.pressure),
            ("u", &serial.u, &threaded.u),
            ("v", &serial.v, &threaded.v),
        ] {
            assert!(bits(x) == bits(y), "{name} differs, sub-cell {sub_cell}");
        }
    }
}

#[test]
fn cut_faces_cost_either_preconditioner_no_more_iterations_than_the_staircase() {
    // The V-cycle's finest level smooths the cut rows and MIC(0) factors the cut operator, so
    // CG meets the cut operator with a preconditioner made for it. Scaled from the voxelised
    // operator instead, the multigrid needed about a third more iterations (the tank at res
    // 200: 9.8 a step against 7.1).
    let template = pool_with_cut_disk();
    for preconditioner in [
        crate::sim::Preconditioner::Multigrid,
        crate::sim::Preconditioner::Mic0,
    ] {
        let params = FluidParams {
            preconditioner,
            tolerance: 1e-6,
            max_iterations: 500,
            drift_compensation: false,
            ..Default::default()
        };
        let solve = |grid: &mut MacGrid| {
            let mut workspace = PressureWorkspace::default();
            project(grid, &mut workspace, &params, 1.0 / 60.0, true, &Serial).iterations
        };
        let cut = solve(&mut template.clone());
        let mut blind = template.clone();
        blind.cut = Default::default();
        let voxel = solve(&mut blind);
        assert!(
            voxel > 5,
            "{preconditioner:?}: the staircase took {voxel} iterations"
        );
        assert!(
            cut <= voxel + 1,
            "{preconditioner:?}: cut faces {cut} iterations, the staircase {voxel}"
        );
    }
}
