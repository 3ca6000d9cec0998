//! Tests of the transfers and the cell classification.

use super::super::parallel::{ScopedThreads, Serial};
use super::cells::fill_enclosed_holes;
use super::*;

fn splat(
    grid: &mut MacGrid,
    positions: &[Vec2],
    velocities: &[Vec2],
    affine: &[Mat2],
    transfer: Transfer,
) {
    particles_to_grid(
        grid,
        &mut SplatBuffers::default(),
        positions,
        velocities,
        affine,
        transfer,
        &Serial,
    );
}

fn block(grid: &MacGrid, spacing: f32) -> Vec<Vec2> {
    let mut out = Vec::new();
    let (lo, hi) = (grid.interior_min() + spacing * 0.5, grid.interior_max());
    let mut y = lo.y;
    while y < hi.y {
        let mut x = lo.x;
        while x < hi.x {
            out.push(Vec2::new(x, y));
            x += spacing;
        }
        y += spacing;
    }
    out
}

#[test]
fn uniform_flow_survives_the_round_trip_with_any_transfer() {
    let mut grid = MacGrid::new(16, 16, 0.1);
    let positions = block(&grid, 0.05);
    let flow = Vec2::new(0.3, -0.2);
    for transfer in [Transfer::Flip, Transfer::Apic] {
        for flip_ratio in [0.0, 0.9, 1.0] {
            let mut velocities = vec![flow; positions.len()];
            let mut affine = vec![Mat2::ZERO; positions.len()];
            splat(&mut grid, &positions, &velocities, &affine, transfer);
            // Only interior faces away from walls carry the flow; walls carry zero.
            let c = grid.index(8, 8);
            assert!((grid.u[c] - flow.x).abs() < 1e-5);
            assert!((grid.v[c] - flow.y).abs() < 1e-5);
            grid_to_particles(
                &grid,
                &mut SplatBuffers::default(),
                &positions,
                &mut velocities,
                &mut affine,
                transfer,
                flip_ratio,
                &Serial,
            );
            let mid = positions
                .iter()
                .position(|p| p.distance(Vec2::splat(0.8)) < 0.04)
                .unwrap();
            assert!(
                (velocities[mid] - flow).length() < 1e-4,
                "{transfer:?} {flip_ratio}: {}",
                velocities[mid]
            );
        }
    }
}

#[test]
fn splat_marks_the_same_fluid_cells_as_a_separate_classification() {
    let mut grid = MacGrid::new(40, 30, 0.1);
    let wall = grid.index(12, 7);
    grid.solid[wall] = true;
    // A scattered, unsorted set, so every chunk's band overlaps the others.
    let positions: Vec<Vec2> = (0..3000u32)
        .map(|k| {
            let a = (k as f32 * 0.618_034).fract();
            let b = (k as f32 * 0.414_214).fract();
            Vec2::new(0.05 + a * 3.9, 0.05 + b * 2.9)
        })
        .collect();
    let velocities = vec![Vec2::ZERO; positions.len()];
    splat(&mut grid, &positions, &velocities, &[], Transfer::Flip);
    let (types, cells) = (grid.cell_type.clone(), grid.fluid_cells.clone());
    classify_cells(&mut grid, &positions);
    assert_eq!(types, grid.cell_type);
    assert_eq!(cells, grid.fluid_cells);
    assert_eq!(types[wall], CellType::Solid);
    assert!(cells.len() > 500, "{} fluid cells", cells.len());
}

#[test]
fn a_one_cell_hole_inside_the_water_is_fluid_but_a_slot_or_the_surface_stays_air() {
    // One particle per cell over rows 1–6 of a 12 × 10 tank, except for (5, 3) inside the
    // water, (1, 2) against the left wall, the end of a slot cut into the floor at (8, 1)
    // (walls beside it), and (3, 6) in the top row, open to the air above.
    let mut grid = MacGrid::new(12, 10, 0.1);
    for c in [grid.index(7, 1), grid.index(9, 1)] {
        grid.solid[c] = true;
    }
    let (hole, by_wall, slot, top) = ((5, 3), (1, 2), (8, 1), (3, 6));
    let mut positions = Vec::new();
    for j in 1..=6 {
        for i in 1..11 {
            if [hole, by_wall, slot, top].contains(&(i, j)) || (j == 1 && (i == 7 || i == 9)) {
                continue;
            }
            positions.push(Vec2::new((i as f32 + 0.5) * 0.1, (j as f32 + 0.5) * 0.1));
        }
    }
    classify_cells(&mut grid, &positions);
    let t = |(i, j): (usize, usize)| grid.cell_type[grid.index(i, j)];
    assert_eq!(t(hole), CellType::Fluid, "hole inside the water");
    assert_eq!(t(by_wall), CellType::Fluid, "hole against the wall");
    assert_eq!(
        t(slot),
        CellType::Air,
        "a slot's end, fluid on one side only"
    );
    assert_eq!(t(top), CellType::Air, "open to the air above");
    assert!(grid.fluid_cells.contains(&(grid.index(5, 3) as u32)));
    // The splat classifies the same way.
    let mut splatted = MacGrid::new(12, 10, 0.1);
    splatted.solid = grid.solid.clone();
    let velocities = vec![Vec2::ZERO; positions.len()];
    splat(&mut splatted, &positions, &velocities, &[], Transfer::Flip);
    assert_eq!(splatted.cell_type, grid.cell_type);
}

