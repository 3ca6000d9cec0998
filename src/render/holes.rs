//! How ragged the drawn water is: the share of a frame's pixels that show background through the
//! body of the water.
//!
//! A pixel counts when it does not read as water (nor as the orange obstacle) and water lies
//! within [`REACH`] pixels both above and below it in the same column: a hole or a crack inside
//! the body, where the background shows through whole or dims the water, not the air above the
//! surface or the floor below it. Water is what either look draws it as: blue well above red
//! (the colour scale from deep to light blue), or a light, cool white (foam and spray).

/// Pixels searched above and below a background pixel for water.
pub const REACH: usize = 12;

/// Whether an sRGB pixel reads as water.
pub fn is_water(p: [u8; 3]) -> bool {
    let [r, g, b] = p;
    (b > 120 && b as i32 > r as i32 + 50) || (r.min(g).min(b) > 150 && b >= r)
}

/// Whether an sRGB pixel reads as the obstacle (orange: red well above blue).
pub fn is_obstacle(p: [u8; 3]) -> bool {
    p[0] > 150 && p[0] as i32 > p[2] as i32 + 80
}

/// Whether an sRGB pixel shows background: neither water nor the obstacle.
pub fn is_background(p: [u8; 3]) -> bool {
    !is_water(p) && !is_obstacle(p)
}

/// Share of all `width × height` pixels that are background enclosed by water, counting only
/// columns `x_from..width` (the tank, right of the panel). `rgb` is row-major, top row first.
pub fn enclosed_background_share(rgb: &[u8], width: usize, height: usize, x_from: usize) -> f32 {
    if width == 0 || height == 0 || rgb.len() < width * height * 3 {
        return 0.0;
    }
    let px = |x: usize, y: usize| {
        let k = (y * width + x) * 3;
        [rgb[k], rgb[k + 1], rgb[k + 2]]
    };
    let mut enclosed = 0usize;
    let mut water_rows = Vec::with_capacity(height);
    for x in x_from.min(width)..width {
        // Rows of water in this column, in order, to look up the nearest above and below.
        water_rows.clear();
        water_rows.extend((0..height).filter(|&y| is_water(px(x, y))));
        if water_rows.len() < 2 {
            continue;
        }
        for y in 0..height {
            if !is_background(px(x, y)) {
                continue;
            }
            // First water row at or below y (rows grow downwards), and the one before it.
            let below = water_rows.partition_point(|&w| w < y);
            let down = water_rows.get(below).is_some_and(|&w| w - y <= REACH);
            let up = below > 0 && y - water_rows[below - 1] <= REACH;
            enclosed += (up && down) as usize;
        }
    }
    enclosed as f32 / (width * height) as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    const BLUE: [u8; 3] = [40, 110, 220];
    const BG: [u8; 3] = [43, 44, 47];

    fn frame(width: usize, height: usize, paint: impl Fn(usize, usize) -> [u8; 3]) -> Vec<u8> {
        (0..height)
            .flat_map(|y| (0..width).map(move |x| (x, y)))
            .flat_map(|(x, y)| paint(x, y))
            .collect()
    }

    #[test]
    fn a_hole_inside_the_water_counts_and_the_air_above_it_does_not() {
        // 100×100: air above row 40, water below; a 4×4 hole at (50..54, 70..74).
        let img = frame(100, 100, |x, y| {
            if y < 40 || ((50..54).contains(&x) && (70..74).contains(&y)) {
                BG
            } else {
                BLUE
            }
        });
        let share = enclosed_background_share(&img, 100, 100, 0);
        assert!((share - 16.0 / 10_000.0).abs() < 1e-9, "{share}");
        // The same hole left of the counted columns is not counted.
        assert_eq!(enclosed_background_share(&img, 100, 100, 60), 0.0);
    }

    #[test]
    fn a_gap_taller_than_the_reach_is_air_not_a_hole() {
        // A dry band 30 px tall between two bodies of water: more than 12 px from water on one
        // side for its middle rows, so only its top and bottom 12 rows count.
        let img = frame(
            10,
            100,
            |_, y| if (40..70).contains(&y) { BG } else { BLUE },
        );
        let share = enclosed_background_share(&img, 10, 100, 0);
        // Rows 40..70: a row counts if it is within 12 of row 39 and of row 70, i.e. never
        // (30 rows apart), so nothing counts.
        assert_eq!(share, 0.0);
        let img = frame(
            10,
            100,
            |_, y| if (40..60).contains(&y) { BG } else { BLUE },
        );
        // 20 rows: rows 48..52 are within 12 of both 39 and 60 (y − 39 ≤ 12 and 60 − y ≤ 12).
        let share = enclosed_background_share(&img, 10, 100, 0);
        assert!((share - 10.0 * 4.0 / 1000.0).abs() < 1e-6, "{share}");
    }

    #[test]
    fn foam_counts_as_water_and_the_obstacle_as_neither() {
        assert!(is_water([240, 245, 255]));
        assert!(is_water([184, 195, 225]), "the foam line over blue");
        assert!(is_water(BLUE));
        assert!(!is_water([242, 115, 38]), "orange obstacle");
        assert!(is_obstacle([242, 115, 38]));
        assert!(!is_background([242, 115, 38]));
        assert!(is_background(BG));
        // Water dimmed by the background showing through a gap is background too.
        assert!(is_background([25, 55, 105]));
        assert!(!is_water(BG));
    }

    #[test]
    fn short_or_empty_buffers_measure_nothing() {
        assert_eq!(enclosed_background_share(&[], 10, 10, 0), 0.0);
        assert_eq!(enclosed_background_share(&[0; 30], 10, 0, 0), 0.0);
    }
}
