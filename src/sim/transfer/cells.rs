//! Cell classification: solid, fluid or air for every cell, and the list of fluid cells.
//!
//! The splat ([`super::particles_to_grid`]) marks the cells its particles fall in as it goes;
//! this module holds what comes after, shared with the stand-alone [`classify_cells`]: filling
//! one-cell holes inside the water, which would otherwise be free surface under pressure, and
//! listing the fluid cells in index order for the pressure solve, band by band on the executor.

use super::super::parallel::{Executor, Job, Serial, split_at_bounds};
use super::super::{CellType, MacGrid};
use glam::Vec2;

/// Solid where the grid says solid, fluid where a particle sits, air elsewhere; fills
/// [`MacGrid::fluid_cells`]. ([`super::particles_to_grid`] does the same from the cells its splat
/// marked, without a second pass over the particles.)
pub fn classify_cells(grid: &mut MacGrid, positions: &[Vec2]) {
    reset_cell_types(grid);
    for &p in positions {
        let (i, j) = grid.cell_of(p);
        let c = grid.index(i, j);
        if grid.cell_type[c] == CellType::Air {
            grid.cell_type[c] = CellType::Fluid;
        }
    }
    if grid.cut.active() {
        super::super::cut_faces::wet_cut_cells(grid);
    }
    fill_enclosed_holes(grid);
    collect_fluid_cells(grid);
}

/// Makes fluid every air cell that has no air neighbour and at least three fluid ones: a hole
/// one cell wide inside the water, where no particle centre happened to fall this step.
///
/// Such a cell would be free surface, `p = 0` inside water under pressure, and the water
/// around it would rush in. By a wall it happens every few steps, because the splat there
/// holds fewer particles per cell (the slosh tank's column by its right wall about 60% of the
/// rest density at res 200): the implosions shot single particles at 1–2 m/s out of a flow of
/// 0.2 m/s and tore the surface by that wall. A cell open to the air on any side, or with fluid
/// on fewer than three sides (the end of a slot that water has not reached), stays air.
///
/// A filled cell has no air neighbour, so no other candidate is next to it: the pass gives the
/// same result in any order, and a row may be decided from its neighbours as they stood before
/// it or after. Each stretch of a row is decided branch-free into a buffer and copied back, so
/// the loop runs in vector registers (it scans every cell, about 72,000 at res 200, each
/// sub-step: 107 µs cell by cell with branches).
pub(super) fn fill_enclosed_holes(grid: &mut MacGrid) {
    fill_enclosed_holes_on(grid, &[0, grid.ny], &Serial);
}

/// [`fill_enclosed_holes`] in the bands of rows `rows` on `exec`: each band decides its rows
/// but its first while the bands' first rows stay as they are, then the first rows are decided
/// on the calling thread. The pass gives the same result in any order, so the same as one
/// band.
pub(super) fn fill_enclosed_holes_on(grid: &mut MacGrid, rows: &[usize], exec: &impl Executor) {
    let (nx, ny) = (grid.nx, grid.ny);
    if nx < 3 || ny < 3 {
        return;
    }
    let t = &mut grid.cell_type;
    let bands = rows.len() - 1;
    if bands < 2 || rows.windows(2).any(|w| w[1] < w[0] + 2) {
        for j in 1..ny - 1 {
            fill_row_of(t, nx, j);
        }
        return;
    }
    // Each band as its first row (kept in the first phase) and the rest, its body.
    let mut cuts = Vec::with_capacity(2 * bands + 1);
    for &r in &rows[..bands] {
        cuts.extend([r * nx, (r + 1) * nx]);
    }
    cuts.push(ny * nx);
    let mut pieces = split_at_bounds(t, &cuts).into_iter();
    let (mut firsts, mut bodies) = (Vec::with_capacity(bands), Vec::with_capacity(bands));
    while let (Some(first), Some(body)) = (pieces.next(), pieces.next()) {
        firsts.push(&*first);
        bodies.push(body);
    }
    let firsts = &firsts;
    let jobs: Vec<Job> = bodies
        .into_iter()
        .enumerate()
        .map(|(k, body)| {
            Box::new(move || {
                let body_rows = body.len() / nx;
                for r in 0..body_rows {
                    // Rows 0 and ny − 1 are the tank's walls.
                    if rows[k] + 1 + r > ny - 2 {
                        break;
                    }
                    let (before, rest) = body.split_at_mut(r * nx);
                    let (row, after) = rest.split_at_mut(nx);
                    let below = if r == 0 {
                        firsts[k]
                    } else {
                        &before[(r - 1) * nx..]
                    };
                    let above = if after.is_empty() {
                        firsts[k + 1]
                    } else {
                        &after[..nx]
                    };
                    fill_row(below, row, above);
                }
            }) as Job
        })
        .collect();
    exec.run(jobs);
    for &j in &rows[1..bands] {
        fill_row_of(&mut grid.cell_type, nx, j);
    }
}

