//! Building a [`SceneSpec`]: every value checked against its key, then the walls, bodies and
//! water laid out on the grid the resolution gives (or a snapshot's particles restored).

use super::*;

impl SceneSpec {
    /// Checks every value; the scene at `resolution` (the spec's own when `None`).
    pub fn build(&self, resolution: Option<u32>) -> Result<Scene, SceneError> {
        let res = resolution.unwrap_or(self.resolution);
        let key = if resolution.is_some() {
            "resolution (asked)"
        } else {
            "resolution"
        };
        if !(MIN_RESOLUTION..=MAX_RESOLUTION).contains(&res) {
            return fail(
                key,
                format!("{res} must lie in [{MIN_RESOLUTION}, {MAX_RESOLUTION}] cells"),
            );
        }
        for (axis, v) in [("size.x", self.size.x), ("size.y", self.size.y)] {
            if !(v.is_finite() && (0.05..=100.0).contains(&v)) {
                return fail(axis, format!("{v} m must lie in [0.05, 100]"));
            }
        }
        let layout = self.grid_at(res);
        let (nx, ny) = layout.cells;
        if nx < 3 || ny < 3 || nx.saturating_mul(ny) > MAX_CELLS {
            return fail(
                "size",
                format!(
                    "at resolution {res} the grid would be {nx} × {ny} cells (at least 3 × 3, at most {MAX_CELLS} in all)"
                ),
            );
        }
        let g = self.gravity;
        if !(g.is_finite() && (0.0..=100.0).contains(&g)) {
            return fail("gravity", format!("{g} m/s² must lie in [0, 100]"));
        }
        let d = self.separation_distance;
        let (lo, hi) = (
            crate::sim::params::MIN_SEPARATION_DISTANCE,
            crate::sim::params::MAX_SEPARATION_DISTANCE,
        );
        if !(d.is_finite() && (lo..=hi).contains(&d)) {
            return fail(
                "separation_distance",
                format!("{d} diameters must lie in [{lo}, {hi}]"),
            );
        }
        if let Some(s) = &self.slosh {
            s.validate().map_err(|e| SceneError {
                key: format!("slosh.{}", e.field.trim_start_matches("slosh_")),
                reason: e.reason,
            })?;
        }
        let h = layout.cell_size;
        let r = RADIUS_PER_CELL * h;
        let walls = self.build_walls(&layout, res)?;
        let obstacles = self.build_bodies(&layout)?;
        let mut scene = Scene {
            name: self.name.clone(),
            resolution: res,
            cells: layout.cells,
            cell_size: h,
            particle_radius: r,
            positions: Vec::new(),
            velocities: Vec::new(),
            affine: Vec::new(),
            pressure: Vec::new(),
            flow: Flow::default(),
            time: 0.0,
            steps: 0,
            obstacles,
            walls,
            params: FluidParams {
                gravity: Vec2::new(0.0, -self.gravity),
                sub_cell_surface: self.sub_cell_surface,
                cut_solid_faces: self.cut_solid_faces,
                transfer: self.transfer,
                advection: self.advection,
                separation_distance: self.separation_distance,
                ..FluidParams::default()
            },
            dt: 1.0 / 60.0,
            slosh: self.slosh,
        };
        match &self.snapshot {
            Some(snap) => self.restore(snap, &mut scene)?,
            None => self.fill_water(&layout, &mut scene)?,
        }
        Ok(scene)
    }

