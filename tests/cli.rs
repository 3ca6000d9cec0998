//! The `flipbox` binary as a user runs it: exit statuses, messages that name the bad flag, CSV
//! files that are never clobbered, the NaN exit status and the scripted obstacle sweep.

mod binary;

use binary::{flipbox, scratch, stderr, stdout};

/// The named columns of a `flipbox run` CSV, one `Vec` per column, every row.
fn columns(path: &std::path::Path, names: &[&str]) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let at: Vec<usize> = names
        .iter()
        .map(|n| header.iter().position(|h| h == n).unwrap())
        .collect();
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    at.iter()
        .map(|&c| rows.iter().map(|r| r[c]).collect())
        .collect()
}

#[test]
fn every_bad_run_flag_exits_2_and_names_the_flag() {
    let cases: &[(&[&str], &str)] = &[
        (&["--res", "0"], "--res"),
        (&["--res", "5"], "--res"),
        (&["--res", "801"], "--res"),
        (&["--res", "-3"], "--res"),
        (&["--res", "abc"], "--res"),
        (&["--steps", "0"], "--steps"),
        (&["--steps", "-1"], "--steps"),
        (&["--seconds", "0"], "--seconds"),
        (&["--seconds", "-2"], "--seconds"),
        (&["--seconds", "NaN"], "--seconds"),
        (&["--seconds", "inf"], "--seconds"),
        (&["--dt", "0"], "--dt"),
        (&["--dt", "-0.1"], "--dt"),
        (&["--dt", "NaN"], "--dt"),
        (&["--dt", "inf"], "--dt"),
        (&["--dt", "2"], "--dt"),
        (&["--iterations", "0"], "--iterations"),
        (&["--solver", "sor", "--iterations", "0"], "--iterations"),
        (&["--iterations", "20000"], "--iterations"),
        (&["--solver", "jacobi"], "--solver"),
        (&["--tolerance", "0"], "--tolerance"),
        (&["--tolerance", "NaN"], "--tolerance"),
        (&["--tolerance", "1"], "--tolerance"),
        (&["--tolerance", "-1e-3"], "--tolerance"),
        (&["--max-cfl", "0"], "--max-cfl"),
        (&["--max-cfl", "-2"], "--max-cfl"),
        (&["--max-cfl", "inf"], "--max-cfl"),
        (&["--max-cfl", "101"], "--max-cfl"),
        (&["--separation", "101"], "--separation"),
        (&["--separation", "-1"], "--separation"),
        (&["--separation-distance", "0.4"], "--separation-distance"),
        (&["--separation-distance", "1.1"], "--separation-distance"),
        (&["--separation-distance", "NaN"], "--separation-distance"),
        (&["--flip-ratio", "1.5"], "--flip-ratio"),
        (&["--flip-ratio", "-0.1"], "--flip-ratio"),
        (&["--flip-ratio", "NaN"], "--flip-ratio"),
        (&["--flip-ratio", "inf"], "--flip-ratio"),
        (&["--transfer", "sph"], "--transfer"),
        (&["--advection", "rk4"], "--advection"),
        (&["--preconditioner", "ilu"], "--preconditioner"),
        (&["--slosh-mode", "wild"], "--slosh-mode"),
        (&["--slosh-period", "0"], "--slosh-period"),
        (&["--slosh-period", "NaN"], "--slosh-period"),
        (&["--slosh-period", "5000"], "--slosh-period"),
        (&["--slosh-tilt", "90"], "--slosh-tilt"),
        (&["--slosh-tilt", "-1"], "--slosh-tilt"),
        (&["--slosh-tilt", "inf"], "--slosh-tilt"),
        (&["--scene", "ocean"], "--scene"),
        (&["--solid-faces", "round"], "--solid-faces"),
        (&["--obstacle-path", "circle"], "--obstacle-path"),
        (
            &["--obstacle-path", "sweep", "--obstacle-speed", "0"],
            "--obstacle-speed",
        ),
        (
            &["--obstacle-path", "sweep", "--obstacle-speed", "-5"],
            "--obstacle-speed",
        ),
        (
            &["--obstacle-path", "sweep", "--obstacle-speed", "NaN"],
            "--obstacle-speed",
        ),
        (
            &["--obstacle-path", "sweep", "--obstacle-speed", "1000"],
            "--obstacle-speed",
        ),
        (&["--obstacle-speed", "5"], "--obstacle-speed"),
        (
            &["--scene", "still", "--obstacle-path", "sweep"],
            "--obstacle-path",
        ),
        (&["--steps", "5", "--seconds", "1"], "--seconds"),
        (&["--csv", "/nonexistent-folder/x.csv"], "--csv"),
        (&["--csv", "/tmp"], "--csv"),
        (&["--threads", "0"], "--threads"),
        (&["--threads", "5000"], "--threads"),
    ];
    for (flags, named) in cases {
        let mut args = vec!["run", "--res", "16", "--steps", "2"];
        // Later flags win over the defaults above only where the case repeats them.
        if flags.contains(&"--res") || flags.contains(&"--steps") || flags.contains(&"--seconds") {
            args = vec!["run"];
        }
        args.extend_from_slice(flags);
        let out = flipbox(&args);
        assert_eq!(out.status.code(), Some(2), "{flags:?}: {}", stderr(&out));
        assert!(
            stderr(&out).contains(named),
            "{flags:?}: message does not name {named}: {}",
            stderr(&out)
        );
    }
}

