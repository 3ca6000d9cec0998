//! Tests of the level hierarchy: the same levels in bands on a team, open neighbours and row spans.

use super::super::tests_support::{fluid_of, obstructed_pool, pool};
use super::*;
use crate::sim::team::Team;

/// Every level's kinds, stencil, `x`, fluid list, spans, bends and solid neighbourhoods.
fn levels_of(mg: &Multigrid) -> Vec<String> {
    mg.levels[..mg.depth()]
        .iter()
        .map(|l| {
            let x: Vec<u32> = l.x.iter().map(|v| v.to_bits()).collect();
            let d: Vec<u32> = l
                .diag
                .iter()
                .chain(&l.inv_diag)
                .map(|v| v.to_bits())
                .collect();
            format!(
                "{}x{} {:?} {d:?} {x:?} {:?} {:?} {} {:?} {:?}",
                l.nx, l.ny, l.kind, l.cells, l.spans, l.span_cells, l.bends, l.near_solid
            )
        })
        .collect()
}

#[test]
fn the_levels_built_in_bands_on_a_team_are_the_levels_built_whole() {
    let (nx, ny) = (260, 200);
    // A solid block, air pockets inside the water and a fluid cell walled in.
    let walls = [140 + 80 * nx, 142 + 80 * nx, 141 + 79 * nx, 141 + 81 * nx];
    let (mut system, mut types) = obstructed_pool(nx, ny, &walls);
    // Fluid with an equation on the grid's ring, which the level keeps solid.
    for c in [5, nx - 1 + 70 * nx] {
        types[c] = CellType::Fluid;
        (system.diag[c], system.inv_diag[c]) = (1.0, 1.0);
    }
    let fluid = fluid_of(&system);
    assert!(fluid.len() >= BUILD_PARALLEL_FLUID, "{} cells", fluid.len());
    let mut whole = Multigrid::default();
    whole.build(&system, &types, &fluid, ny);
    assert!(whole.depth() >= 4, "{} levels", whole.depth());
    assert_eq!(whole.levels[0].kind[141 + 80 * nx], SOLID, "walled in");
    assert_eq!(whole.levels[0].kind[5], SOLID, "on the ring");
    let want = levels_of(&whole);
    for threads in [2, 3] {
        let team = Team::new(threads);
        // Built first for other water, with its vectors dirtied as a V-cycle leaves them.
        let (shallow, shallow_types) = pool(nx, ny, 60);
        let mut banded = Multigrid::default();
        banded.build_on(&shallow, &shallow_types, &fluid_of(&shallow), ny, &team);
        banded.levels[0].x.fill(7.0);
        banded.build_on(&system, &types, &fluid, ny, &team);
        assert!(
            levels_of(&banded) == want,
            "{threads} threads differ from one"
        );
    }
}

#[test]
fn every_level_counts_its_open_neighbours_and_lists_its_fluid_in_row_spans() {
    let (nx, ny) = (97, 71);
    let (mut system, mut types) = pool(nx, ny, 50);
    // A solid block, a walled-in fluid cell beside it and scattered air inside the water.
    for j in 10..22 {
        for i in 30..45 {
            types[i + j * nx] = CellType::Solid;
        }
    }
    types[45 + 30 * nx] = CellType::Solid;
    types[47 + 30 * nx] = CellType::Solid;
    types[46 + 29 * nx] = CellType::Solid;
    types[46 + 31 * nx] = CellType::Solid;
    for k in 0..25 {
        types[(7 + k * 13) % (nx - 2) + 1 + (5 + k % 40) * nx] = CellType::Air;
    }
    super::super::tests_support::restencil(&mut system, &types);
    assert_eq!(
        system.diag[46 + 30 * nx],
        0.0,
        "the walled-in cell has no equation"
    );
    let mut mg = Multigrid::default();
    mg.build(&system, &types, &fluid_of(&system), ny);
    assert!(mg.depth() >= 3, "{} levels", mg.depth());
    let fine = &mg.levels[0];
    assert_eq!(
        fine.kind[46 + 30 * nx],
        SOLID,
        "a walled-in cell counts as solid"
    );
    for (l, level) in mg.levels[..mg.depth()].iter().enumerate() {
        let nx = level.nx;
        let mut cells = Vec::new();
        for c in 0..level.kind.len() {
            let (i, j) = (c % nx, c / nx);
            let inner = i > 0 && j > 0 && i + 1 < nx && j + 1 < level.ny;
            if level.kind[c] != FLUID {
                assert_eq!(
                    (level.diag[c], level.inv_diag[c]),
                    (0.0, 0.0),
                    "level {l} cell {c}"
                );
                continue;
            }
            assert!(inner, "level {l}: fluid on the ring at {c}");
            cells.push(c as u32);
            let open = |k: usize| (level.kind[k] != SOLID) as u32 as f32;
            let count = open(c - 1) + open(c + 1) + open(c - nx) + open(c + nx);
            if l == 0 {
                // The finest level is the system itself.
                assert_eq!(level.diag[c], system.diag[c], "level 0 cell {c}");
            } else {
                assert_eq!(level.diag[c], count, "level {l} cell {c}");
            }
            assert!(count > 0.0, "level {l}: fluid cell {c} is walled in");
            assert_eq!(level.inv_diag[c], 1.0 / level.diag[c], "level {l} cell {c}");
        }
        assert_eq!(level.cells, cells, "level {l}: fluid list");
        // Each row's span runs from its first fluid cell to just past its last.
        let mut span_cells = 0;
        for (j, &[lo, hi]) in level.spans.iter().enumerate() {
            let row: Vec<usize> = cells
                .iter()
                .map(|&c| c as usize)
                .filter(|c| c / nx == j)
                .map(|c| c % nx)
                .collect();
            let want = match (row.first(), row.last()) {
                (Some(&a), Some(&b)) => [a as u32, b as u32 + 1],
                _ => [lo, lo],
            };
            assert_eq!([lo, hi], want, "level {l} row {j}");
            span_cells += (hi - lo) as usize;
        }
        assert_eq!(level.span_cells, span_cells, "level {l}");
    }
}
