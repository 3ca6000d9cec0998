//! Clips: the tank view recorded as an animated GIF, one frame per fixed interval of simulated
//! time.
//!
//! While a clip records, virtual time advances by exactly [`FRAME_INTERVAL`] before each captured
//! frame and stands still while a capture is on its way (`TimeUpdateStrategy::ManualDuration`),
//! and frame pacing is off, so frame `k` shows the water at `t₀ + k·interval` however fast or
//! slowly the machine draws: a clip of a heavy scene under software rendering plays back at real
//! speed. Each frame is a screenshot of the window,
//! cropped to the tank's viewport and scaled to at most [`MAX_WIDTH`] pixels across, and goes
//! to an encoder thread (the `image` crate's GIF encoder), so the window keeps drawing while
//! frames are quantised.
//!
//! The clip is written to a `.part` file beside the target and renamed once complete: a failed
//! or interrupted recording leaves no half-written clip under the chosen name, and an existing
//! file is never overwritten.

use crate::pacing::PacingSettings;
use crate::render::TankCamera;
use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, ScreenshotCaptured};
use bevy::time::TimeUpdateStrategy;
use bevy::window::PrimaryWindow;
use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, DynamicImage, Frame, RgbaImage, imageops::FilterType};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Arc, mpsc};
use std::thread::JoinHandle;
use std::time::Duration;

/// Simulated time between two frames of a clip: 25 frames a second (GIF delays are counted in
/// hundredths of a second, so 40 ms is exact).
pub const FRAME_INTERVAL: Duration = Duration::from_millis(40);
/// Widest clip frame, px.
pub const MAX_WIDTH: u32 = 720;
/// Longest clip, s.
pub const MAX_SECONDS: f32 = 60.0;
/// Length of a clip started from the panel, s.
pub const PANEL_SECONDS: f32 = 5.0;

/// Records clips when asked by [`StartRecording`]. Needs a window (screenshots).
pub struct RecordPlugin;

impl Plugin for RecordPlugin {
    fn build(&self, app: &mut App) {
        app.add_message::<StartRecording>()
            .init_resource::<ClipStatus>()
            .add_systems(Update, (start_recording, finish_recording).chain())
            .add_systems(PostUpdate, capture_frame);
    }
}

/// Asks for a clip of `seconds` of simulated time written to `path`.
#[derive(Message, Clone, Debug)]
pub struct StartRecording {
    /// The GIF to write; must not exist yet.
    pub path: PathBuf,
    /// Simulated seconds to record, in (0, [`MAX_SECONDS`]].
    pub seconds: f32,
    /// Close the app when the clip is written (the command line's `--record`).
    pub exit_when_done: bool,
}

/// What the recorder is doing, for the panel.
#[derive(Resource, Default, Debug)]
pub struct ClipStatus {
    /// The clip being recorded: its file, frames captured and frames wanted.
    pub recording: Option<(PathBuf, u32, u32)>,
    /// How the last clip ended: saved where, or what went wrong.
    pub last: Option<String>,
}

/// Why a clip cannot be written to a path.
pub fn check_target(path: &Path) -> Result<(), String> {
    let gif = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("gif"));
    if !gif {
        return Err(format!("{}: a clip must be a .gif file", path.display()));
    }
    if path.exists() {
        return Err(format!(
            "{} already exists; choose another name (clips never overwrite a file)",
            path.display()
        ));
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if !dir.is_dir() {
        return Err(format!("{}: no such folder", dir.display()));
    }
    Ok(())
}

/// Why a clip length is refused.
pub fn check_seconds(seconds: f32) -> Result<(), String> {
    if seconds.is_finite() && seconds > 0.0 && seconds <= MAX_SECONDS {
        Ok(())
    } else {
        Err(format!(
            "--seconds {seconds}: a clip lasts more than 0 and at most {MAX_SECONDS} s"
        ))
    }
}

/// Frames in a clip of `seconds`: at least one.
pub fn clip_frames(seconds: f32) -> u32 {
    ((seconds / FRAME_INTERVAL.as_secs_f32()).round() as u32).max(1)
}

/// Size of a clip frame for a `width × height` crop: scaled down to [`MAX_WIDTH`], even sizes
/// kept, never below 2 px.
pub fn frame_size(width: u32, height: u32) -> (u32, u32) {
    if width <= MAX_WIDTH {
        return (width.max(2), height.max(2));
    }
    let h = (height as u64 * MAX_WIDTH as u64 / width.max(1) as u64) as u32;
    (MAX_WIDTH, h.max(2))
}

/// The first `dir/flipbox-clip-N.gif` that does not exist.
pub fn next_free_clip(dir: &Path) -> PathBuf {
    (1..)
        .map(|n| dir.join(format!("flipbox-clip-{n}.gif")))
        .find(|p| !p.exists())
        .expect("some clip number is free")
}

