//! Tests of the cut faces: their geometry against the circle's, the cells they type, and the
//! flow a moving disk sets up in still water against potential-flow theory.

use super::*;
use crate::sim::parallel::Serial;
use crate::sim::{CellType, FluidParams, Obstacle, PressureWorkspace, Walls, boundary, pressure};

#[test]
fn a_face_loses_the_chord_the_circle_lays_on_it() {
    // Centre on the face's line at its end: half the face of length 1 under radius 0.5.
    assert!((covered(0.0, 1.0, 0.0, 0.0, 0.5) - 0.5).abs() < 1e-6);
    // A distance 0.3 across: the half-chord is 0.4, so [0.1, 0.9] of the face.
    assert!((covered(0.0, 1.0, 0.3, 0.5, 0.5) - 0.8).abs() < 1e-6);
    // Beyond the radius, or clear along the line: nothing.
    assert_eq!(covered(0.0, 1.0, 0.6, 0.5, 0.5), 0.0);
    assert_eq!(covered(0.0, 1.0, 0.0, 3.0, 0.5), 0.0);
}

#[test]
fn the_covered_faces_add_up_to_the_disks_area() {
    // Cavalieri: the covered length of each column of `u` faces is the chord at that column's
    // x, so their sum times the spacing is the disk's area (and so for the rows of `v` faces),
    // to the sum's own error (the chord's square-root ends: 0.4% here, 12 cells of radius).
    let h = 0.01;
    let mut grid = MacGrid::new(60, 60, h);
    let (centre, radius) = (Vec2::new(0.3037, 0.2961), 0.1234);
    reset(&mut grid);
    cut_circle(&mut grid, centre, radius, Vec2::ZERO);
    let area = std::f32::consts::PI * radius * radius;
    for (name, open) in [("u", &grid.cut.open_u), ("v", &grid.cut.open_v)] {
        let covered: f32 = open.iter().map(|&w| (1.0 - w) * h * h).sum();
        assert!(
            (covered / area - 1.0).abs() < 1e-2,
            "{name} faces cover {covered}, the disk {area}"
        );
    }
}

#[test]
fn a_disk_makes_solid_the_cells_it_covers_whole_and_cuts_its_rim() {
    let h = 0.02;
    let mut grid = MacGrid::new(40, 40, h);
    let (centre, radius) = (Vec2::new(0.41, 0.38), 0.13);
    let disk = Obstacle::at_rest(centre, radius);
    boundary::mark_solids(&mut grid, &[disk], &Walls::default(), true);
    let inside = |p: Vec2| p.distance(centre) < radius;
    let (mut solid, mut cut) = (0, 0);
    for j in 1..grid.ny - 1 {
        for i in 1..grid.nx - 1 {
            let c = grid.index(i, j);
            let corner = Vec2::new(i as f32, j as f32) * h;
            let corners = [(0.0, 0.0), (h, 0.0), (0.0, h), (h, h)]
                .map(|(x, y)| inside(corner + Vec2::new(x, y)));
            let centre = corner + Vec2::splat(h / 2.0);
            let rim = centre.distance(disk.position) < radius + h;
            let listed = grid.cut.cells.contains(&(c as u32));
            assert_eq!(grid.solid[c], corners.iter().all(|&x| x), "cell ({i}, {j})");
            assert_eq!(listed, rim && !grid.solid[c], "rim cell ({i}, {j})");
            cut += (listed && inside(centre)) as usize;
            solid += grid.solid[c] as usize;
            // Faces that touch a solid cell are whole; faces between free cells inside the
            // disk's box are open by what the disk leaves of them.
            for (open, n) in [
                (grid.cut.open_u[c], c - 1),
                (grid.cut.open_v[c], c - grid.nx),
            ] {
                if grid.solid[c] || grid.solid[n] {
                    assert_eq!(open, 1.0, "face of ({i}, {j}) by a solid");
                } else {
                    assert!((0.0..=1.0).contains(&open));
                }
            }
        }
    }
    assert!(solid > 100 && cut > 20, "{solid} solid, {cut} cut cells");
    // The voxelised disk has none of this.
    boundary::mark_solids(&mut grid, &[disk], &Walls::default(), false);
    assert!(!grid.cut.active());
}

