//! CFL sub-stepping: split a step only when something would cross too many cells in it.
//!
//! Particles and obstacles that move more than a cell or two per step skip past the grid's
//! information and through thin walls of water. Bridson (*Fluid Simulation for Computer
//! Graphics*, §3.2) picks the sub-step from the largest speed; here a step of `dt` is cut into
//! `ceil(max_speed·dt / (max_cfl·h))` equal sub-steps, capped so a huge `dt` degrades instead of
//! stalling. At the default 60 Hz and `max_cfl` 5 the tank rarely needs more than one.

/// Sub-steps needed for `dt` when the fastest thing moves at `max_speed` m/s on cells of size
/// `cell_size`, between 1 and `max_substeps`.
pub fn substeps(max_speed: f32, dt: f32, cell_size: f32, max_cfl: f32, max_substeps: u32) -> u32 {
    if !(max_speed.is_finite() && dt > 0.0) {
        return max_substeps.max(1);
    }
    let cells = max_speed * dt / (max_cfl * cell_size);
    (cells.ceil() as u32).clamp(1, max_substeps.max(1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slow_flow_takes_one_step_and_fast_flow_splits() {
        assert_eq!(substeps(0.5, 1.0 / 60.0, 0.03, 2.0, 10), 1);
        // 10 m/s over 1/60 s is 5.6 cells of 3 cm: three sub-steps of at most 2 cells.
        assert_eq!(substeps(10.0, 1.0 / 60.0, 0.03, 2.0, 10), 3);
        assert_eq!(substeps(1000.0, 0.1, 0.03, 2.0, 10), 10);
        assert_eq!(substeps(f32::NAN, 0.1, 0.03, 2.0, 10), 10);
    }
}
