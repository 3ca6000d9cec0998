//! Tests of the conjugate-gradient solve and its preconditioners.

use super::*;
use crate::sim::parallel::Serial;

/// The 1D Poisson problem `−p'' = 1` on 5 unknowns with p = 0 beyond both ends, embedded in a
/// 7×3 grid: its exact solution is `p_k = k(6 − k)/2`.
#[test]
fn pcg_solves_a_small_known_system_exactly() {
    let nx = 7;
    let n = nx * 3;
    let mut system = PressureSystem {
        nx,
        diag: vec![0.0; n],
        rhs: vec![0.0; n],
        ..Default::default()
    };
    let cells: Vec<u32> = (1..6).map(|i| (i + nx) as u32).collect();
    for &c in &cells {
        system.diag[c as usize] = 2.0;
        system.rhs[c as usize] = 1.0;
    }
    let mut p = vec![0.0; n];
    let types = vec![CellType::Fluid; n];
    let out = solve_pcg(
        &system,
        &mut PcgBuffers::default(),
        &mut p,
        &cells,
        GridShape {
            cell_type: &types,
            ny: 3,
        },
        PcgSettings {
            tolerance: 1e-6,
            max_iterations: 50,
            preconditioner: Preconditioner::Mic0,
        },
        &crate::sim::parallel::Serial,
    );
    for k in 1..6 {
        let exact = (k * (6 - k)) as f32 / 2.0;
        assert!(
            (p[k + nx] - exact).abs() < 1e-4,
            "p[{k}] = {} vs {exact}",
            p[k + nx]
        );
    }
    // A tridiagonal system: incomplete Cholesky is exact, so one iteration suffices.
    assert!(out.iterations <= 2, "took {} iterations", out.iterations);
    assert!(out.residual < 1e-6);
}

/// Still water over most of a 420×380 grid (more fluid cells than [`PARALLEL_FLUID`]), with
/// a pseudo-random divergence.
fn big_pool() -> (PressureSystem, Vec<CellType>, Vec<u32>) {
    let (mut system, types) = super::super::multigrid::tests_support::pool(420, 380, 330);
    let cells: Vec<u32> = (0..types.len() as u32)
        .filter(|&c| types[c as usize] == CellType::Fluid)
        .collect();
    for &c in &cells {
        let c = c as usize;
        system.rhs[c] = ((c * 7919) % 101) as f32 / 101.0 - 0.5;
    }
    (system, types, cells)
}

