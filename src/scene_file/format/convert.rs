//! Between the file's schema and the core's [`SceneSpec`]: [`parse`] reads a file's text,
//! [`write()`] writes a spec back, and the two `From` conversions map each key to the spec's
//! field and back.

use super::*;

fn v(p: Pair) -> Vec2 {
    Vec2::new(p.0, p.1)
}

fn pair(v: Vec2) -> Pair {
    (v.x, v.y)
}

/// Reads a scene file's text into the core's spec (values checked, not yet built).
pub fn parse(text: &str) -> Result<SceneSpec, FileError> {
    let file: SceneFile = ron::Options::default()
        .from_str(text)
        .map_err(|e| FileError {
            line: e.span.start.line,
            column: e.span.start.col,
            message: e.code.to_string(),
        })?;
    Ok(file.into())
}

/// A spec as scene-file text, with a comment line on top.
pub fn write(spec: &SceneSpec, comment: &str) -> Result<String, String> {
    let file = SceneFile::from(spec);
    let config = ron::ser::PrettyConfig::new()
        .struct_names(false)
        .compact_arrays(true)
        .depth_limit(4);
    let body = ron::ser::to_string_pretty(&file, config).map_err(|e| e.to_string())?;
    let comment: String = comment.lines().map(|l| format!("// {l}\n")).collect();
    Ok(format!("{comment}{body}\n"))
}

impl From<SceneFile> for SceneSpec {
    fn from(f: SceneFile) -> Self {
        SceneSpec {
            name: f.name,
            size: v(f.size),
            layout: match f.layout {
                Layout::Open => TankLayout::Open,
                Layout::Muller => TankLayout::Muller,
            },
            resolution: f.resolution,
            water: f
                .water
                .into_iter()
                .map(|w| WaterBox {
                    min: v(w.min),
                    max: v(w.max),
                    packing: match w.packing {
                        Fill::Hex => Packing::Hex,
                        Fill::Muller => Packing::Muller,
                    },
                })
                .collect(),
            walls: f.walls.into_iter().map(|w| (v(w.min), v(w.max))).collect(),
            painted: PaintedCells {
                resolution: f.painted.resolution,
                cells: f.painted.cells,
            },
            bodies: f
                .bodies
                .into_iter()
                .map(|b| BodySpec {
                    centre: v(b.centre),
                    radius: b.radius,
                    kind: match b.kind {
                        Motion::Static => BodyKind::Static,
                        Motion::Draggable => BodyKind::Draggable,
                        Motion::Free { density } => BodyKind::Free { density },
                    },
                    velocity: v(b.velocity),
                })
                .collect(),
            gravity: f.gravity,
            slosh: f.slosh.map(|s| Slosh {
                mode: match s.mode {
                    SloshShape::Smooth => SloshMode::Smooth,
                    SloshShape::Switch => SloshMode::Switch,
                },
                period: s.period,
                tilt_degrees: s.tilt,
            }),
            sub_cell_surface: f.surface == Surface::SubCell,
            cut_solid_faces: f.solid_faces == SolidFaces::Cut,
            transfer: match f.transfer {
                Transfer::Flip => SimTransfer::Flip,
                Transfer::Apic => SimTransfer::Apic,
            },
            advection: match f.advection {
                Advection::Euler => SimAdvection::Euler,
                Advection::Midpoint => SimAdvection::Midpoint,
            },
            separation_distance: f.separation_distance,
            snapshot: f.snapshot.map(|s| ParticleSnapshot {
                resolution: s.resolution,
                time: s.time,
                steps: s.steps,
                positions: s.positions.into_iter().map(v).collect(),
                velocities: s.velocities.into_iter().map(v).collect(),
                affine: s.affine.iter().map(Mat2::from_cols_array).collect(),
                pressure: s.pressure,
                flow: s.flow.map_or_else(Flow::default, |f| Flow {
                    u: f.u,
                    v: f.v,
                    known: f.known,
                }),
            }),
        }
    }
}

impl From<&SceneSpec> for SceneFile {
    fn from(s: &SceneSpec) -> Self {
        SceneFile {
            name: s.name.clone(),
            size: pair(s.size),
            layout: match s.layout {
                TankLayout::Open => Layout::Open,
                TankLayout::Muller => Layout::Muller,
            },
            resolution: s.resolution,
            water: s
                .water
                .iter()
                .map(|w| Water {
                    min: pair(w.min),
                    max: pair(w.max),
                    packing: match w.packing {
                        Packing::Hex => Fill::Hex,
                        Packing::Muller => Fill::Muller,
                    },
                })
                .collect(),
            walls: s
                .walls
                .iter()
                .map(|&(min, max)| WallBox {
                    min: pair(min),
                    max: pair(max),
                })
                .collect(),
            painted: Painted {
                resolution: s.painted.resolution.max(MIN_RESOLUTION),
                cells: s.painted.cells.clone(),
            },
            bodies: s
                .bodies
                .iter()
                .map(|b| Body {
                    centre: pair(b.centre),
                    radius: b.radius,
                    kind: match b.kind {
                        BodyKind::Static => Motion::Static,
                        BodyKind::Draggable => Motion::Draggable,
                        BodyKind::Free { density } => Motion::Free { density },
                    },
                    velocity: pair(b.velocity),
                })
                .collect(),
            gravity: s.gravity,
            slosh: s.slosh.map(|sl| SloshFile {
                mode: match sl.mode {
                    SloshMode::Smooth => SloshShape::Smooth,
                    SloshMode::Switch => SloshShape::Switch,
                },
                period: sl.period,
                tilt: sl.tilt_degrees,
            }),
            surface: if s.sub_cell_surface {
                Surface::SubCell
            } else {
                Surface::Cell
            },
            solid_faces: if s.cut_solid_faces {
                SolidFaces::Cut
            } else {
                SolidFaces::Voxel
            },
            transfer: match s.transfer {
                SimTransfer::Flip => Transfer::Flip,
                SimTransfer::Apic => Transfer::Apic,
            },
            advection: match s.advection {
                SimAdvection::Euler => Advection::Euler,
                SimAdvection::Midpoint => Advection::Midpoint,
            },
            separation_distance: s.separation_distance,
            snapshot: s.snapshot.as_ref().map(|p| Snapshot {
                resolution: p.resolution,
                time: p.time,
                steps: p.steps,
                positions: p.positions.iter().copied().map(pair).collect(),
                velocities: p.velocities.iter().copied().map(pair).collect(),
                affine: if p.affine.iter().all(|m| *m == Mat2::ZERO) {
                    Vec::new()
                } else {
                    p.affine.iter().map(|m| m.to_cols_array()).collect()
                },
                pressure: p.pressure.clone(),
                flow: (!p.flow.is_empty()).then(|| FlowFile {
                    u: p.flow.u.clone(),
                    v: p.flow.v.clone(),
                    known: p.flow.known.clone(),
                }),
            }),
        }
    }
}
