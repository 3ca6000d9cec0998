//! Fractional solid faces: an obstacle is a circle to the pressure solve, not a staircase.
//!
//! Batty, Bertails & Bridson, *A fast variational framework for accurate solid-fluid coupling*
//! (SIGGRAPH 2007): the pressure projection minimises the kinetic energy of the flow, and each
//! face's share of that energy is weighted by the share of the face that lies in the fluid. On
//! the MAC grid that gives the usual 5-point Poisson system with every face's coefficient
//! multiplied by its open share `w` (Bridson, *Fluid Simulation for Computer Graphics*, 2nd ed.,
//! §5.5), and a divergence whose flux through a face is `w·u + (1 − w)·u_solid`. A face that an
//! obstacle covers halfway then passes half the flow, where the voxelised grid (a cell is solid
//! when its centre is inside) either blocks it whole or not at all; so a disk that moves by a
//! tenth of a cell changes the system by a tenth of a cell's worth, not by a cell switching
//! from fluid to solid or back.
//!
//! On the grid:
//! - a cell is **solid** only where an obstacle covers it whole (its four corners inside);
//! - the other cells whose centre lies inside the circle or within a cell of it make its **rim**
//!   ([`super::CutFaces::cells`]). Particles keep a radius from the obstacle, so the splat
//!   seldom marks those inside and often misses those just outside, and as air they would put a
//!   free surface (`p = 0`) inside the water, through which the obstacle's push escapes. Rim
//!   cells take the type of the water around them instead ([`wet_cut_cells`]), the liquid
//!   extended into the solid as Bridson does;
//! - the open share of every face between two non-solid cells is the length of the face outside
//!   the obstacles, found exactly for a circle from its chord on the face's line; shares below
//!   [`MIN_OPEN`] count as closed. Faces that touch a solid cell stay as they were (the solid's
//!   velocity on the face, no coefficient).
//!
//! Only obstacles moved by hand or fixed are cut. Free bodies ([`super::BodyKind::Free`]) stay
//! voxelised: the pressure force on them ([`super::bodies`]) is summed over their solid cells'
//! faces. Where two obstacles cut one face their covered lengths add (clamped at the face), which
//! is exact unless they overlap on it.

use super::MacGrid;
use super::grid::cells_in_boxes;
use glam::Vec2;

/// Open share below which a face counts as closed: a sliver of a face would give its cell a
/// coefficient of almost nothing and the system a condition number to match.
pub const MIN_OPEN: f32 = 0.01;

/// How far beyond an obstacle, in cells, a cell centre makes the cell one of its rim cells.
/// With the rim only the cells whose centre the disk holds, a disk started under still water
/// (`tests.rs`) set up a flow whose energy jumped by up to 65% from step to step at res 50, as
/// the voxelised disk's does: empty cells just outside it were free surface now and then.
pub const RIM_CELLS: f32 = 1.0;

/// Starts a sub-step's cut faces: every face open, no rim cells. Vectors are allocated on the
/// first call and reused; after that only the last sub-step's boxes are opened again.
pub fn reset(grid: &mut MacGrid) {
    let (n, nx) = (grid.len(), grid.nx);
    let k = &mut grid.cut;
    if k.open_u.len() == n {
        let boxes = std::mem::take(&mut k.boxes);
        for c in cells_in_boxes(&boxes, nx) {
            (k.open_u[c], k.open_v[c], k.solid_u[c], k.solid_v[c]) = (1.0, 1.0, 0.0, 0.0);
        }
    } else {
        for (v, value) in [
            (&mut k.open_u, 1.0),
            (&mut k.open_v, 1.0),
            (&mut k.solid_u, 0.0),
            (&mut k.solid_v, 0.0),
        ] {
            v.clear();
            v.resize(n, value);
        }
    }
    k.boxes.clear();
    k.cells.clear();
}