/// Where a clip is written until it is complete.
fn part_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".part");
    path.with_file_name(name)
}

/// Encodes frames, arriving in any order tagged with their index, into a looping GIF; returns
/// the frames written.
pub fn encode_clip(
    frames: impl IntoIterator<Item = (u32, RgbaImage)>,
    out: impl std::io::Write,
) -> Result<u32, String> {
    let mut encoder = GifEncoder::new_with_speed(out, 10);
    encoder
        .set_repeat(Repeat::Infinite)
        .map_err(|e| e.to_string())?;
    let delay = Delay::from_numer_denom_ms(FRAME_INTERVAL.as_millis() as u32, 1);
    let (mut pending, mut next) = (BTreeMap::new(), 0u32);
    for (index, image) in frames {
        pending.insert(index, image);
        while let Some(image) = pending.remove(&next) {
            encoder
                .encode_frame(Frame::from_parts(image, 0, 0, delay))
                .map_err(|e| e.to_string())?;
            next += 1;
        }
    }
    // Frames after a gap (one never arrived) still go out, in order.
    for (_, image) in pending {
        encoder
            .encode_frame(Frame::from_parts(image, 0, 0, delay))
            .map_err(|e| e.to_string())?;
        next += 1;
    }
    Ok(next)
}

/// A clip in progress.
#[derive(Resource)]
struct Recording {
    path: PathBuf,
    frames: u32,
    requested: u32,
    received: Arc<AtomicU32>,
    sender: mpsc::Sender<(u32, RgbaImage)>,
    worker: Option<JoinHandle<Result<u32, String>>>,
    exit_when_done: bool,
    /// Pacing as it was before the clip.
    pacing: bool,
    /// Whether the time update of the coming frame advances by [`FRAME_INTERVAL`] (else by 0).
    advancing: bool,
    /// Frames still to draw, with time standing still, before the first capture: a clip asked
    /// for at start-up waits for the scene to load and every pass to have drawn once.
    warmup: u32,
}

/// Frames drawn before a clip's first capture.
const WARMUP_FRAMES: u32 = 4;

fn start_recording(
    mut commands: Commands,
    mut requests: MessageReader<StartRecording>,
    recording: Option<Res<Recording>>,
    mut status: ResMut<ClipStatus>,
    mut pacing: ResMut<PacingSettings>,
    mut exit: MessageWriter<AppExit>,
) {
    for request in requests.read() {
        if recording.is_some() || status.recording.is_some() {
            status.last = Some("a clip is already recording".into());
            continue;
        }
        let checked = check_seconds(request.seconds).and_then(|_| check_target(&request.path));
        let part = part_path(&request.path);
        let file = checked.and_then(|_| {
            std::fs::File::create_new(&part).map_err(|e| format!("{}: {e}", part.display()))
        });
        let file = match file {
            Ok(f) => f,
            Err(message) => {
                error!("clip not recorded: {message}");
                status.last = Some(format!("not recorded: {message}"));
                if request.exit_when_done {
                    exit.write(AppExit::error());
                }
                continue;
            }
        };
        let (sender, frames) = mpsc::channel::<(u32, RgbaImage)>();
        let count = clip_frames(request.seconds);
        // Ends after `count` frames: the screenshot observers keep their senders alive.
        let worker = std::thread::spawn(move || {
            encode_clip(
                frames.iter().take(count as usize),
                std::io::BufWriter::new(file),
            )
        });
        info!("recording {} frames to {}", count, request.path.display());
        commands.insert_resource(Recording {
            path: request.path.clone(),
            frames: count,
            requested: 0,
            received: Arc::new(AtomicU32::new(0)),
            sender,
            worker: Some(worker),
            exit_when_done: request.exit_when_done,
            pacing: pacing.enabled,
            advancing: false,
            warmup: WARMUP_FRAMES,
        });
        status.recording = Some((request.path.clone(), 0, count));
        pacing.enabled = false;
        commands.insert_resource(TimeUpdateStrategy::ManualDuration(Duration::ZERO));
    }
}