/// [`fill_row`] on row `j` of the cell types `t` (`nx` a row), between its neighbours.
fn fill_row_of(t: &mut [CellType], nx: usize, j: usize) {
    let (below, rest) = t.split_at_mut(j * nx);
    let (row, above) = rest.split_at_mut(nx);
    fill_row(&below[(j - 1) * nx..], row, &above[..nx]);
}

/// Fills the enclosed holes among the inner cells of `row`, between the rows `below` and
/// `above` (at least as long): each stretch of cells is decided from the row as it stands
/// into a buffer and copied back.
fn fill_row(below: &[CellType], row: &mut [CellType], above: &[CellType]) {
    const STRETCH: usize = 128;
    let nx = row.len();
    let mut out = [CellType::Air; STRETCH];
    let mut c0 = 1;
    while c0 < nx - 1 {
        let len = (nx - 1 - c0).min(STRETCH);
        {
            let (centre, l, r) = (
                &row[c0..c0 + len],
                &row[c0 - 1..c0 - 1 + len],
                &row[c0 + 1..c0 + 1 + len],
            );
            let (d, u) = (&below[c0..c0 + len], &above[c0..c0 + len]);
            for k in 0..len {
                let fluid = |x: CellType| u8::from(x == CellType::Fluid);
                let air = |x: CellType| x == CellType::Air;
                let wet = fluid(l[k]) + fluid(r[k]) + fluid(d[k]) + fluid(u[k]);
                let open = air(l[k]) | air(r[k]) | air(d[k]) | air(u[k]);
                let fill = air(centre[k]) & (wet >= 3) & !open;
                out[k] = if fill { CellType::Fluid } else { centre[k] };
            }
        }
        row[c0..c0 + len].copy_from_slice(&out[..len]);
        c0 += len;
    }
}

/// Solid where the grid says solid, air elsewhere.
pub(super) fn reset_cell_types(grid: &mut MacGrid) {
    reset_types(&mut grid.cell_type, &grid.solid);
}

/// Solid where `solid` says so, air elsewhere, cell by cell.
pub(super) fn reset_types(types: &mut [CellType], solid: &[bool]) {
    for (t, &s) in types.iter_mut().zip(solid) {
        *t = if s { CellType::Solid } else { CellType::Air };
    }
}

/// Lists the fluid cells in index order.
fn collect_fluid_cells(grid: &mut MacGrid) {
    collect_fluid_cells_on(grid, &mut Vec::new(), &[0, grid.ny], &Serial);
}

/// [`collect_fluid_cells`] in the bands of rows `rows` on `exec`: each band lists its own
/// cells into one of `lists`, and the lists are joined in band order, so the list is the same
/// on any executor.
pub(super) fn collect_fluid_cells_on(
    grid: &mut MacGrid,
    lists: &mut Vec<Vec<u32>>,
    rows: &[usize],
    exec: &impl Executor,
) {
    let nx = grid.nx;
    let bands = rows.len() - 1;
    lists.resize_with(bands, Vec::new);
    let types = &grid.cell_type[..];
    let jobs: Vec<Job> = lists
        .iter_mut()
        .zip(rows.windows(2))
        .map(|(list, w)| {
            let (from, to) = (w[0] * nx, w[1] * nx);
            Box::new(move || {
                list.clear();
                for (k, &t) in types[from..to].iter().enumerate() {
                    if t == CellType::Fluid {
                        list.push((from + k) as u32);
                    }
                }
            }) as Job
        })
        .collect();
    exec.run(jobs);
    grid.fluid_cells.clear();
    for list in lists.iter() {
        grid.fluid_cells.extend_from_slice(list);
    }
}