#[test]
fn free_bodies_stay_voxelised() {
    let mut grid = MacGrid::new(30, 30, 0.05);
    let body = Obstacle::free(Vec2::new(0.7, 0.7), 0.2, 500.0);
    boundary::mark_solids(&mut grid, &[body], &Walls::default(), true);
    assert!(!grid.cut.active());
    assert!(grid.solid[grid.index(14, 14)]);
}

#[test]
fn rim_cells_take_the_type_of_the_water_round_them() {
    let mut grid = MacGrid::new(40, 40, 0.02);
    let centre = Vec2::new(0.4, 0.4);
    let disk = Obstacle::at_rest(centre, 0.13);
    boundary::mark_solids(&mut grid, &[disk], &Walls::default(), true);
    let rim: Vec<usize> = grid.cut.cells.iter().map(|&c| c as usize).collect();
    // The water up to `level` outside the rim, air above it.
    let fill = |grid: &mut MacGrid, level: f32| {
        for c in 0..grid.len() {
            let y = (c / grid.nx) as f32 * grid.cell_size;
            grid.cell_type[c] = if grid.solid[c] {
                CellType::Solid
            } else if y < level && !rim.contains(&c) {
                CellType::Fluid
            } else {
                CellType::Air
            };
        }
        wet_cut_cells(grid);
        rim.iter()
            .filter(|&&c| grid.cell_type[c] == CellType::Fluid)
            .count()
    };
    // In the air the rim stays air; under water all of it is wet.
    assert_eq!(fill(&mut grid, 0.0), 0);
    assert_eq!(fill(&mut grid, 1.0), rim.len());
    // Breaking the surface at its centre: the rim below the water is wet, the rim open to the
    // air above stays air.
    let wet = fill(&mut grid, centre.y);
    assert!(
        wet > rim.len() / 4 && wet < rim.len() * 3 / 4,
        "{wet} of {}",
        rim.len()
    );
    for &c in &rim {
        let y = (c / grid.nx) as f32 * grid.cell_size;
        if y > centre.y + 0.15 {
            assert_eq!(
                grid.cell_type[c],
                CellType::Air,
                "rim cell {c} above the water"
            );
        }
        if y < centre.y - 0.15 {
            assert_eq!(
                grid.cell_type[c],
                CellType::Fluid,
                "rim cell {c} under the water"
            );
        }
    }
}

/// Kinetic energy (per unit depth, density 1) of the flow a disk of `radius` moving at
/// `speed` to the right sets up in still water that fills a 1 m box (air along its top row), at
/// `res` cells across, the disk's centre at `centre`; open shares weigh each face's share.
fn disk_flow_energy(res: usize, centre: Vec2, radius: f32, speed: f32, cut: bool) -> f32 {
    let n = res + 2;
    let h = 1.0 / res as f32;
    let mut grid = MacGrid::new(n, n, h);
    let disk = Obstacle {
        velocity: Vec2::new(speed, 0.0),
        ..Obstacle::at_rest(centre, radius)
    };
    boundary::mark_solids(&mut grid, &[disk], &Walls::default(), cut);
    for j in 0..n {
        for i in 0..n {
            let c = grid.index(i, j);
            grid.cell_type[c] = if grid.solid[c] {
                CellType::Solid
            } else if j == n - 2 {
                CellType::Air
            } else {
                CellType::Fluid
            };
        }
    }
    grid.fluid_cells = (0..grid.len() as u32)
        .filter(|&c| grid.cell_type[c as usize] == CellType::Fluid)
        .collect();
    grid.enforce_solid_velocities();
    let params = FluidParams {
        tolerance: 1e-6,
        max_iterations: 2000,
        drift_compensation: false,
        ..Default::default()
    };
    let mut workspace = PressureWorkspace::default();
    pressure::project(
        &mut grid,
        &mut workspace,
        &params,
        1.0 / 60.0,
        false,
        &Serial,
    );
    // Faces between two cells of the water (air and solids excluded), each weighed by its
    // open share.
    let mut energy = 0.0f64;
    let fluid = |c: usize| grid.cell_type[c] == CellType::Fluid;
    for c in 0..grid.len() {
        let (i, j) = (c % n, c / n);
        if i > 0 && fluid(c) && fluid(c - 1) {
            let w = if cut { grid.cut.open_u[c] } else { 1.0 };
            energy += 0.5 * (w * grid.u[c] * grid.u[c]) as f64;
        }
        if j > 0 && fluid(c) && fluid(c - n) {
            let w = if cut { grid.cut.open_v[c] } else { 1.0 };
            energy += 0.5 * (w * grid.v[c] * grid.v[c]) as f64;
        }
    }
    (energy * (h * h) as f64) as f32
}

