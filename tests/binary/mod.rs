//! Running the built `flipbox` binary from the tests, and a scratch folder for its files.

#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output};

/// Runs `flipbox` with `args` and waits for it.
pub fn flipbox(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_flipbox"))
        .args(args)
        .output()
        .expect("the flipbox binary runs")
}

/// `name` in a folder of this test process's own under the system's temporary folder.
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("flipbox-tests-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// What the run wrote to standard error.
pub fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// What the run wrote to standard output (`flipbox run`'s report).
pub fn stdout(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}