/// Drops the cut faces: the obstacles are voxelised again.
pub fn clear(grid: &mut MacGrid) {
    let k = &mut grid.cut;
    for v in [&mut k.open_u, &mut k.open_v, &mut k.solid_u, &mut k.solid_v] {
        v.clear();
    }
    k.cells.clear();
    k.boxes.clear();
}

/// Length of `[lo, hi]` covered by the circle of `radius` whose centre sits `across` from the
/// segment's line and at `along` on it.
#[inline]
fn covered(lo: f32, hi: f32, across: f32, along: f32, radius: f32) -> f32 {
    let h2 = radius * radius - across * across;
    if h2 <= 0.0 {
        return 0.0;
    }
    let half = h2.sqrt();
    ((along + half).min(hi) - (along - half).max(lo)).max(0.0)
}

/// Cuts the faces of the circle at `center` of `radius`, moving at `velocity`: cells it covers
/// whole become solid with its velocity, the others whose centre lies within a cell of it become
/// its rim cells, and every interior face it crosses loses the covered share of its length. [`reset`] first;
/// [`finish`] once every obstacle is in.
pub fn cut_circle(grid: &mut MacGrid, center: Vec2, radius: f32, velocity: Vec2) {
    if !grid.cut.active() {
        reset(grid);
    }
    let (nx, ny, h) = (grid.nx, grid.ny, grid.cell_size);
    let inv = grid.inv_cell_size;
    // Interior cells the box of the circle and its rim (a cell beyond it) touches.
    let rim = radius + RIM_CELLS * h;
    let cell_lo = |x: f32| (x * inv).floor().max(1.0) as usize;
    let (i0, j0) = (cell_lo(center.x - rim), cell_lo(center.y - rim));
    let i1 = (((center.x + rim) * inv).floor() as isize).min(nx as isize - 2);
    let j1 = (((center.y + rim) * inv).floor() as isize).min(ny as isize - 2);
    if i1 < i0 as isize || j1 < j0 as isize {
        return;
    }
    let (i1, j1) = (i1 as usize, j1 as usize);
    // With the right column's and top row's far faces, which belong to the cells beyond.
    grid.cut.boxes.push([i0, j0, i1 + 2, j1 + 2]);
    let r2 = radius * radius;
    let inside = |p: Vec2| p.distance_squared(center) < r2;
    let in_rim = |p: Vec2| p.distance_squared(center) < rim * rim;
    for j in j0..=j1 {
        for i in i0..=i1 {
            let c = i + j * nx;
            let corner = Vec2::new(i as f32, j as f32) * h;
            let whole = [(0.0, 0.0), (h, 0.0), (0.0, h), (h, h)]
                .iter()
                .all(|&(dx, dy)| inside(corner + Vec2::new(dx, dy)));
            if whole {
                grid.solid[c] = true;
                grid.solid_velocity[c] = velocity;
            } else if in_rim(corner + Vec2::splat(0.5 * h)) {
                grid.cut.cells.push(c as u32);
            }
            // The cell's left and bottom faces; the right and top ones of the box's last
            // column and row below.
            let circle = (center, radius);
            cut_face(grid, (i, j), circle, velocity, true);
            cut_face(grid, (i, j), circle, velocity, false);
            if i == i1 && i + 1 < nx {
                cut_face(grid, (i + 1, j), circle, velocity, true);
            }
            if j == j1 && j + 1 < ny {
                cut_face(grid, (i, j + 1), circle, velocity, false);
            }
        }
    }
}

