//! Tests of clip recording: refused paths, frame counts, scaling, frame order and crops.

use super::*;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("flipbox-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn clips_refuse_existing_files_other_formats_and_missing_folders() {
    let dir = temp_dir("clip-target");
    let taken = dir.join("taken.gif");
    std::fs::write(&taken, b"keep me").unwrap();
    assert!(check_target(&taken).unwrap_err().contains("already exists"));
    assert!(
        check_target(&dir.join("clip.png"))
            .unwrap_err()
            .contains(".gif")
    );
    assert!(
        check_target(&dir.join("nope/clip.gif"))
            .unwrap_err()
            .contains("no such folder")
    );
    assert_eq!(check_target(&dir.join("clip.GIF")), Ok(()));
    assert_eq!(std::fs::read(&taken).unwrap(), b"keep me");
    // The panel's names skip taken ones.
    std::fs::write(dir.join("flipbox-clip-1.gif"), b"").unwrap();
    assert_eq!(next_free_clip(&dir), dir.join("flipbox-clip-2.gif"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn clip_length_is_counted_in_frames_of_40_ms() {
    assert_eq!(clip_frames(5.0), 125);
    assert_eq!(clip_frames(0.01), 1);
    assert!(check_seconds(0.0).is_err());
    assert!(check_seconds(f32::NAN).is_err());
    assert!(check_seconds(61.0).is_err());
    assert_eq!(check_seconds(60.0), Ok(()));
}

#[test]
fn wide_views_are_scaled_to_the_clip_width_keeping_their_shape() {
    assert_eq!(frame_size(1240, 900), (720, 522));
    assert_eq!(frame_size(400, 300), (400, 300));
    assert_eq!(frame_size(0, 0), (2, 2));
}

#[test]
fn frames_arriving_out_of_order_are_encoded_in_order_with_a_40_ms_delay() {
    use image::AnimationDecoder;
    use image::codecs::gif::GifDecoder;
    // Frame k is a flat grey of level 60·k, so the decoded order can be read back.
    let frame = |k: u32| RgbaImage::from_pixel(8, 6, image::Rgba([60 * k as u8, 0, 0, 255]));
    let mut bytes = Vec::new();
    let written = encode_clip([(1, frame(1)), (0, frame(0)), (2, frame(2))], &mut bytes).unwrap();
    assert_eq!(written, 3);
    let decoded = GifDecoder::new(std::io::Cursor::new(bytes))
        .unwrap()
        .into_frames()
        .collect_frames()
        .unwrap();
    assert_eq!(decoded.len(), 3);
    for (k, f) in decoded.iter().enumerate() {
        assert_eq!(f.delay().numer_denom_ms(), (40, 1));
        let red = f.buffer().get_pixel(4, 3).0[0] as i32;
        assert!((red - 60 * k as i32).abs() <= 4, "frame {k}: red {red}");
    }
}

#[test]
fn crops_outside_the_screenshot_are_clamped() {
    let image = DynamicImage::ImageRgba8(RgbaImage::new(100, 50));
    let out = clip_frame(
        image,
        URect::from_corners(UVec2::new(90, 40), UVec2::new(300, 300)),
    );
    assert_eq!(out.dimensions(), (10, 10));
    assert!(out.pixels().all(|p| p.0[3] == 255));
}