#[test]
fn filling_holes_stretch_by_stretch_matches_deciding_every_cell_from_the_old_types() {
    // Random types (half fluid, a quarter each air and solid) on a grid wider than a stretch.
    let (nx, ny) = (301, 40);
    let mut grid = MacGrid::new(nx, ny, 0.1);
    let mut seed = 11u32;
    for j in 1..ny - 1 {
        for i in 1..nx - 1 {
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            grid.cell_type[i + j * nx] = match seed >> 30 {
                0 => CellType::Air,
                1 => CellType::Solid,
                _ => CellType::Fluid,
            };
        }
    }
    let old = grid.cell_type.clone();
    let mut want = old.clone();
    for j in 1..ny - 1 {
        for i in 1..nx - 1 {
            let c = i + j * nx;
            let around = [old[c - 1], old[c + 1], old[c - nx], old[c + nx]];
            let wet = around.iter().filter(|&&t| t == CellType::Fluid).count();
            if old[c] == CellType::Air && wet >= 3 && !around.contains(&CellType::Air) {
                want[c] = CellType::Fluid;
            }
        }
    }
    fill_enclosed_holes(&mut grid);
    assert_eq!(grid.cell_type, want);
    let filled = (0..old.len()).filter(|&c| old[c] != want[c]).count();
    assert!(filled > 20, "{filled} holes filled");
}

#[test]
fn cells_with_particles_are_fluid_and_walls_solid() {
    let mut grid = MacGrid::new(10, 10, 0.1);
    let positions = vec![Vec2::new(0.25, 0.25), Vec2::new(0.55, 0.35)];
    classify_cells(&mut grid, &positions);
    assert_eq!(grid.cell_type[grid.index(2, 2)], CellType::Fluid);
    assert_eq!(grid.cell_type[grid.index(5, 3)], CellType::Fluid);
    assert_eq!(grid.cell_type[grid.index(0, 3)], CellType::Solid);
    assert_eq!(grid.fluid_cells.len(), 2);
}

#[test]
fn apic_keeps_a_rigid_rotation_that_pic_smears() {
    let mut grid = MacGrid::new(24, 24, 0.05);
    let positions = block(&grid, 0.025);
    let centre = Vec2::splat(0.6);
    let omega = 2.0;
    let rigid = |p: Vec2| omega * (p - centre).perp();
    let energy = |v: &[Vec2]| v.iter().map(|v| v.length_squared()).sum::<f32>();
    let start: Vec<Vec2> = positions.iter().map(|&p| rigid(p)).collect();
    let mut results = Vec::new();
    for transfer in [Transfer::Flip, Transfer::Apic] {
        let mut velocities = start.clone();
        let mut affine: Vec<Mat2> = positions
            .iter()
            .map(|_| Mat2::from_cols(Vec2::new(0.0, omega), Vec2::new(-omega, 0.0)))
            .collect();
        for _ in 0..20 {
            splat(&mut grid, &positions, &velocities, &affine, transfer);
            grid_to_particles(
                &grid,
                &mut SplatBuffers::default(),
                &positions,
                &mut velocities,
                &mut affine,
                transfer,
                0.0,
                &Serial,
            );
        }
        results.push(energy(&velocities) / energy(&start));
    }
    let (pic, apic) = (results[0], results[1]);
    assert!(
        apic > pic + 0.05,
        "APIC kept {apic:.3} of the energy, PIC {pic:.3}"
    );
}

/// `velocities` (with zero matrices) after one grid → particles on `exec`, FLIP ratio 0.9.
fn gather(
    grid: &MacGrid,
    buffers: &mut SplatBuffers,
    positions: &[Vec2],
    velocities: &[Vec2],
    transfer: Transfer,
    exec: &impl Executor,
) -> (Vec<Vec2>, Vec<Mat2>) {
    let (mut v, mut a) = (velocities.to_vec(), vec![Mat2::ZERO; velocities.len()]);
    grid_to_particles(
        grid, buffers, positions, &mut v, &mut a, transfer, 0.9, exec,
    );
    (v, a)
}

