//! Tests of the user's walls: painting, crossings, buried particles, resting disks and resampling.

use super::*;

/// A 12 × 12 grid of 0.1 m cells with a one-cell wall column at i = 6, rows 1..=10.
fn column() -> Walls {
    let mut w = Walls::new(12, 12, 0.1);
    for j in 1..=10 {
        w.set(6, j, true);
    }
    w
}

#[test]
fn painted_disc_and_box_set_cells_by_their_centres() {
    let mut w = Walls::new(20, 20, 0.1);
    // A box from 0.3 to 0.7 covers the centres 0.35 … 0.65: four cells each way.
    assert_eq!(
        w.fill_box(Vec2::splat(0.3), Vec2::splat(0.7), true).len(),
        16
    );
    assert_eq!(w.count, 16);
    // Painting again changes nothing; erasing a disc of 0 clears just the cell under it.
    assert!(
        w.fill_box(Vec2::splat(0.3), Vec2::splat(0.7), true)
            .is_empty()
    );
    assert_eq!(w.paint_disc(Vec2::splat(0.45), 0.0, false), [(4, 4)]);
    assert_eq!(w.count, 15);
    // The border ring never changes.
    assert!(w.fill_box(Vec2::ZERO, Vec2::splat(0.1), true).is_empty());
}

#[test]
fn particle_pushed_off_a_wall_face_keeps_one_radius_clear() {
    let w = column();
    // Touching the wall's left face from the left: x = 0.6 − 0.01.
    let mut p = Vec2::new(0.59, 0.55);
    assert!(w.push_out(&mut p, 0.03));
    assert!((p.x - 0.57).abs() < 1e-6, "{p}");
    // Just inside the wall, near its left face: back out to the left.
    let mut q = Vec2::new(0.61, 0.55);
    assert!(w.push_out(&mut q, 0.03));
    assert!((q.x - 0.57).abs() < 1e-6, "{q}");
    assert!(!w.contains(q));
}

#[test]
fn path_through_a_wall_is_a_crossing_and_a_slide_along_it_is_not() {
    let w = column();
    let r = 0.03;
    assert!(w.crossed(Vec2::new(0.55, 0.55), Vec2::new(0.75, 0.55), r));
    // Along the face, at one radius from it.
    assert!(!w.crossed(Vec2::new(0.57, 0.2), Vec2::new(0.57, 0.9), r));
    // Into the face and back: only the skin of the wall.
    assert!(!w.crossed(Vec2::new(0.55, 0.55), Vec2::new(0.62, 0.55), r));
    // Round the top end of the column (its top cell spans 1.0 … 1.1).
    assert!(!w.crossed(Vec2::new(0.57, 1.13), Vec2::new(0.63, 1.13), r));
}

#[test]
fn buried_particle_is_relocated_to_the_nearest_free_point() {
    let mut w = Walls::new(30, 30, 0.1);
    w.fill_box(Vec2::splat(0.5), Vec2::splat(2.5), true);
    let p = Vec2::new(1.52, 1.5);
    // Ten cells deep: beyond the collision search, but a new wall relocates it.
    assert!(w.nearest_free(p, 0.03, SEARCH_CELLS).is_none());
    let q = w.relocate(p, 0.03).expect("room outside the block");
    assert!(!w.contains(q));
    assert!(q.distance(p) < 1.1, "{q}");
}

#[test]
fn disk_resting_on_a_wall_is_pushed_to_touch_it() {
    let mut w = Walls::new(20, 20, 0.1);
    w.fill_box(Vec2::new(0.1, 0.1), Vec2::new(1.9, 0.5), true); // floor top at 0.5
    let mut c = Vec2::new(1.0, 0.62);
    let moved = w.push_disk_out(&mut c, 0.15);
    assert!((c.y - 0.65).abs() < 1e-5, "{c}");
    assert!((moved - Vec2::new(0.0, 0.03)).length() < 1e-5);
}

#[test]
fn walls_resampled_on_a_finer_grid_cover_the_same_region() {
    let mut w = Walls::new(12, 12, 0.1);
    w.fill_box(Vec2::new(0.4, 0.4), Vec2::new(0.8, 0.6), true);
    let fine = w.resample(22, 22, 0.05, Vec2::ZERO);
    let area = |w: &Walls| w.count as f32 * w.cell_size * w.cell_size;
    assert!((area(&fine) - area(&w)).abs() < 1e-4, "{}", area(&fine));
}