#[test]
fn an_existing_csv_is_never_overwritten_without_force() {
    let path = scratch("keep.csv");
    std::fs::write(&path, "precious\n").unwrap();
    let p = path.to_str().unwrap();
    // A good run refuses to replace it ...
    let out = flipbox(&["run", "--res", "16", "--steps", "3", "--csv", p]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("--force"), "{}", stderr(&out));
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "precious\n");
    // ... and so does a bad one.
    let out = flipbox(&["run", "--res", "16", "--steps", "0", "--csv", p, "--force"]);
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "precious\n");
    // With --force it is replaced by a complete CSV, and no partial file is left behind.
    let out = flipbox(&["run", "--res", "16", "--steps", "3", "--csv", p, "--force"]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let text = std::fs::read_to_string(&path).unwrap();
    assert_eq!(text.lines().count(), 4, "{text}");
    assert!(text.starts_with("step,t,particles"));
    // Only this run's partial file: other tests write theirs into the same folder meanwhile.
    let leftovers: Vec<_> = std::fs::read_dir(path.parent().unwrap())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            name.contains("keep.csv") && name.ends_with(".partial")
        })
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn a_step_that_produces_nan_exits_3_and_says_so() {
    let path = scratch("nan.csv");
    let _ = std::fs::remove_file(&path);
    let out = flipbox(&[
        "run",
        "--scene",
        "still",
        "--res",
        "20",
        "--steps",
        "10",
        "--inject-nan-at",
        "4",
        "--csv",
        path.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(3), "{}", stderr(&out));
    assert!(stderr(&out).contains("NaN"), "{}", stderr(&out));
    // The CSV still records the whole run, the bad step included.
    let counts = &columns(&path, &["non_finite"])[0];
    assert_eq!(counts.len(), 10);
    assert_eq!(counts.iter().sum::<f64>(), 1.0, "{counts:?}");
    assert_eq!(counts[4], 1.0, "{counts:?}");
}

#[test]
fn obstacle_swept_at_20_m_per_s_leaks_nothing_and_keeps_the_volume() {
    // The short version of the 600 s stress run (see the README for the long one), with the
    // obstacle voxelised and cutting the grid's faces.
    for faces in ["voxel", "cut"] {
        swept_at_20_m_per_s(faces);
    }
}

fn swept_at_20_m_per_s(faces: &str) {
    let path = scratch(&format!("sweep_{faces}.csv"));
    let _ = std::fs::remove_file(&path);
    let out = flipbox(&[
        "run",
        "--scene",
        "tank",
        "--res",
        "50",
        "--seconds",
        "30",
        "--obstacle-path",
        "sweep",
        "--obstacle-speed",
        "20",
        "--solid-faces",
        faces,
        "--csv",
        path.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let cols = columns(&path, &["leaks", "non_finite", "volume_ratio", "substeps"]);
    let (leaks, non_finite, volume, substeps) = (&cols[0], &cols[1], &cols[2], &cols[3]);
    assert_eq!(leaks.len(), 1800);
    assert_eq!(leaks.iter().sum::<f64>(), 0.0);
    assert_eq!(non_finite.iter().sum::<f64>(), 0.0);
    let (lo, hi) = volume
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    assert!(lo >= 0.97 && hi <= 1.02, "{faces}: volume {lo:.4}..{hi:.4}");
    // It really was fast: the obstacle forced sub-steps.
    assert!(substeps.iter().any(|&s| s >= 3.0));
}

#[test]
fn scaling_writes_one_row_per_thread_count() {
    let dir = scratch("scaling");
    let out = flipbox(&[
        "scaling",
        "--res",
        "16",
        "--steps",
        "25",
        "--threads",
        "1,2",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let csv = std::fs::read_to_string(dir.join("scaling.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows.len(), 3, "{csv}");
    assert!(rows[0].starts_with("threads,median_step_ms,integrate"));
    assert!(rows[1].starts_with("1,") && rows[2].starts_with("2,"));
    assert!(dir.join("scaling.png").exists() && dir.join("scaling.svg").exists());
    let bad = flipbox(&["scaling", "--threads", "0", "--out", dir.to_str().unwrap()]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(stderr(&bad).contains("--threads"), "{}", stderr(&bad));
    // The chart again from that CSV, elsewhere, without running and without writing a CSV.
    let redraw = scratch("scaling-redraw");
    let from_csv = |csv: &std::path::Path| {
        flipbox(&[
            "scaling",
            "--from-csv",
            csv.to_str().unwrap(),
            "--out",
            redraw.to_str().unwrap(),
        ])
    };
    let again = from_csv(&dir.join("scaling.csv"));
    assert_eq!(again.status.code(), Some(0), "{}", stderr(&again));
    assert!(redraw.join("scaling.png").exists() && redraw.join("scaling.svg").exists());
    assert!(!redraw.join("scaling.csv").exists());
    std::fs::write(redraw.join("broken.csv"), "threads,median_step_ms\n1,x\n").unwrap();
    let bad = from_csv(&redraw.join("broken.csv"));
    assert_eq!(bad.status.code(), Some(2));
    assert!(
        stderr(&bad).contains("--from-csv") && stderr(&bad).contains("line 1"),
        "{}",
        stderr(&bad)
    );
}

#[test]
fn max_cfl_and_separation_flags_change_the_run() {
    let substeps = |extra: &[&str], name: &str| {
        let csv = scratch(name);
        let mut args = vec!["run", "--scene", "tank", "--res", "30", "--steps", "40"];
        args.extend_from_slice(extra);
        args.extend(["--csv", csv.to_str().unwrap(), "--force"]);
        let out = flipbox(&args);
        assert!(out.status.success(), "{}", stderr(&out));
        let cols = columns(&csv, &["substeps", "volume_ratio"]);
        let _ = std::fs::remove_file(&csv);
        cols
    };
    let default = substeps(&[], "cfl_default.csv");
    let fine = substeps(&["--max-cfl", "0.1"], "cfl_fine.csv");
    let most = |c: &[f64]| c.iter().copied().fold(0.0, f64::max);
    assert!(most(&default[0]) <= 2.0, "default: {:?}", default[0]);
    assert!(most(&fine[0]) >= 3.0, "--max-cfl 0.1: {:?}", fine[0]);
    // Without separation the particles clump: the volume ratio strays further from 1.
    let off = substeps(&["--separation", "0"], "sep_off.csv");
    let drift = |c: &[f64]| c.iter().map(|v| (v - 1.0).abs()).fold(0.0, f64::max);
    assert_ne!(off[1], default[1], "--separation 0 changed nothing");
    assert!(drift(&off[1]) > 0.0);
    // A looser separation distance overrides the scene file's, and changes the run.
    let loose = substeps(&["--separation-distance", "0.9"], "sep_loose.csv");
    assert_ne!(
        loose[1], default[1],
        "--separation-distance 0.9 changed nothing"
    );
    // The tank's file chooses midpoint moves; `--advection` overrides it either way.
    let euler = substeps(&["--advection", "euler"], "adv_euler.csv");
    let midpoint = substeps(&["--advection", "midpoint"], "adv_midpoint.csv");
    assert_eq!(
        midpoint[1], default[1],
        "the tank's own advection is the midpoint rule"
    );
    assert_ne!(euler[1], default[1], "--advection euler changed nothing");
}

#[test]
fn leaks_at_the_sub_step_cap_come_with_a_note_that_says_why() {
    // `--max-cfl 0.1` asks the splashing tank at res 200 for dozens of sub-steps a step; at
    // the cap of ten, jets are carried several cells past the ceiling in one, which counts as
    // a leak, and the report says why.
    let out = flipbox(&[
        "run",
        "--scene",
        "tank",
        "--res",
        "200",
        "--steps",
        "12",
        "--max-cfl",
        "0.1",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = stdout(&out);
    let leaks: usize = text
        .lines()
        .find_map(|l| l.strip_prefix("leaks "))
        .and_then(|l| l.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .expect("a leaks line");
    assert!(leaks > 0, "no leak to explain:\n{text}");
    assert!(
        text.contains("note: 12 of 12 steps ran at the cap of 10 sub-steps"),
        "{text}"
    );
    // A run that keeps to its plan, or leaks nothing, gets no note.
    let out = flipbox(&["run", "--scene", "tank", "--res", "50", "--steps", "12"]);
    let text = stdout(&out);
    assert!(out.status.success() && !text.contains("note:"), "{text}");
}

#[test]
fn bad_clip_requests_exit_2_before_any_window_opens() {
    let taken = scratch("taken.gif");
    std::fs::write(&taken, b"a user's file").unwrap();
    let taken = taken.to_str().unwrap().to_owned();
    let fresh = scratch("fresh.gif");
    let fresh = fresh.to_str().unwrap().to_owned();
    let missing = scratch("no-such-folder/clip.gif");
    let missing = missing.to_str().unwrap().to_owned();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["--record", &taken], "already exists"),
        (vec!["--record", "clip.png"], ".gif"),
        (vec!["--record", &missing], "no such folder"),
        (vec!["--record", &fresh, "--seconds", "0"], "--seconds"),
        (vec!["--record", &fresh, "--seconds", "61"], "--seconds"),
        (vec!["--record", &fresh, "--seconds", "NaN"], "--seconds"),
        (vec!["--seconds", "3"], "--record"),
        (
            vec!["--record", &fresh, "--screenshot", "a.png"],
            "--screenshot",
        ),
    ];
    for (args, named) in cases {
        // No DISPLAY: had any of these opened a window, it would fail another way.
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_flipbox"))
            .args(&args)
            .env_remove("DISPLAY")
            .env_remove("WAYLAND_DISPLAY")
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", stderr(&out));
        assert!(stderr(&out).contains(named), "{args:?}: {}", stderr(&out));
    }
    assert_eq!(std::fs::read(&taken).unwrap(), b"a user's file");
    assert!(!std::path::Path::new(&fresh).exists());
}
