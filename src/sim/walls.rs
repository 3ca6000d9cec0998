//! Walls the user builds: solid cells that stay put, drawn as boxes or painted with the mouse.
//!
//! The tank's border ring is always solid ([`MacGrid`](super::MacGrid)); [`Walls`] adds the
//! user's cells inside it. To the grid they are solid cells at rest, like the border: the faces
//! around them carry zero velocity and the projection sees a staircase wall (Bridson, *Fluid
//! Simulation for Computer Graphics*, ch. 5). To the particles they are boxes a centre may come
//! no closer to than one particle radius: each axis is clamped against its wall neighbours,
//! convex corners push radially, and a centre found inside a wall cell moves to the nearest free
//! point within [`SEARCH_CELLS`] cells (further than that it is counted as unresolved, never
//! teleported through the wall).
//!
//! A particle's path through a wall is detected on the segment from where it started the
//! sub-step to where it ends up ([`Walls::crossed`]): a path that runs through the middle band of
//! a wall cell went through it, whether the step carried it there or the push-out would.

use glam::Vec2;

/// How far, in cells, a centre inside a wall cell is searched out of.
pub const SEARCH_CELLS: isize = 2;

/// The user's solid cells on a grid of `nx × ny` cells of `cell_size` (the border ring excluded).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Walls {
    /// Cells across (the grid's, border included).
    pub nx: usize,
    /// Cells up.
    pub ny: usize,
    /// Cell size, m.
    pub cell_size: f32,
    /// One flag per cell, `i + j·nx`: whether the user made it solid.
    pub cells: Vec<bool>,
    /// Number of solid cells.
    pub count: usize,
    /// Counts the changes, so a drawing of the walls knows when to redraw.
    pub version: u64,
}

impl Walls {
    /// No walls on a grid of `nx × ny` cells of `cell_size`.
    pub fn new(nx: usize, ny: usize, cell_size: f32) -> Self {
        Self {
            nx,
            ny,
            cell_size,
            cells: vec![false; nx * ny],
            count: 0,
            version: 0,
        }
    }

    /// Whether there is any wall at all (most scenes have none, and skip every check).
    #[inline]
    pub fn any(&self) -> bool {
        self.count > 0
    }

    /// Whether cell `(i, j)` is a user wall (cells off the grid are not).
    #[inline]
    pub fn is_wall(&self, i: isize, j: isize) -> bool {
        i >= 0
            && j >= 0
            && (i as usize) < self.nx
            && (j as usize) < self.ny
            && self.cells[i as usize + j as usize * self.nx]
    }

    /// The cell containing `p`.
    #[inline]
    pub fn cell_of(&self, p: Vec2) -> (isize, isize) {
        let f = p / self.cell_size;
        (f.x.floor() as isize, f.y.floor() as isize)
    }

    /// Whether `p` lies inside a wall cell.
    #[inline]
    pub fn contains(&self, p: Vec2) -> bool {
        let (i, j) = self.cell_of(p);
        self.is_wall(i, j)
    }

    /// Sets cell `(i, j)`; only interior cells (inside the border ring) can change. Returns
    /// whether it changed.
    pub fn set(&mut self, i: usize, j: usize, solid: bool) -> bool {
        if i == 0 || j == 0 || i + 1 >= self.nx || j + 1 >= self.ny {
            return false;
        }
        let c = i + j * self.nx;
        if self.cells[c] == solid {
            return false;
        }
        self.cells[c] = solid;
        self.version += 1;
        if solid {
            self.count += 1;
        } else {
            self.count -= 1;
        }
        true
    }

