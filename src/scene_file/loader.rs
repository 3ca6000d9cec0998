//! The asset-server side of scene files: the asset, its loader, the built-in files and the
//! `scene-dir://` source for a file given on the command line.

use super::format::{FileError, parse};
use crate::sim::{SceneKind, SceneSpec};
use bevy::asset::io::embedded::EmbeddedAssetRegistry;
use bevy::asset::io::{AssetSourceBuilder, Reader};
use bevy::asset::{AssetLoader, LoadContext};
use bevy::prelude::*;
use std::path::{Path, PathBuf};

/// The asset source a `--scene-file` folder is registered as.
pub const SCENE_DIR_SOURCE: &str = "scene-dir";

/// A scene file, parsed (not yet built: the resolution is chosen when it is).
#[derive(Asset, TypePath, Debug, Clone)]
pub struct SceneAsset(pub SceneSpec);

/// Why a scene file could not be loaded: its path, and where in it.
#[derive(Debug, Clone)]
pub struct SceneLoadError {
    /// The file, as the asset server names it.
    pub path: String,
    /// What went wrong, with line and column.
    pub error: FileError,
}

impl std::fmt::Display for SceneLoadError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}", self.path, self.error)
    }
}

impl std::error::Error for SceneLoadError {}

/// Reads `.ron` scene files.
#[derive(Default, TypePath)]
pub struct SceneFileLoader;

impl AssetLoader for SceneFileLoader {
    type Asset = SceneAsset;
    type Settings = ();
    type Error = SceneLoadError;

    async fn load(
        &self,
        reader: &mut dyn Reader,
        _settings: &(),
        load_context: &mut LoadContext<'_>,
    ) -> Result<SceneAsset, SceneLoadError> {
        let path = load_context.path().to_string();
        let fail = |message: String| SceneLoadError {
            path: path.clone(),
            error: FileError {
                line: 0,
                column: 0,
                message,
            },
        };
        let mut bytes = Vec::new();
        reader
            .read_to_end(&mut bytes)
            .await
            .map_err(|e| fail(format!("cannot read: {e}")))?;
        let text = std::str::from_utf8(&bytes).map_err(|e| fail(format!("not UTF-8 text: {e}")))?;
        parse(text).map(SceneAsset).map_err(|error| SceneLoadError {
            path: path.clone(),
            error,
        })
    }

    fn extensions(&self) -> &[&str] {
        &["ron"]
    }
}

/// The folder registered as [`SCENE_DIR_SOURCE`], if any.
#[derive(Resource, Clone, Debug, PartialEq)]
pub struct SceneDir(pub PathBuf);

/// Registers the folder of `file` as the `scene-dir://` asset source; call before the asset
/// plugin is added (`DefaultPlugins`, or [`crate::fluid::FluidPlugin`] headless).
pub fn register_scene_dir(app: &mut App, file: &Path) -> Result<(), String> {
    let dir = match file.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let dir = dir
        .canonicalize()
        .map_err(|e| format!("{}: folder {}: {e}", file.display(), dir.display()))?;
    let root = dir.to_string_lossy().into_owned();
    app.register_asset_source(
        SCENE_DIR_SOURCE,
        AssetSourceBuilder::platform_default(&root, None),
    )
    .insert_resource(SceneDir(dir));
    Ok(())
}

/// The asset path of a built-in scene, or of `file` in the registered folder.
pub fn asset_path(
    kind: Option<SceneKind>,
    file: Option<&Path>,
    dir: Option<&SceneDir>,
) -> Result<String, String> {
    if let Some(kind) = kind {
        return Ok(format!("embedded://flipbox/scenes/{}", kind.file_name()));
    }
    let file = file.ok_or("no scene named")?;
    let name = file
        .file_name()
        .ok_or_else(|| format!("{}: not a file name", file.display()))?
        .to_string_lossy()
        .into_owned();
    let parent = match file.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let registered = dir.is_some_and(|d| parent.canonicalize().ok().as_ref() == Some(&d.0));
    if !registered {
        return Err(format!(
            "{}: only files in the folder given at start-up can be opened",
            file.display()
        ));
    }
    Ok(format!("{SCENE_DIR_SOURCE}://{name}"))
}

/// The scene asset, its loader and the built-in files.
pub fn plugin(app: &mut App) {
    if !app.is_plugin_added::<AssetPlugin>() {
        app.add_plugins(AssetPlugin {
            watch_for_changes_override: Some(false),
            ..default()
        });
    }
    app.init_asset::<SceneAsset>()
        .init_asset_loader::<SceneFileLoader>();
    let registry = app.world_mut().resource_mut::<EmbeddedAssetRegistry>();
    for kind in SceneKind::ALL {
        let file = kind.file_name();
        registry.insert_asset(
            PathBuf::from(format!("assets/scenes/{file}")),
            Path::new(&format!("flipbox/scenes/{file}")),
            super::builtin_text(kind).as_bytes(),
        );
    }
}