#[test]
fn a_large_solve_is_the_same_on_one_thread_and_on_many() {
    let (system, types, cells) = big_pool();
    assert!(cells.len() >= PARALLEL_FLUID, "{} cells", cells.len());
    fn solve(
        system: &PressureSystem,
        types: &[CellType],
        cells: &[u32],
        exec: &impl Executor,
    ) -> (Vec<f32>, PcgOutcome) {
        let mut p = vec![0.0; types.len()];
        let settings = PcgSettings {
            tolerance: 1e-3,
            max_iterations: 100,
            preconditioner: Preconditioner::Multigrid,
        };
        let shape = GridShape {
            cell_type: types,
            ny: 380,
        };
        let mut buffers = PcgBuffers::default();
        let out = solve_pcg(system, &mut buffers, &mut p, cells, shape, settings, exec);
        (p, out)
    }
    let serial = solve(&system, &types, &cells, &Serial);
    assert!(serial.1.residual <= 1e-3, "residual {}", serial.1.residual);
    let team = crate::sim::team::Team::new(3);
    for (name, threaded) in [
        (
            "scoped threads",
            solve(
                &system,
                &types,
                &cells,
                &crate::sim::parallel::ScopedThreads,
            ),
        ),
        ("a team of three", solve(&system, &types, &cells, &team)),
    ] {
        assert_eq!(serial.1, threaded.1, "{name}");
        assert!(
            serial
                .0
                .iter()
                .zip(&threaded.0)
                .all(|(a, b)| a.to_bits() == b.to_bits()),
            "pressures differ on {name}"
        );
    }
    // Solved: the residual of every fluid cell is within the tolerance of max |b|. It is
    // formed in f64: in f32, `b − A·p` carries a rounding error of a few units in the last
    // place of `diag·p` (pressures up to about 280 here), near the tolerance itself. The
    // solve stops on its updated residual, which drifts from `b − A·p` by rounding, so 10%
    // is allowed for that.
    let p: Vec<f64> = serial.0.iter().map(|&v| v as f64).collect();
    let nx = system.nx;
    let worst = cells
        .iter()
        .map(|&c| {
            let c = c as usize;
            let ap = system.diag[c] as f64 * p[c] - (p[c - 1] + p[c + 1] + p[c - nx] + p[c + nx]);
            (system.rhs[c] as f64 - ap).abs()
        })
        .fold(0.0, f64::max);
    assert!(worst <= 1e-3 * 0.5 * 1.1, "worst residual {worst}");
}
#[test]
fn buffers_left_by_other_water_give_the_same_solve_and_keep_the_residual_zero_outside_the_fluid() {
    let team = crate::sim::team::Team::new(3);
    let settings = PcgSettings {
        tolerance: 1e-3,
        max_iterations: 100,
        preconditioner: Preconditioner::Multigrid,
    };
    // The deep pool first, then a shallower one with a solid block: the first leaves its
    // residual over cells that are air or solid in the second.
    let (deep, deep_types, deep_cells) = big_pool();
    let (mut shallow, mut types) = super::super::multigrid::tests_support::pool(420, 380, 200);
    for j in 60..120 {
        for i in 150..260 {
            types[i + j * 420] = CellType::Solid;
        }
    }
    super::super::multigrid::tests_support::restencil(&mut shallow, &types);
    let cells: Vec<u32> = (0..types.len() as u32)
        .filter(|&c| types[c as usize] == CellType::Fluid)
        .collect();
    for &c in &cells {
        shallow.rhs[c as usize] = ((c as usize * 104_729) % 89) as f32 / 89.0 - 0.5;
    }
    let shape = |types| GridShape {
        cell_type: types,
        ny: 380,
    };
    let mut reused = PcgBuffers::default();
    let mut p = vec![0.0; deep_types.len()];
    solve_pcg(
        &deep,
        &mut reused,
        &mut p,
        &deep_cells,
        shape(&deep_types),
        settings,
        &team,
    );
    let mut p = vec![0.0; types.len()];
    let again = solve_pcg(
        &shallow,
        &mut reused,
        &mut p,
        &cells,
        shape(&types),
        settings,
        &team,
    );
    let mut q = vec![0.0; types.len()];
    let fresh = solve_pcg(
        &shallow,
        &mut PcgBuffers::default(),
        &mut q,
        &cells,
        shape(&types),
        settings,
        &team,
    );
    assert_eq!(again, fresh);
    assert!(p.iter().zip(&q).all(|(a, b)| a.to_bits() == b.to_bits()));
    assert!(again.iterations > 0 && again.residual <= 1e-3, "{again:?}");
    let stray = (0..types.len())
        .filter(|&c| types[c] != CellType::Fluid && reused.residual[c] != 0.0)
        .count();
    assert_eq!(stray, 0, "residual left outside the fluid");
}

#[test]
fn the_solution_step_updates_like_the_plain_loops_and_finds_the_largest_residual() {
    // Lengths around the eight lanes, the largest |r| at every place, a NaN skipped as
    // `f32::max` skips it.
    for n in [0usize, 1, 7, 8, 9, 16, 23, 64, 101] {
        for at in 0..n.max(1) {
            for nan in [false, true] {
                let s: Vec<f32> = (0..n).map(|k| (k as f32 * 0.7).sin()).collect();
                let z: Vec<f32> = (0..n).map(|k| (k as f32 * 1.3).cos() * 0.5).collect();
                let mut r: Vec<f32> = (0..n).map(|k| (k as f32 * 0.3).sin() * 0.1).collect();
                if n > 0 {
                    r[at] = -3.0;
                    if nan {
                        r[(at + 1) % n] = f32::NAN;
                    }
                }
                let mut p: Vec<f32> = (0..n).map(|k| k as f32).collect();
                let (mut p_ref, mut r_ref) = (p.clone(), r.clone());
                let alpha = 0.37;
                let mut max_ref = 0.0f32;
                for k in 0..n {
                    p_ref[k] += alpha * s[k];
                    r_ref[k] -= alpha * z[k];
                    max_ref = max_ref.max(r_ref[k].abs());
                }
                let max = step_solution(&mut p, &mut r, &s, &z, alpha);
                assert_eq!(
                    max.to_bits(),
                    max_ref.to_bits(),
                    "n {n}, at {at}, nan {nan}"
                );
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&p), bits(&p_ref));
                assert_eq!(bits(&r), bits(&r_ref));
            }
        }
    }
}