    /// Every interior cell whose centre lies within `radius` of `centre` (and the cell containing
    /// `centre`), set to `solid`. Returns the cells that changed.
    pub fn paint_disc(&mut self, centre: Vec2, radius: f32, solid: bool) -> Vec<(usize, usize)> {
        let h = self.cell_size;
        let reach = radius.max(0.0);
        let lo = ((centre - reach) / h).floor();
        let hi = ((centre + reach) / h).floor();
        let mut changed = Vec::new();
        if !(lo.is_finite() && hi.is_finite()) {
            return changed;
        }
        let own = self.cell_of(centre);
        for j in (lo.y as isize).max(1)..=(hi.y as isize).min(self.ny as isize - 2) {
            for i in (lo.x as isize).max(1)..=(hi.x as isize).min(self.nx as isize - 2) {
                let c = (Vec2::new(i as f32, j as f32) + 0.5) * h;
                if (c.distance(centre) <= reach || (i, j) == own)
                    && self.set(i as usize, j as usize, solid)
                {
                    changed.push((i as usize, j as usize));
                }
            }
        }
        changed
    }

    /// Every interior cell whose centre lies in the box `[min, max]`, set to `solid`. Returns the
    /// cells that changed.
    pub fn fill_box(&mut self, min: Vec2, max: Vec2, solid: bool) -> Vec<(usize, usize)> {
        let h = self.cell_size;
        let (lo, hi) = (min.min(max), min.max(max));
        let mut changed = Vec::new();
        if !(lo.is_finite() && hi.is_finite()) {
            return changed;
        }
        let first = (lo / h - 0.5).ceil();
        let last = (hi / h - 0.5).floor();
        for j in (first.y as isize).max(1)..=(last.y as isize).min(self.ny as isize - 2) {
            for i in (first.x as isize).max(1)..=(last.x as isize).min(self.nx as isize - 2) {
                if self.set(i as usize, j as usize, solid) {
                    changed.push((i as usize, j as usize));
                }
            }
        }
        changed
    }

    /// Whether any wall cell lies in the cells spanned by the box `[a, b]` grown by one cell.
    #[inline]
    pub fn near(&self, a: Vec2, b: Vec2) -> bool {
        let (i0, j0) = self.cell_of(a.min(b));
        let (i1, j1) = self.cell_of(a.max(b));
        (j0 - 1..=j1 + 1).any(|j| (i0 - 1..=i1 + 1).any(|i| self.is_wall(i, j)))
    }

    /// Whether the segment `a → b` passes through the middle of a wall cell: more than `margin`
    /// from every side of it (so a particle sliding along a wall or round a corner does not
    /// count). A segment that starts inside a wall is not counted here: the last correction
    /// counted it as unresolved.
    pub fn crossed(&self, a: Vec2, b: Vec2, margin: f32) -> bool {
        if !self.any() || self.contains(a) || !self.near(a, b) {
            return false;
        }
        let h = self.cell_size;
        let margin = margin.clamp(0.0, 0.45 * h);
        let step = (0.5 * (h - 2.0 * margin)).max(0.05 * h);
        let n = ((b - a).length() / step).ceil().min(10_000.0) as usize;
        (1..=n).any(|k| {
            let p = a.lerp(b, k as f32 / n as f32);
            let (i, j) = self.cell_of(p);
            if !self.is_wall(i, j) {
                return false;
            }
            let local = p - Vec2::new(i as f32, j as f32) * h;
            local.min_element() > margin && (Vec2::splat(h) - local).min_element() > margin
        })
    }

    /// Whether `p` lies inside a wall cell by more than `slack` from each of its sides.
    pub fn contains_deeper_than(&self, p: Vec2, slack: f32) -> bool {
        let (i, j) = self.cell_of(p);
        if !self.is_wall(i, j) {
            return false;
        }
        let h = self.cell_size;
        let local = p - Vec2::new(i as f32, j as f32) * h;
        local.min_element() > slack && (Vec2::splat(h) - local).min_element() > slack
    }

    /// Where the path `a → b` is just short of the first wall cell it enters, or `None` if it
    /// enters none (or starts inside one).
    pub fn first_free_before_wall(&self, a: Vec2, b: Vec2) -> Option<Vec2> {
        if self.contains(a) {
            return None;
        }
        let step = 0.1 * self.cell_size;
        let n = ((b - a).length() / step).ceil().min(10_000.0) as usize;
        let mut last = a;
        for k in 1..=n {
            let p = a.lerp(b, k as f32 / n as f32);
            if self.contains(p) {
                return Some(last);
            }
            last = p;
        }
        None
    }