/// [`disk_flow_energy`] of the disk of radius 0.1 moving at 1 m/s from `(0.5, 0.45)` shifted
/// by `shift` cells, over ½·π·R²·U², the energy of the same flow in unbounded water (added
/// mass equal to the displaced mass; Lamb, *Hydrodynamics* §68).
fn energy_over_theory(res: usize, shift: Vec2, cut: bool) -> f32 {
    let (radius, speed) = (0.1, 1.0);
    let theory = 0.5 * std::f32::consts::PI * radius * radius * speed * speed;
    let centre = Vec2::new(0.5, 0.45) + shift / res as f32;
    disk_flow_energy(res, centre, radius, speed, cut) / theory
}

#[test]
fn a_moving_disks_flow_has_the_energy_of_a_finer_grid_with_cut_faces() {
    // The reference: cut faces at res 400, the radius 40 cells, over eight places in a cell.
    let shifts: Vec<Vec2> = (0..8).map(|k| Vec2::new(0.37, 0.21) * k as f32).collect();
    let mean = |res: usize, cut: bool| {
        shifts
            .iter()
            .map(|&s| energy_over_theory(res, s / 8.0, cut))
            .sum::<f32>()
            / 8.0
    };
    let reference = mean(400, true);
    // The box's walls and surface, 4.5 radii away, add a few percent to the unbounded flow's.
    assert!(
        (1.0..1.08).contains(&reference),
        "res 400: {reference} of theory"
    );
    // At res 100 (radius 10 cells) the cut disk is within 1.5% of it wherever it sits; the
    // voxelised one carries 4–6% too much (a staircase drags more water along).
    let worst_cut = shifts
        .iter()
        .map(|&s| (energy_over_theory(100, s / 8.0, true) / reference - 1.0).abs())
        .fold(0.0, f32::max);
    let voxel = mean(100, false) / reference - 1.0;
    eprintln!("reference {reference:.4}; res 100: cut within {worst_cut:.4}, voxelised {voxel:.4}");
    assert!(
        worst_cut < 0.015,
        "cut faces: {worst_cut} from the reference"
    );
    assert!(
        voxel > 2.0 * worst_cut,
        "voxelised: {voxel} from the reference"
    );
}

#[test]
fn a_disk_moved_by_a_sixteenth_of_a_cell_changes_the_flow_by_little() {
    // Res 50, radius 5 cells: the voxelised disk gains or loses whole cells as it moves, and its
    // flow's energy jumps (by 14% as its centre crosses a cell's); the cut disk changes its
    // faces by what it moves. Its energy still varies by 4% across a cell, smoothly, with a cusp
    // where the circle touches a line of faces (the chord grows as a square root from there).
    let jumps = |cut: bool| {
        let e: Vec<f32> = (0..=16)
            .map(|k| energy_over_theory(50, Vec2::new(k as f32 / 16.0, 0.0), cut))
            .collect();
        e.windows(2)
            .map(|w| (w[1] / w[0] - 1.0).abs())
            .fold(0.0, f32::max)
    };
    let (cut, voxel) = (jumps(true), jumps(false));
    eprintln!("largest change a sixteenth of a cell: cut {cut:.4}, voxelised {voxel:.4}");
    assert!(cut < 0.025, "cut faces: {cut}");
    assert!(voxel > 4.0 * cut, "voxelised: {voxel}");
}

