//! The real sandbox renders under Xvfb with Mesa's lavapipe: shaders compile, sprites draw.
//!
//! Ignored by a plain `cargo test` because it needs `xvfb` and `mesa-vulkan-drivers` (the README's
//! apt line); the README's test command and CI run it with `--include-ignored`.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

struct Xvfb(Child);

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn start_xvfb(display: &str) -> Xvfb {
    let socket = format!("/tmp/.X11-unix/X{}", &display[1..]);
    // An Xvfb killed by an earlier run (`Drop` can only SIGKILL) leaves its lock and socket
    // behind; a leftover socket would pass the wait below before the new server listens.
    let lock = format!("/tmp/.X{}-lock", &display[1..]);
    let owner_alive = std::fs::read_to_string(&lock)
        .ok()
        .and_then(|pid| pid.trim().parse::<u32>().ok())
        .is_some_and(|pid| std::path::Path::new(&format!("/proc/{pid}")).exists());
    if !owner_alive {
        let _ = std::fs::remove_file(&lock);
        let _ = std::fs::remove_file(&socket);
    }
    let child = Command::new("Xvfb")
        .args([display, "-screen", "0", "1600x900x24", "-nolisten", "tcp"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("Xvfb not found: install the packages on the README's apt line (xvfb mesa-vulkan-drivers)");
    let start = Instant::now();
    while !std::path::Path::new(&socket).exists() {
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "Xvfb did not start on {display}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    Xvfb(child)
}

/// Runs the real binary under `display` with `args` for `frames` frames, and returns its
/// screenshot.
fn screenshot(
    display: &str,
    dir: &std::path::Path,
    name: &str,
    frames: u32,
    args: &[&str],
) -> image::RgbImage {
    let shot = dir.join(name);
    let frames = frames.to_string();
    let out = Command::new(env!("CARGO_BIN_EXE_flipbox"))
        .args(["--screenshot", shot.to_str().unwrap(), "--frames", &frames])
        .args(args)
        .env("DISPLAY", display)
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .expect("run flipbox");
    assert!(
        out.status.success(),
        "flipbox {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    image::open(&shot).expect("screenshot written").to_rgb8()
}

/// Mean green of the water (blue well above red) in the band of rows `rows` (shares of the
/// height): the pressure colouring's lightness.
fn water_green(img: &image::RgbImage, rows: std::ops::Range<f32>) -> f32 {
    let h = img.height() as f32;
    let (lo, hi) = ((rows.start * h) as u32, (rows.end * h) as u32);
    let (sum, n) = img
        .enumerate_pixels()
        .filter(|(_, y, p)| (lo..hi).contains(y) && p[2] > 140 && p[2] as i32 > p[0] as i32 + 40)
        .fold((0u64, 0u64), |(s, n), (_, _, p)| (s + p[1] as u64, n + 1));
    assert!(n > 1000, "no water in rows {rows:?}");
    sum as f32 / n as f32
}

/// Share of the image's pixels that `pick` selects.
fn share(img: &image::RgbImage, pick: impl Fn(&image::Rgb<u8>) -> bool) -> f32 {
    let (w, h) = img.dimensions();
    img.pixels().filter(|p| pick(p)).count() as f32 / (w * h) as f32
}

#[test]
#[ignore = "needs Xvfb and a Vulkan driver (lavapipe); run with --include-ignored"]
fn sandbox_renders_water_under_lavapipe() {
    let display = format!(":{}", 90 + std::process::id() % 9);
    let _xvfb = start_xvfb(&display);
    let dir = std::env::temp_dir().join(format!("flipbox-smoke-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();

    let img = screenshot(&display, &dir, "tank.png", 12, &["--scene", "tank"]);
    let (w, h) = img.dimensions();
    assert!(w >= 800 && h >= 450, "screenshot is {w}×{h}");
    // Water is drawn blue: blue well above red. The tank scene's block fills about half the tank,
    // which takes most of the window beside the panel.
    let water = share(&img, |p| p[2] > 140 && p[2] as i32 > p[0] as i32 + 60);
    assert!(
        (0.12..0.6).contains(&water),
        "water covers {:.1}% of the frame",
        water * 100.0
    );
    // The obstacle is drawn orange.
    let orange = share(&img, |p| p[0] > 200 && p[1] > 80 && p[1] < 160 && p[2] < 80);
    assert!(orange * (w * h) as f32 > 500.0, "obstacle share: {orange}");

    // Pressure colouring and the cell overlay: pressure grows with depth, so the water gets
    // lighter towards the floor; the walls show as a grey ring of solid cells.
    let modes = screenshot(
        &display,
        &dir,
        "modes.png",
        12,
        &[
            "--scene",
            "tank",
            "--color",
            "pressure",
            "--overlay",
            "cells",
        ],
    );
    let (deep, shallow) = (
        water_green(&modes, 0.78..0.86),
        water_green(&modes, 0.52..0.60),
    );
    assert!(
        deep > shallow + 25.0,
        "pressure colouring: mean green {deep:.0} near the floor, {shallow:.0} higher up"
    );
    // Grey pixels beside the panel (its widgets are grey too; the tank outline's antialiased
    // edge gives a few without the overlay).
    let grey = |img: &image::RgbImage| {
        img.enumerate_pixels()
            .filter(|(x, _, p)| {
                *x as f32 > 0.22 * w as f32
                    && (90..150).contains(&p[0])
                    && p[0].abs_diff(p[1]) < 12
                    && p[1].abs_diff(p[2]) < 12
            })
            .count() as f32
            / (w * h) as f32
    };
    assert!(
        grey(&modes) > 0.004 && grey(&modes) > 4.0 * grey(&img),
        "cell overlay: {:.2}% grey against {:.2}% without",
        grey(&modes) * 100.0,
        grey(&img) * 100.0
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Share of the frame that shows background through the water, right of the panel.
fn holes(img: &image::RgbImage) -> f32 {
    let (w, h) = img.dimensions();
    flipbox::render::holes::enclosed_background_share(
        img.as_raw(),
        w as usize,
        h as usize,
        (0.22 * w as f32) as usize,
    )
}

#[test]
#[ignore = "needs Xvfb and a Vulkan driver (lavapipe); run with --include-ignored"]
fn liquid_look_closes_the_holes_of_the_particle_look() {
    let display = format!(":{}", 90 + (std::process::id() + 4) % 9);
    let _xvfb = start_xvfb(&display);
    let dir = std::env::temp_dir().join(format!("flipbox-liquid-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let shot = |name: &str, look: &str, color: &str| {
        let args = ["--scene", "tank", "--look", look, "--color", color];
        screenshot(&display, &dir, name, 60, &args)
    };
    let particles = shot("particles.png", "particles", "speed");
    let liquid = shot("liquid.png", "liquid", "speed");
    let (p, l) = (holes(&particles), holes(&liquid));
    eprintln!(
        "background enclosed by water: particles {:.3}%, liquid {:.3}%",
        p * 100.0,
        l * 100.0
    );
    // The liquid look still draws water where the particle look does.
    let water = |img: &image::RgbImage| share(img, |p| flipbox::render::holes::is_water(p.0));
    assert!(
        water(&liquid) > 0.8 * water(&particles) && water(&liquid) > 0.12,
        "water covers {:.1}% in the liquid look, {:.1}% in the particle look",
        water(&liquid) * 100.0,
        water(&particles) * 100.0
    );
    assert!(l <= 0.0005, "liquid look: {:.3}% holes", l * 100.0);
    assert!(
        l <= 0.25 * p,
        "liquid look {:.3}% against particle look {:.3}%",
        l * 100.0,
        p * 100.0
    );
    // The colour modes survive the smoothing: by pressure, the water gets lighter (greener)
    // towards the floor.
    let pressure = shot("pressure.png", "liquid", "pressure");
    let (deep, shallow) = (
        water_green(&pressure, 0.78..0.86),
        water_green(&pressure, 0.52..0.60),
    );
    assert!(
        deep > shallow + 25.0,
        "pressure colouring in the liquid look: green {deep:.0} deep, {shallow:.0} shallow"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
#[ignore = "needs Xvfb and a Vulkan driver (lavapipe); run with --include-ignored"]
fn a_clip_records_frames_a_fixed_interval_of_simulated_time_apart() {
    let display = format!(":{}", 90 + (std::process::id() + 7) % 9);
    let _xvfb = start_xvfb(&display);
    let dir = std::env::temp_dir().join(format!("flipbox-clip-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let clip = dir.join("clip.gif");
    let record = || {
        Command::new(env!("CARGO_BIN_EXE_flipbox"))
            .args(["--record", clip.to_str().unwrap(), "--seconds", "0.4"])
            .args(["--scene", "tank", "--look", "liquid"])
            .env("DISPLAY", &display)
            .env_remove("WAYLAND_DISPLAY")
            .output()
            .expect("run flipbox")
    };
    let out = record();
    assert!(
        out.status.success(),
        "flipbox --record failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    use image::AnimationDecoder;
    let frames = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(
        std::fs::File::open(&clip).expect("clip written"),
    ))
    .unwrap()
    .into_frames()
    .collect_frames()
    .unwrap();
    // 0.4 s at 25 frames a second, each shown for 40 ms, the tank view only (no panel).
    assert_eq!(frames.len(), 10);
    let (w, h) = frames[0].buffer().dimensions();
    assert!(w <= 720 && w > h, "{w}×{h}");
    for f in &frames {
        assert_eq!(f.delay().numer_denom_ms(), (40, 1));
    }
    let water = |k: usize| {
        frames[k]
            .buffer()
            .pixels()
            .filter(|p| flipbox::render::holes::is_water([p[0], p[1], p[2]]))
            .count() as f32
            / (w * h) as f32
    };
    assert!(
        water(0) > 0.15,
        "water covers {:.1}% of the first frame",
        water(0) * 100.0
    );
    // The water moves: the dam-like block of the tank collapses within 0.4 s.
    let changed = frames[0]
        .buffer()
        .pixels()
        .zip(frames[9].buffer().pixels())
        .filter(|(a, b)| a.0 != b.0)
        .count();
    assert!(
        changed as f32 > 0.05 * (w * h) as f32,
        "only {changed} pixels changed"
    );
    assert!(
        !dir.join("clip.gif.part").exists(),
        "the part file was left behind"
    );
    // A second clip to the same name is refused and the first is kept.
    let before = std::fs::read(&clip).unwrap();
    let again = record();
    assert_eq!(again.status.code(), Some(2));
    assert_eq!(std::fs::read(&clip).unwrap(), before);
    let _ = std::fs::remove_dir_all(&dir);
}