    fn build_walls(&self, layout: &GridLayout, res: u32) -> Result<Walls, SceneError> {
        let (nx, ny) = layout.cells;
        let mut walls = Walls::new(nx, ny, layout.cell_size);
        for (k, &(min, max)) in self.walls.iter().enumerate() {
            finite(&format!("walls[{k}].min"), min)?;
            finite(&format!("walls[{k}].max"), max)?;
            walls.fill_box(min + layout.origin, max + layout.origin, true);
        }
        let painted = &self.painted;
        if painted.cells.is_empty() {
            return Ok(walls);
        }
        if !(MIN_RESOLUTION..=MAX_RESOLUTION).contains(&painted.resolution) {
            return fail(
                "painted.resolution",
                format!(
                    "{} must lie in [{MIN_RESOLUTION}, {MAX_RESOLUTION}]",
                    painted.resolution
                ),
            );
        }
        let at = self.grid_at(painted.resolution);
        let mut source = Walls::new(at.cells.0, at.cells.1, at.cell_size);
        for (k, &(i, j)) in painted.cells.iter().enumerate() {
            let (i, j) = (i as usize, j as usize);
            if i == 0 || j == 0 || i + 1 >= at.cells.0 || j + 1 >= at.cells.1 {
                return fail(
                    format!("painted.cells[{k}]"),
                    format!(
                        "({i}, {j}) is not inside the tank's walls at resolution {} (cells 1..{} × 1..{})",
                        painted.resolution,
                        at.cells.0 - 2,
                        at.cells.1 - 2
                    ),
                );
            }
            source.set(i, j, true);
        }
        let moved = if painted.resolution == res {
            source
        } else {
            source.resample(nx, ny, layout.cell_size, layout.origin - at.origin)
        };
        for (c, w) in walls.cells.iter_mut().zip(&moved.cells) {
            *c |= *w;
        }
        walls.count = walls.cells.iter().filter(|&&c| c).count();
        Ok(walls)
    }

    fn build_bodies(&self, layout: &GridLayout) -> Result<Vec<Obstacle>, SceneError> {
        let half = 0.5 * self.size.min_element();
        self.bodies
            .iter()
            .enumerate()
            .map(|(k, b)| {
                finite(&format!("bodies[{k}].centre"), b.centre)?;
                finite(&format!("bodies[{k}].velocity"), b.velocity)?;
                if !(b.radius.is_finite() && b.radius > 0.0 && b.radius <= half) {
                    return fail(
                        format!("bodies[{k}].radius"),
                        format!("{} m must lie in (0, {half}] (half the tank)", b.radius),
                    );
                }
                if let BodyKind::Free { density } = b.kind
                    && !(density.is_finite() && (1.0..=100_000.0).contains(&density))
                {
                    return fail(
                        format!("bodies[{k}].density"),
                        format!("{density} kg/m³ must lie in [1, 100000]"),
                    );
                }
                Ok(Obstacle {
                    position: b.centre + layout.origin,
                    velocity: b.velocity,
                    radius: b.radius,
                    kind: b.kind,
                })
            })
            .collect()
    }

    fn fill_water(&self, layout: &GridLayout, scene: &mut Scene) -> Result<(), SceneError> {
        let (h, r) = (scene.cell_size, scene.particle_radius);
        let lo = Vec2::splat(h);
        let hi = Vec2::new(layout.cells.0 as f32 - 1.0, layout.cells.1 as f32 - 1.0) * h;
        let per_particle = 2.0 * 3f32.sqrt() * r * r;
        let mut estimate = 0.0f64;
        for (k, b) in self.water.iter().enumerate() {
            finite(&format!("water[{k}].min"), b.min)?;
            finite(&format!("water[{k}].max"), b.max)?;
            if !(b.min.x < b.max.x && b.min.y < b.max.y) {
                return fail(
                    format!("water[{k}]"),
                    format!(
                        "min ({}, {}) must lie below and left of max ({}, {})",
                        b.min.x, b.min.y, b.max.x, b.max.y
                    ),
                );
            }
            let a = (b.min + layout.origin).max(lo);
            let c = (b.max + layout.origin).min(hi);
            estimate += ((c - a).max(Vec2::ZERO).element_product() / per_particle) as f64;
        }
        if estimate > MAX_SCENE_PARTICLES as f64 {
            return fail(
                "water",
                format!(
                    "about {estimate:.0} particles at resolution {} (at most {MAX_SCENE_PARTICLES})",
                    scene.resolution
                ),
            );
        }
        for b in &self.water {
            let min = b.min + layout.origin;
            let max = b.max + layout.origin;
            let block = match b.packing {
                Packing::Hex => hex_block(min.max(lo), max.min(hi), r),
                Packing::Muller => muller_block(min, max, h, r),
            };
            let walls = &scene.walls;
            scene
                .positions
                .extend(block.into_iter().filter(|&p| !walls.contains(p)));
        }
        scene.velocities = vec![Vec2::ZERO; scene.positions.len()];
        scene.affine = vec![Mat2::ZERO; scene.positions.len()];
        Ok(())
    }