/// Asks for this frame's screenshot, cropped to the tank's viewport.
///
/// Bevy takes one screenshot of a window at a time, so the next is asked for only once the last
/// has arrived; meanwhile time stands still (a zero-length update), and the frame after it
/// arrives advances by one interval again. Captured frames are thus exactly one interval of
/// simulated time apart.
fn capture_frame(
    mut commands: Commands,
    recording: Option<ResMut<Recording>>,
    camera: Query<&Camera, With<TankCamera>>,
    window: Query<&Window, With<PrimaryWindow>>,
    mut status: ResMut<ClipStatus>,
    grid: Option<Res<crate::fluid::FluidGrid>>,
) {
    let Some(mut recording) = recording else {
        return;
    };
    if recording.warmup > 0 {
        // Scenes load in the fixed loop, so time must run until one has; then it stands still
        // while every pass draws it once.
        let step = if grid.is_some() {
            recording.warmup -= 1;
            Duration::ZERO
        } else {
            Duration::from_millis(17)
        };
        recording.advancing = recording.warmup == 0;
        let next = if recording.advancing {
            FRAME_INTERVAL
        } else {
            step
        };
        commands.insert_resource(TimeUpdateStrategy::ManualDuration(next));
        return;
    }
    let received = recording.received.load(Ordering::Relaxed);
    if let Some((_, done, _)) = status.recording.as_mut() {
        *done = received;
    }
    let advanced = recording.advancing;
    let ready = received == recording.requested && recording.requested < recording.frames;
    if !(ready && advanced) {
        // Waiting for a capture, or ready after a still frame: the next frame advances only if
        // it will be captured.
        recording.advancing = ready;
        commands.insert_resource(TimeUpdateStrategy::ManualDuration(if ready {
            FRAME_INTERVAL
        } else {
            Duration::ZERO
        }));
        return;
    }
    recording.advancing = false;
    commands.insert_resource(TimeUpdateStrategy::ManualDuration(Duration::ZERO));
    let sender = recording.sender.clone();
    let full = window
        .single()
        .map(|w| UVec2::new(w.physical_width(), w.physical_height()))
        .unwrap_or(UVec2::ONE);
    let crop = camera
        .single()
        .ok()
        .and_then(|c| c.viewport.as_ref())
        .map(|v| URect::from_corners(v.physical_position, v.physical_position + v.physical_size))
        .unwrap_or(URect::from_corners(UVec2::ZERO, full));
    let index = recording.requested;
    let received = recording.received.clone();
    recording.requested += 1;
    commands.spawn(Screenshot::primary_window()).observe(
        move |captured: On<ScreenshotCaptured>| {
            let frame = captured
                .image
                .clone()
                .try_into_dynamic()
                .map(|image| clip_frame(image, crop))
                // A frame that cannot be read still counts, as black, so the clip keeps its
                // timing.
                .unwrap_or_else(|_| {
                    let (w, h) = frame_size(crop.width(), crop.height());
                    RgbaImage::new(w, h)
                });
            let _ = sender.send((index, frame));
            received.fetch_add(1, Ordering::Relaxed);
        },
    );
}

/// A screenshot cut to `crop` (clamped to the image) and scaled to the clip's size, opaque.
fn clip_frame(image: DynamicImage, crop: URect) -> RgbaImage {
    let (w, h) = (image.width(), image.height());
    let x = crop.min.x.min(w.saturating_sub(1));
    let y = crop.min.y.min(h.saturating_sub(1));
    let cw = crop.width().min(w - x).max(1);
    let ch = crop.height().min(h - y).max(1);
    let (fw, fh) = frame_size(cw, ch);
    let mut rgba = image
        .crop_imm(x, y, cw, ch)
        .resize_exact(fw, fh, FilterType::Triangle)
        .to_rgba8();
    for p in rgba.pixels_mut() {
        p.0[3] = 255;
    }
    rgba
}

/// Once every frame is in, closes the encoder, moves the clip into place and restores time.
fn finish_recording(
    mut commands: Commands,
    recording: Option<ResMut<Recording>>,
    mut status: ResMut<ClipStatus>,
    mut pacing: ResMut<PacingSettings>,
    mut exit: MessageWriter<AppExit>,
) {
    let Some(mut recording) = recording else {
        return;
    };
    if recording.received.load(Ordering::Relaxed) < recording.frames {
        return;
    }
    // Every frame is with the encoder, which stops after the last.
    let part = part_path(&recording.path);
    let result = recording
        .worker
        .take()
        .map(|w| {
            w.join()
                .unwrap_or_else(|_| Err("the encoder panicked".into()))
        })
        .unwrap_or_else(|| Err("no encoder".into()))
        .and_then(|frames| {
            if recording.path.exists() {
                return Err(format!(
                    "{} appeared while recording; the clip is left in {}",
                    recording.path.display(),
                    part.display()
                ));
            }
            std::fs::rename(&part, &recording.path)
                .map(|_| frames)
                .map_err(|e| format!("{}: {e}", recording.path.display()))
        });
    let ok = result.is_ok();
    status.last = Some(match result {
        Ok(frames) => {
            info!("saved {} ({frames} frames)", recording.path.display());
            format!("saved {} ({frames} frames)", recording.path.display())
        }
        Err(message) => {
            error!("clip not saved: {message}");
            if !message.contains("is left in") {
                let _ = std::fs::remove_file(&part);
            }
            format!("not saved: {message}")
        }
    });
    status.recording = None;
    pacing.enabled = recording.pacing;
    commands.insert_resource(TimeUpdateStrategy::Automatic);
    if recording.exit_when_done {
        exit.write(if ok {
            AppExit::Success
        } else {
            AppExit::error()
        });
    }
    commands.remove_resource::<Recording>();
}

#[cfg(test)]
mod tests;
