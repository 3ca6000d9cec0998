//! Scenes are files: RON read through Bevy's asset server, written back by the panel.
//!
//! The built-in scenes are the files in `assets/scenes/`, compiled into the binary and served
//! by the asset server's `embedded://` source, so `--scene NAME` works from any folder and reads
//! exactly the bytes of `assets/scenes/NAME.ron`. `--scene-file PATH` registers PATH's folder as
//! the `scene-dir://` source before the asset server starts (watched in the sandbox, so an edit
//! reloads the scene), and loads through the same [`SceneFileLoader`]. Both paths run the same
//! parser ([`format::parse`]) and the same builder
//! ([`SceneSpec::build`](crate::sim::SceneSpec::build)).

pub mod format;
mod loader;
pub mod save;

pub use format::{FileError, parse, write};
pub use loader::{
    SCENE_DIR_SOURCE, SceneAsset, SceneDir, SceneFileLoader, SceneLoadError, asset_path, plugin,
    register_scene_dir,
};

use crate::sim::{SceneKind, SceneSpec};

/// The text of the built-in scene `kind` (`assets/scenes/<name>.ron`, compiled in).
pub fn builtin_text(kind: SceneKind) -> &'static str {
    match kind {
        SceneKind::Tank => include_str!("../../assets/scenes/tank.ron"),
        SceneKind::DamBreak => include_str!("../../assets/scenes/dam_break.ron"),
        SceneKind::Still => include_str!("../../assets/scenes/still.ron"),
        SceneKind::Slosh => include_str!("../../assets/scenes/slosh.ron"),
        SceneKind::Float => include_str!("../../assets/scenes/float.ron"),
    }
}

/// The built-in scene `kind`, parsed directly (for the core's benchmarks, which run without an
/// app); the sandbox and `flipbox run` load the same text through the asset server.
pub fn builtin_spec(kind: SceneKind) -> Result<SceneSpec, FileError> {
    parse(builtin_text(kind))
}

/// Reads and builds the scene file at `path` as the asset loader would, for callers that must
/// refuse a broken file before they start (a screenshot or a clip). The message names the file
/// and, for what does not read, the line and column.
pub fn check_file(path: &std::path::Path) -> Result<(), String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let spec = parse(&text).map_err(|e| format!("{}:{e}", path.display()))?;
    spec.build(None)
        .map(|_| ())
        .map_err(|e| format!("{}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::test_scenes;

    #[test]
    fn every_built_in_file_parses_to_the_spec_the_core_tests_use() {
        for kind in SceneKind::ALL {
            let spec = builtin_spec(kind).unwrap_or_else(|e| panic!("{kind}: {e}"));
            assert_eq!(spec, test_scenes::spec(kind), "{kind}");
            assert_eq!(spec.name, kind.name());
        }
    }

    #[test]
    fn tank_file_matches_mullers_demo() {
        let tank = builtin_spec(SceneKind::Tank).unwrap();
        let scene = tank.build(None).unwrap();
        assert_eq!(scene.cells, (180, 101));
        assert_eq!(scene.positions.len(), 25_752);
        let big = tank.build(Some(200)).unwrap();
        assert_eq!(big.positions.len(), 106_908);
        assert_eq!(scene.obstacles.len(), 1);
    }

    #[test]
    fn dam_break_column_is_one_metre_square() {
        let scene = builtin_spec(SceneKind::DamBreak)
            .unwrap()
            .build(Some(50))
            .unwrap();
        let (h, r) = (scene.cell_size, scene.particle_radius);
        let max = scene
            .positions
            .iter()
            .fold(glam::Vec2::ZERO, |m, &p| m.max(p));
        assert!((max.x + r - h - 1.0).abs() < 2.0 * r);
        assert!((max.y + r - h - 1.0).abs() < 2.0 * r);
        assert_eq!(scene.cells, (152, 52));
    }

    #[test]
    fn every_example_scene_parses_and_builds() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/examples");
        let mut n = 0;
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            let text = std::fs::read_to_string(&path).unwrap();
            let spec = parse(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            let scene = spec
                .build(None)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            assert!(!scene.positions.is_empty() && scene.walls.any());
            n += 1;
        }
        assert!(n >= 1);
    }

    #[test]
    fn obstacles_that_cut_faces_are_written_and_read_back() {
        let mut spec = builtin_spec(SceneKind::Tank).unwrap();
        let text = write(&spec, "voxelised").unwrap();
        assert!(
            !text.contains("solid_faces"),
            "the default is left out: {text}"
        );
        spec.cut_solid_faces = true;
        let text = write(&spec, "cut").unwrap();
        assert!(text.contains("solid_faces: Cut"), "{text}");
        assert_eq!(parse(&text).unwrap(), spec);
        let err = parse(&text.replace("solid_faces: Cut", "solid_faces: Round"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("Round"), "{err}");
    }

    #[test]
    fn a_scene_written_out_reads_back_the_same() {
        for kind in SceneKind::ALL {
            let spec = builtin_spec(kind).unwrap();
            let text = write(&spec, "round trip").unwrap();
            assert_eq!(parse(&text).unwrap(), spec, "{text}");
        }
    }
}