/// A face of cell `(i, j)` loses what the circle covers of it: its `u` face (at `x = i·h`)
/// when `vertical`, else its `v` face (at `y = j·h`).
fn cut_face(
    grid: &mut MacGrid,
    (i, j): (usize, usize),
    circle: (Vec2, f32),
    v: Vec2,
    vertical: bool,
) {
    let (center, radius) = circle;
    let h = grid.cell_size;
    let corner = Vec2::new(i as f32, j as f32) * h;
    // The face's line, where it starts along it, and the obstacle's velocity across it.
    let (line, start, axis) = if vertical {
        (corner.x - center.x, corner.y, 0)
    } else {
        (corner.y - center.y, corner.x, 1)
    };
    let share = covered(start, start + h, line, center[1 - axis], radius) / h;
    if share > 0.0 {
        let f = i + j * grid.nx;
        let k = &mut grid.cut;
        let (open, solid) = if vertical {
            (&mut k.open_u, &mut k.solid_u)
        } else {
            (&mut k.open_v, &mut k.solid_v)
        };
        open[f] = (open[f] - share).max(0.0);
        solid[f] = v[axis];
    }
}

/// Settles the cut faces once every solid is marked: faces touching a solid cell go back to
/// whole (the solid's velocity is set on the face itself), slivers below [`MIN_OPEN`] close,
/// and cut cells that another solid covered, or listed twice, are dropped.
pub fn finish(grid: &mut MacGrid) {
    if !grid.cut.active() {
        return;
    }
    let nx = grid.nx;
    let solid = &grid.solid;
    let k = &mut grid.cut;
    let boxes = std::mem::take(&mut k.boxes);
    for c in cells_in_boxes(&boxes, nx) {
        if k.open_u[c] < 1.0 {
            let touches = solid[c] || c % nx == 0 || solid[c - 1];
            if touches {
                (k.open_u[c], k.solid_u[c]) = (1.0, 0.0);
            } else if k.open_u[c] < MIN_OPEN {
                k.open_u[c] = 0.0;
            }
        }
        if k.open_v[c] < 1.0 {
            let touches = solid[c] || c < nx || solid[c - nx];
            if touches {
                (k.open_v[c], k.solid_v[c]) = (1.0, 0.0);
            } else if k.open_v[c] < MIN_OPEN {
                k.open_v[c] = 0.0;
            }
        }
    }
    k.boxes = boxes;
    k.cells.sort_unstable();
    k.cells.dedup();
    k.cells.retain(|&c| !solid[c as usize]);
}

/// Makes fluid every rim cell that is air, opens onto the water through a face that is not
/// closed (directly or through other rim cells), and opens onto no air beyond the rim: the water
/// around an obstacle reaches into the cells its rim cuts, and into the cells beside it that no
/// particle centre happened to fall in.
///
/// Left as air, such cells are a free surface (`p = 0`) inside the water, through which the
/// obstacle's push escapes. A rim cell open to air beyond the rim (where the obstacle breaks the
/// surface, or the cavity behind a fast one) stays air: with a disk dragged at 0.5 m/s under
/// still water, 0.4 cells a step within one and a half cells of it are air at res 50 (1.7 at
/// res 100; round the voxelised disk 0 and 0.3). The pass repeats until no rim cell changes,
/// which gives the same cells in any order (whether a cell may turn depends only on cells
/// outside the rim, which do not change).
pub fn wet_cut_cells(grid: &mut MacGrid) {
    use super::CellType::{Air, Fluid};
    let nx = grid.nx;
    let k = &grid.cut;
    let t = &mut grid.cell_type;
    let in_rim = |c: usize| k.cells.binary_search(&(c as u32)).is_ok();
    loop {
        let mut changed = false;
        for &c in &k.cells {
            let c = c as usize;
            if t[c] != Air {
                continue;
            }
            let through = [
                (c - 1, k.open_u[c]),
                (c + 1, k.open_u[c + 1]),
                (c - nx, k.open_v[c]),
                (c + nx, k.open_v[c + nx]),
            ];
            let open = through.iter().filter(|&&(_, w)| w > 0.0);
            let mut wet = false;
            let mut dry = false;
            for &(n, _) in open {
                wet |= t[n] == Fluid;
                dry |= t[n] == Air && !in_rim(n);
            }
            if wet && !dry {
                t[c] = Fluid;
                changed = true;
            }
        }
        if !changed {
            return;
        }
    }
}

#[cfg(test)]
mod tests;
