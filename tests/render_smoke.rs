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
    let child = Command::new("Xvfb")
        .args([display, "-screen", "0", "1600x900x24", "-nolisten", "tcp"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("Xvfb not found: install the packages on the README's apt line (xvfb mesa-vulkan-drivers)");
    let socket = format!("/tmp/.X11-unix/X{}", &display[1..]);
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

#[test]
#[ignore = "needs Xvfb and a Vulkan driver (lavapipe); run with --include-ignored"]
fn sandbox_renders_water_under_lavapipe() {
    let display = format!(":{}", 90 + std::process::id() % 9);
    let _xvfb = start_xvfb(&display);
    let dir = std::env::temp_dir().join(format!("flipbox-smoke-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let shot = dir.join("tank.png");
    let out = Command::new(env!("CARGO_BIN_EXE_flipbox"))
        .args([
            "--screenshot",
            shot.to_str().unwrap(),
            "--scene",
            "tank",
            "--frames",
            "12",
        ])
        .env("DISPLAY", &display)
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .expect("run flipbox");
    assert!(
        out.status.success(),
        "flipbox failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let img = image::open(&shot).expect("screenshot written").to_rgb8();
    let (w, h) = img.dimensions();
    assert!(w >= 800 && h >= 450, "screenshot is {w}×{h}");
    // Water is drawn blue: blue well above red. The tank scene's block fills about half the tank,
    // which takes most of the window beside the panel.
    let water = img
        .pixels()
        .filter(|p| p[2] > 140 && p[2] as i32 > p[0] as i32 + 60)
        .count();
    let share = water as f32 / (w * h) as f32;
    assert!(
        (0.12..0.6).contains(&share),
        "water covers {:.1}% of the frame",
        share * 100.0
    );
    // The obstacle is drawn orange.
    let orange = img
        .pixels()
        .filter(|p| p[0] > 200 && p[1] > 80 && p[1] < 160 && p[2] < 80)
        .count();
    assert!(orange > 500, "obstacle pixels: {orange}");
    let _ = std::fs::remove_dir_all(&dir);
}