    fn restore(&self, snap: &ParticleSnapshot, scene: &mut Scene) -> Result<(), SceneError> {
        if snap.resolution != scene.resolution {
            return fail(
                "snapshot.resolution",
                format!(
                    "the particles were saved at resolution {}; they cannot resume at {}",
                    snap.resolution, scene.resolution
                ),
            );
        }
        let n = snap.positions.len();
        if snap.velocities.len() != n {
            return fail(
                "snapshot.velocities",
                format!("{} values for {n} positions", snap.velocities.len()),
            );
        }
        if !(snap.affine.is_empty() || snap.affine.len() == n) {
            return fail(
                "snapshot.affine",
                format!("{} values for {n} positions (or none)", snap.affine.len()),
            );
        }
        let cells = scene.cells.0 * scene.cells.1;
        if !(snap.pressure.is_empty() || snap.pressure.len() == cells) {
            return fail(
                "snapshot.pressure",
                format!("{} values for {cells} cells (or none)", snap.pressure.len()),
            );
        }
        if n > MAX_SCENE_PARTICLES {
            return fail(
                "snapshot.positions",
                format!("{n} particles (at most {MAX_SCENE_PARTICLES})"),
            );
        }
        let h = scene.cell_size;
        let (lo, hi) = (
            Vec2::splat(h),
            Vec2::new(scene.cells.0 as f32 - 1.0, scene.cells.1 as f32 - 1.0) * h,
        );
        for (k, (p, v)) in snap.positions.iter().zip(&snap.velocities).enumerate() {
            if !(p.is_finite() && p.cmpge(lo).all() && p.cmple(hi).all()) {
                return fail(
                    format!("snapshot.positions[{k}]"),
                    format!("({}, {}) is not inside the tank", p.x, p.y),
                );
            }
            if !v.is_finite() {
                return fail(
                    format!("snapshot.velocities[{k}]"),
                    format!("({}, {}) is not finite", v.x, v.y),
                );
            }
        }
        if let Some(k) = snap.affine.iter().position(|m| !m.is_finite()) {
            return fail(format!("snapshot.affine[{k}]"), "not finite");
        }
        if let Some(k) = snap.pressure.iter().position(|p| !p.is_finite()) {
            return fail(format!("snapshot.pressure[{k}]"), "not finite");
        }
        let flow = &snap.flow;
        let lengths = [flow.u.len(), flow.v.len(), flow.known.len()];
        if !(lengths == [0; 3] || lengths == [cells; 3]) {
            return fail(
                "snapshot.flow",
                format!(
                    "{} u, {} v and {} known values for {cells} cells (or none)",
                    lengths[0], lengths[1], lengths[2]
                ),
            );
        }
        if let Some(k) = flow.u.iter().chain(&flow.v).position(|x| !x.is_finite()) {
            return fail(format!("snapshot.flow value {k}"), "not finite");
        }
        if let Some(k) = flow.known.iter().position(|&b| b > 3) {
            return fail(
                format!("snapshot.flow.known[{k}]"),
                "not one of 0, 1, 2 or 3",
            );
        }
        scene.positions = snap.positions.clone();
        scene.velocities = snap.velocities.clone();
        scene.affine = if snap.affine.is_empty() {
            vec![Mat2::ZERO; n]
        } else {
            snap.affine.clone()
        };
        scene.pressure = snap.pressure.clone();
        scene.flow = snap.flow.clone();
        scene.time = snap.time.max(0.0);
        scene.steps = snap.steps;
        Ok(())
    }
}

/// Müller #18's water block in the box `[min, max]` (see [`Packing::Muller`]).
pub fn muller_block(min: Vec2, max: Vec2, h: f32, r: f32) -> Vec<Vec2> {
    let (dx, dy) = (2.0 * r, 3f32.sqrt() * r);
    let size = max - min;
    let num_x = ((size.x - 2.0 * h - 2.0 * r) / dx).floor().max(0.0) as usize;
    let num_y = ((size.y - 2.0 * h - 2.0 * r) / dy).floor().max(0.0) as usize;
    let mut out = Vec::with_capacity(num_x * num_y);
    for i in 0..num_x {
        for j in 0..num_y {
            let offset = if j % 2 == 0 { 0.0 } else { r };
            out.push(min + Vec2::new(h + r + dx * i as f32 + offset, h + r + dy * j as f32));
        }
    }
    out
}