    /// The free point nearest `p` that keeps a particle of `radius` clear of every wall, among
    /// the cells within `search` of `p`'s cell (inside the border ring).
    pub fn nearest_free(&self, p: Vec2, radius: f32, search: isize) -> Option<Vec2> {
        let (ci, cj) = self.cell_of(p);
        let h = self.cell_size;
        let r = radius.clamp(0.0, 0.49 * h);
        let mut best: Option<(f32, Vec2)> = None;
        for j in (cj - search).max(1)..=(cj + search).min(self.ny as isize - 2) {
            for i in (ci - search).max(1)..=(ci + search).min(self.nx as isize - 2) {
                if self.is_wall(i, j) {
                    continue;
                }
                let lo = Vec2::new(i as f32, j as f32) * h;
                let q = self.clear_of_neighbours(p.clamp(lo, lo + h), i, j, r);
                let d = q.distance_squared(p);
                if best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, q));
                }
            }
        }
        best.map(|(_, q)| q)
    }

    /// Where a particle that a new wall buried belongs: the nearest free point at any distance.
    pub fn relocate(&self, p: Vec2, radius: f32) -> Option<Vec2> {
        let far = self.nx.max(self.ny) as isize;
        let mut search = 1;
        loop {
            if let Some(q) = self.nearest_free(p, radius, search) {
                return Some(q);
            }
            if search >= far {
                return None;
            }
            search *= 2;
        }
    }

    /// `p`, in free cell `(i, j)`, moved at least `r` from the faces and corners it shares with
    /// wall cells.
    #[inline]
    fn clear_of_neighbours(&self, mut p: Vec2, i: isize, j: isize, r: f32) -> Vec2 {
        let h = self.cell_size;
        let lo = Vec2::new(i as f32, j as f32) * h;
        let hi = lo + h;
        let (left, right) = (self.is_wall(i - 1, j), self.is_wall(i + 1, j));
        let (down, up) = (self.is_wall(i, j - 1), self.is_wall(i, j + 1));
        if left && p.x < lo.x + r {
            p.x = lo.x + r;
        }
        if right && p.x > hi.x - r {
            p.x = hi.x - r;
        }
        if down && p.y < lo.y + r {
            p.y = lo.y + r;
        }
        if up && p.y > hi.y - r {
            p.y = hi.y - r;
        }
        // Convex corners: a diagonal wall cell whose two shared neighbours are free.
        for (di, dj, side_x, side_y) in [
            (-1, -1, left, down),
            (1, -1, right, down),
            (-1, 1, left, up),
            (1, 1, right, up),
        ] {
            if side_x || side_y || !self.is_wall(i + di, j + dj) {
                continue;
            }
            let corner = Vec2::new(
                if di < 0 { lo.x } else { hi.x },
                if dj < 0 { lo.y } else { hi.y },
            );
            let d = p - corner;
            let dist = d.length();
            if dist < r {
                let n = if dist > 1e-9 {
                    d / dist
                } else {
                    Vec2::new(-di as f32, -dj as f32).normalize()
                };
                p = corner + n * r;
            }
        }
        p
    }

    /// Moves a particle centre of `radius` out of the walls: out of a wall cell it is in (within
    /// [`SEARCH_CELLS`]), then clear of its neighbours. Returns whether it moved.
    pub fn push_out(&self, p: &mut Vec2, radius: f32) -> bool {
        let (mut i, mut j) = self.cell_of(*p);
        if !self.near(*p, *p) {
            return false;
        }
        let before = *p;
        if self.is_wall(i, j) {
            match self.nearest_free(*p, radius, SEARCH_CELLS) {
                Some(q) => *p = q,
                None => return false,
            }
            (i, j) = self.cell_of(*p);
        }
        *p = self.clear_of_neighbours(*p, i, j, radius.clamp(0.0, 0.49 * self.cell_size));
        *p != before
    }

    /// A particle that an obstacle pressed against a wall (so that each push put it back into
    /// the other) moves to the nearest point within [`SEARCH_CELLS`] that is clear of the walls,
    /// of every obstacle and inside `tank` (`(min, max)` of particle centres). Left where it is
    /// when there is none: the caller counts it.
    pub fn escape_squeeze(
        &self,
        p: &mut Vec2,
        obstacles: &[super::Obstacle],
        tank: (Vec2, Vec2),
        radius: f32,
    ) {
        let clear = |q: Vec2| {
            obstacles
                .iter()
                .all(|o| q.distance_squared(o.position) >= (o.radius + radius).powi(2))
        };
        if clear(*p) {
            return;
        }
        let h = self.cell_size;
        let r = radius.clamp(0.0, 0.49 * h);
        let (ci, cj) = self.cell_of(*p);
        let mut best: Option<(f32, Vec2)> = None;
        for j in cj - SEARCH_CELLS..=cj + SEARCH_CELLS {
            for i in ci - SEARCH_CELLS..=ci + SEARCH_CELLS {
                if self.is_wall(i, j) {
                    continue;
                }
                let lo = Vec2::new(i as f32, j as f32) * h + r;
                let hi = lo + (h - 2.0 * r);
                for q in [
                    lo,
                    hi,
                    Vec2::new(lo.x, hi.y),
                    Vec2::new(hi.x, lo.y),
                    (lo + hi) * 0.5,
                ] {
                    let q = self.clear_of_neighbours(q.clamp(tank.0, tank.1), i, j, r);
                    let d = q.distance_squared(*p);
                    if clear(q) && !self.contains(q) && best.is_none_or(|(bd, _)| d < bd) {
                        best = Some((d, q));
                    }
                }
            }
        }
        if let Some((_, q)) = best {
            *p = q;
        }
    }

    /// Pushes a disk of `radius` at `centre` out of every wall cell it overlaps; returns the
    /// total displacement (zero when clear).
    pub fn push_disk_out(&self, centre: &mut Vec2, radius: f32) -> Vec2 {
        let start = *centre;
        if !self.any() {
            return Vec2::ZERO;
        }
        let h = self.cell_size;
        for _ in 0..4 {
            let (i0, j0) = self.cell_of(*centre - radius);
            let (i1, j1) = self.cell_of(*centre + radius);
            let mut push = Vec2::ZERO;
            for j in j0..=j1 {
                for i in i0..=i1 {
                    if !self.is_wall(i, j) {
                        continue;
                    }
                    let lo = Vec2::new(i as f32, j as f32) * h;
                    let closest = centre.clamp(lo, lo + h);
                    let d = *centre - closest;
                    let dist = d.length();
                    if dist >= radius {
                        continue;
                    }
                    let n = if dist > 1e-9 {
                        d / dist
                    } else {
                        // Centre inside the cell: out through the nearest face.
                        let local = *centre - lo;
                        let gaps = [local.x, h - local.x, local.y, h - local.y];
                        let k = (0..4)
                            .min_by(|&a, &b| gaps[a].total_cmp(&gaps[b]))
                            .unwrap_or(0);
                        [-Vec2::X, Vec2::X, -Vec2::Y, Vec2::Y][k] * (1.0 + gaps[k] / h)
                    };
                    let depth = if dist > 1e-9 {
                        radius - dist
                    } else {
                        radius + n.length() * h - h
                    };
                    let n = n.normalize_or_zero();
                    if (n * depth).length_squared() > push.length_squared() {
                        push = n * depth;
                    }
                }
            }
            if push == Vec2::ZERO {
                break;
            }
            *centre += push;
        }
        *centre - start
    }

    /// The same walls on another grid: a cell there is solid if its centre lies in a solid cell
    /// here. `offset` is how far the other grid's world positions sit from this one's for the
    /// same place in the tank (the difference of the two layouts' origins): a point `q` there is
    /// `q − offset` here.
    pub fn resample(&self, nx: usize, ny: usize, cell_size: f32, offset: Vec2) -> Walls {
        let mut out = Walls::new(nx, ny, cell_size);
        if !self.any() {
            return out;
        }
        for j in 1..ny.saturating_sub(1) {
            for i in 1..nx.saturating_sub(1) {
                let centre = (Vec2::new(i as f32, j as f32) + 0.5) * cell_size - offset;
                if self.contains(centre) {
                    out.set(i, j, true);
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests;
