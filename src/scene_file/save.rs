//! Writing a scene file without ever losing one: a new name, or an overwrite the user confirmed,
//! written beside the target and renamed over it only once complete.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

/// What saving did not do, and why.
#[derive(Clone, Debug, PartialEq)]
pub enum SaveError {
    /// The file exists and overwriting was not confirmed; nothing was written.
    Exists(PathBuf),
    /// Writing failed; any earlier file at the path is untouched.
    Io(PathBuf, String),
}

impl std::fmt::Display for SaveError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SaveError::Exists(p) => write!(f, "{} exists: confirm to overwrite it", p.display()),
            SaveError::Io(p, e) => {
                write!(f, "{}: not saved ({e}); nothing was changed", p.display())
            }
        }
    }
}

/// The first `stem-N.ron` (N from 1) in `dir` that does not exist.
pub fn first_free_name(dir: &Path, stem: &str) -> PathBuf {
    (1u32..)
        .map(|n| dir.join(format!("{stem}-{n}.ron")))
        .find(|p| !p.exists())
        .unwrap_or_else(|| dir.join(format!("{stem}.ron")))
}

/// Writes `text` to `path`: refused if the file exists and `overwrite` is false; otherwise
/// written to `path.part`, flushed, and renamed over `path`.
pub fn write_file(path: &Path, text: &str, overwrite: bool) -> Result<(), SaveError> {
    if path.exists() && !overwrite {
        return Err(SaveError::Exists(path.to_path_buf()));
    }
    let io = |e: std::io::Error| SaveError::Io(path.to_path_buf(), e.to_string());
    if path.is_dir() {
        return Err(SaveError::Io(path.to_path_buf(), "is a folder".into()));
    }
    let mut part = path.as_os_str().to_owned();
    part.push(".part");
    let part = PathBuf::from(part);
    let written = fs::File::create(&part).and_then(|mut f| {
        f.write_all(text.as_bytes())?;
        f.sync_all()
    });
    if let Err(e) = written.and_then(|_| fs::rename(&part, path)) {
        let _ = fs::remove_file(&part);
        return Err(io(e));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saving_never_replaces_a_file_unless_confirmed_and_a_failed_write_changes_nothing() {
        let dir = std::env::temp_dir().join(format!("flipbox-save-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        let first = first_free_name(&dir, "scene");
        assert_eq!(first, dir.join("scene-1.ron"));
        write_file(&first, "one", false).unwrap();
        assert_eq!(first_free_name(&dir, "scene"), dir.join("scene-2.ron"));
        assert_eq!(
            write_file(&first, "two", false),
            Err(SaveError::Exists(first.clone()))
        );
        assert_eq!(fs::read_to_string(&first).unwrap(), "one");
        write_file(&first, "three", true).unwrap();
        assert_eq!(fs::read_to_string(&first).unwrap(), "three");
        // Into a folder that does not exist: an error, and the old file is as it was.
        let missing = dir.join("no-such-folder").join("x.ron");
        assert!(matches!(
            write_file(&missing, "x", true),
            Err(SaveError::Io(..))
        ));
        assert_eq!(fs::read_to_string(&first).unwrap(), "three");
        assert!(
            fs::read_dir(&dir).unwrap().all(|e| !e
                .unwrap()
                .file_name()
                .to_string_lossy()
                .ends_with(".part"))
        );
        fs::remove_dir_all(&dir).unwrap();
    }
}