/// The kinetic energy of the water (J/m) over the six steps after a disk of radius 0.1 m held
/// under the `still` tank's water (centre 0.25 m deep) starts at 0.5 m/s, at `res`, the disk
/// voxelised or cutting faces.
fn energy_after_an_impulsive_start(res: u32, cut: bool) -> Vec<f32> {
    use crate::sim::SceneKind;
    use crate::sim::scene_spec::{BodySpec, Packing, WaterBox};
    let mut spec = crate::sim::test_scenes::spec(SceneKind::Still);
    spec.sub_cell_surface = false;
    // The water round the disk's box, so that no particle starts inside it.
    let water = |x0: f32, y0: f32, x1: f32, y1: f32| WaterBox {
        min: Vec2::new(x0, y0),
        max: Vec2::new(x1, y1),
        packing: Packing::Hex,
    };
    spec.water = vec![
        water(0.0, 0.0, 2.0, 0.15),
        water(0.0, 0.15, 0.5, 0.35),
        water(0.7, 0.15, 2.0, 0.35),
        water(0.0, 0.35, 2.0, 0.5),
    ];
    spec.bodies = vec![BodySpec {
        centre: Vec2::new(0.6, 0.25),
        radius: 0.1,
        kind: crate::sim::BodyKind::Draggable,
        velocity: Vec2::ZERO,
    }];
    let mut sim = crate::sim::Simulation::new(spec.build(Some(res)).expect("valid scene"));
    sim.params.cut_solid_faces = cut;
    let dt = 1.0 / 60.0;
    // A second for the corners of the box to fill in round the disk.
    for _ in 0..60 {
        sim.step(dt);
    }
    assert!(sim.diagnostics.kinetic_energy < 0.2, "not at rest");
    sim.obstacles[0].velocity = Vec2::new(0.5, 0.0);
    (0..6).map(|_| sim.step(dt).kinetic_energy).collect()
}

#[test]
fn a_disk_started_under_still_water_carries_the_potential_flows_energy_with_cut_faces() {
    // Started impulsively, the water at once takes the potential flow round the disk, of energy
    // ½·ρ·π·R²·U² = 3.93 J/m in unbounded water (Lamb §68); the surface 1.5 radii above
    // lowers it and the floor as far below raises it, each by some (R/2d)² ≈ 4%. As the disk
    // moves on at a steady speed the energy should stay there (waves take a while to grow).
    let theory = 0.5 * 1000.0 * std::f32::consts::PI * 0.1f32.powi(2) * 0.5f32.powi(2);
    for res in [50, 100] {
        let cut = energy_after_an_impulsive_start(res, true);
        let voxel = energy_after_an_impulsive_start(res, false);
        eprintln!("res {res}: theory {theory:.2} J/m; cut {cut:.2?}; voxelised {voxel:.2?}");
        // Cut faces: the flow's energy, steady from step to step once the start has passed.
        for &e in &cut[1..] {
            assert!((e / theory - 1.0).abs() < 0.15, "res {res}, cut: {cut:?}");
        }
        let swing = |e: &[f32]| {
            e.windows(2)
                .map(|w| (w[1] / w[0] - 1.0).abs())
                .fold(0.0, f32::max)
        };
        assert!(swing(&cut[2..]) < 0.1, "res {res}, cut: {cut:?}");
        // The voxelised disk gains and loses cells as it moves, and the energy jumps with them.
        assert!(swing(&voxel[1..]) > 0.3, "res {res}, voxelised: {voxel:?}");
    }
}