#[test]
fn grid_to_particles_is_the_same_on_any_executor() {
    // A block of water with air above it and a few splash particles in the air, so the
    // packed faces mix known and unknown ones; a changed flow gives FLIP a nonzero delta.
    let mut grid = MacGrid::new(40, 30, 0.05);
    let mut positions: Vec<Vec2> = block(&grid, 0.025)
        .into_iter()
        .filter(|p| p.y < 0.7)
        .collect();
    positions.extend((0..20).map(|k| Vec2::new(0.2 + 0.08 * k as f32, 1.2)));
    let velocities: Vec<Vec2> = positions
        .iter()
        .map(|p| Vec2::new((7.0 * p.y).sin(), (5.0 * p.x).cos()))
        .collect();
    let affine = vec![Mat2::ZERO; positions.len()];
    for transfer in [Transfer::Flip, Transfer::Apic] {
        splat(&mut grid, &positions, &velocities, &affine, transfer);
        for (k, u) in grid.u.iter_mut().enumerate() {
            *u += 0.01 * (k % 13) as f32;
        }
        let fresh = &mut SplatBuffers::default();
        let serial = gather(&grid, fresh, &positions, &velocities, transfer, &Serial);
        let fresh = &mut SplatBuffers::default();
        let threaded = gather(
            &grid,
            fresh,
            &positions,
            &velocities,
            transfer,
            &ScopedThreads,
        );
        assert_eq!(serial, threaded, "{transfer:?}");
        assert_ne!(serial.0, velocities, "{transfer:?}: nothing was gathered");
        // Packed again into buffers of the wrong length, the records are the same.
        let mut reused = SplatBuffers::default();
        reused.u_faces.resize(7, [9.0; 4]);
        let again = gather(
            &grid,
            &mut reused,
            &positions,
            &velocities,
            transfer,
            &ScopedThreads,
        );
        assert_eq!(again, serial, "{transfer:?}: reused buffers");
    }
}

#[test]
fn the_splat_on_a_team_sets_the_same_faces_cell_types_and_fluid_list_as_on_one_thread() {
    // 200 × 120 cells, enough to be cut into bands of rows on a team: a moving obstacle in
    // a block of water with two empty one-cell holes (filled as enclosed), and splashes.
    let mut grid = MacGrid::new(200, 120, 0.01);
    let centre = Vec2::new(0.9, 0.4);
    grid.mark_solid_circle(centre, 0.12, Vec2::new(1.5, -0.5));
    // Holes in a band's body and in a band's first row (the bands start every 15 rows).
    let holes = [grid.index(150, 20), grid.index(60, 30)];
    let mut positions: Vec<Vec2> = block(&grid, 0.005)
        .into_iter()
        .filter(|p| p.y < 0.7 && p.distance(centre) > 0.13)
        .filter(|&p| {
            let (i, j) = grid.cell_of(p);
            !holes.contains(&grid.index(i, j))
        })
        .collect();
    positions.extend((0..30).map(|k| Vec2::new(0.1 + 0.06 * k as f32, 1.05)));
    let velocities: Vec<Vec2> = positions
        .iter()
        .map(|p| Vec2::new((9.0 * p.y).sin(), (4.0 * p.x).cos()))
        .collect();
    let affine = vec![Mat2::ZERO; positions.len()];
    let team = crate::sim::team::Team::new(3);
    assert_eq!(
        grid.row_bands(&team).len(),
        CHUNKS + 1,
        "the team cuts the grid"
    );
    // Each run starts from buffers and a grid left by other water (stale band lists).
    let other: Vec<Vec2> = positions
        .iter()
        .map(|&p| p * 0.5 + Vec2::splat(0.05))
        .collect();
    let fresh = || {
        let (mut g, mut b) = (grid.clone(), SplatBuffers::default());
        particles_to_grid(
            &mut g,
            &mut b,
            &other,
            &velocities,
            &affine,
            Transfer::Flip,
            &Serial,
        );
        (g, b)
    };
    let (mut serial, mut buffers) = fresh();
    particles_to_grid(
        &mut serial,
        &mut buffers,
        &positions,
        &velocities,
        &affine,
        Transfer::Flip,
        &Serial,
    );
    let (mut banded, mut buffers) = fresh();
    particles_to_grid(
        &mut banded,
        &mut buffers,
        &positions,
        &velocities,
        &affine,
        Transfer::Flip,
        &team,
    );
    assert_eq!(banded.u, serial.u);
    assert_eq!(banded.v, serial.v);
    assert_eq!(
        (&banded.u_prev, &banded.v_prev),
        (&serial.u_prev, &serial.v_prev)
    );
    assert_eq!(banded.cell_type, serial.cell_type);
    assert_eq!(banded.fluid_cells, serial.fluid_cells);
    // Not trivially so: the obstacle's faces carry its velocity, the hole was filled, and
    // the list holds the fluid cells in order, splashes included.
    let inside = grid.index(90, 40);
    assert_eq!((serial.u[inside], serial.v[inside]), (1.5, -0.5));
    assert_eq!(grid.row_bands(&team)[2], 30);
    for hole in holes {
        assert_eq!(serial.cell_type[hole], CellType::Fluid);
    }
    let fluid: Vec<u32> = (0..serial.len() as u32)
        .filter(|&c| serial.cell_type[c as usize] == CellType::Fluid)
        .collect();
    assert_eq!(serial.fluid_cells, fluid);
    assert!(
        fluid.iter().any(|&c| c as usize / grid.nx > 100),
        "splash cells listed"
    );
}
