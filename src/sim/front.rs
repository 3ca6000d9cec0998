//! The dam-break surge front: how far the water on the floor has run from the left wall.
//!
//! Martin & Moyce (1952) read the leading edge of the surge off photographs. A simulation needs
//! a leading edge that means the same at every resolution, and the tip of a surge is where it
//! does not: the tongue thins to a layer one particle thick and breaks up, and a particle's
//! size halves with every doubling of the grid.
//!
//! - The first measure scanned the two cell rows above the floor while they held three
//!   quarters of the rest density: at res 256 the tongue is thinner than two cells, breaks
//!   into cells below the threshold, and the front jumped back by 1.4 m.
//! - The second cut the floor into bins 1/32 m wide and took the last bin that 4 mm of water
//!   wetted. At res 64–128 a single particle holds more than 4 mm of a bin and at res 256 a
//!   row of them less, so what counted as wet changed with the grid; and in runs from jittered
//!   starts the front still moved back by up to 10 cm at res 64 and 128 when a bin at the tip
//!   fell dry (16 runs a resolution, 2026-12-24).
//!
//! This measure counts water, not particles or bins: the front is where [`FRONT_TIP`] of the
//! water within [`FRONT_BAND`] of the floor lies further out. It is an integral of the water's
//! distribution, so it converges with the flow; a droplet thrown ahead moves it by no more than
//! the water it holds; and while the surge runs right, water only ever arrives beyond any point,
//! so the front only moves forward (in the same 16 runs it never moved back at res 64–512).

use glam::Vec2;

/// Height above the floor within which a particle counts as on it, m: spray above does not.
pub const FRONT_BAND: f32 = 0.1;
/// Water beyond the front, m² per metre of tank depth: one litre a metre, a film 4 mm deep
/// over 25 cm, about 0.1% of the dam break's column of 1 m².
pub const FRONT_TIP: f32 = 0.001;

/// The front, m from the origin, for particles in a tank whose inside spans `x0..x1` above a
/// floor at `floor`, each particle standing for `particle_area` m² of water: the rightmost `x`
/// with at least [`FRONT_TIP`] of the water within [`FRONT_BAND`] of the floor at or beyond it.
/// Zero when the water on the floor holds less than that.
pub fn front_position(positions: &[Vec2], particle_area: f32, x0: f32, x1: f32, floor: f32) -> f32 {
    if !(x1 > x0 && particle_area > 0.0) {
        return 0.0;
    }
    let mut on_floor: Vec<f32> = positions
        .iter()
        .filter(|p| p.y - floor < FRONT_BAND && p.x.is_finite())
        .map(|p| p.x)
        .collect();
    // The particles from the right that hold the tip's water, the last of them included.
    let count = (FRONT_TIP / particle_area).ceil().max(1.0);
    if count > on_floor.len() as f32 {
        return 0.0;
    }
    let k = count as usize - 1;
    let (_, kth, _) = on_floor.select_nth_unstable_by(k, |a, b| b.total_cmp(a));
    kth.clamp(x0, x1)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A layer `depth` deep from `from` to `to`, particles on a square lattice of `spacing`.
    fn layer(from: f32, to: f32, depth: f32, spacing: f32) -> Vec<Vec2> {
        let mut out = Vec::new();
        let mut x = from + spacing / 2.0;
        while x < to {
            let mut y = spacing / 2.0;
            while y < depth {
                out.push(Vec2::new(x, y));
                y += spacing;
            }
            x += spacing;
        }
        out
    }

    #[test]
    fn front_is_where_the_tip_water_lies_beyond_at_any_resolution() {
        // A layer 5 cm deep ending at 2.5 m: a litre a metre lies in its last 2 cm.
        for spacing in [0.02, 0.01, 0.005, 0.0025] {
            let p = layer(0.0, 2.5, 0.05, spacing);
            let front = front_position(&p, spacing * spacing, 0.0, 6.0, 0.0);
            let expected = 2.5 - FRONT_TIP / 0.05;
            assert!((front - expected).abs() < spacing, "{spacing}: {front}");
        }
    }

    #[test]
    fn a_droplet_ahead_moves_the_front_only_by_its_water_and_spray_above_not_at_all() {
        let s = 0.005;
        let mut p = layer(0.0, 2.0, 0.05, s);
        let alone = front_position(&p, s * s, 0.0, 6.0, 0.0);
        // Spray above the band changes nothing.
        p.extend((0..200).map(|k| Vec2::new(4.0 + k as f32 * 0.005, 0.5)));
        assert_eq!(front_position(&p, s * s, 0.0, 6.0, 0.0), alone);
        // A clump a metre ahead with half the tip's water: the other half still lies in the
        // layer, so the front moves out by 1 cm (half the 2 cm), not by a metre.
        p.extend(layer(3.0, 3.1, 0.005, s));
        let front = front_position(&p, s * s, 0.0, 6.0, 0.0);
        assert!((front - (alone + 0.01)).abs() < s, "{alone} -> {front}");
    }

    #[test]
    fn a_thin_tongue_counts_by_the_water_it_holds() {
        // A film 2 mm deep from 1 m to 3 m holds 0.004 m²: the tip's litre is its last 0.5 m,
        // however thin the film is against a particle.
        for s in [0.001, 0.0005] {
            let mut p = layer(0.0, 1.0, 0.05, s);
            p.extend(layer(1.0, 3.0, 0.002, s));
            let front = front_position(&p, s * s, 0.0, 6.0, 0.0);
            assert!((front - 2.5).abs() < 0.01, "{s}: {front}");
        }
    }

    #[test]
    fn less_water_on_the_floor_than_the_tip_has_no_front() {
        assert_eq!(front_position(&[], 1.0, 0.0, 6.0, 0.0), 0.0);
        // Half a litre a metre on the floor.
        let s = 0.005;
        let p = layer(1.0, 1.1, 0.005, s);
        assert_eq!(front_position(&p, s * s, 0.0, 6.0, 0.0), 0.0);
        // Raised above the band, a whole layer is not on the floor either.
        let high: Vec<Vec2> = layer(0.0, 2.0, 0.05, s)
            .into_iter()
            .map(|q| q + Vec2::new(0.0, 1.0))
            .collect();
        assert_eq!(front_position(&high, s * s, 0.0, 6.0, 0.0), 0.0);
    }
}
