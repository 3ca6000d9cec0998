use super::super::Multigrid;
use super::super::tests_support::pool;
use super::*;
use crate::sim::CellType;
use crate::sim::parallel::{ScopedThreads, Serial, Threads};

/// The finest level of a pool with holes: air pockets and a solid block inside the water,
/// so spans hold cells that are not fluid; `x` and `b` pseudo-random on the fluid.
fn holey_level() -> Level {
    let (nx, ny) = (203, 121);
    let (mut system, mut types) = pool(nx, ny, 90);
    for j in 30..45 {
        for i in 60..75 {
            types[i + j * nx] = CellType::Solid;
        }
    }
    for k in 0..40 {
        let c = (17 + k * 13) + (20 + k % 60) * nx;
        types[c] = CellType::Air;
    }
    for c in 0..nx * ny {
        system.diag[c] = 0.0;
        if types[c] == CellType::Fluid {
            let open = |k: usize| (types[k] != CellType::Solid) as u32 as f32;
            system.diag[c] = open(c - 1) + open(c + 1) + open(c - nx) + open(c + nx);
        }
    }
    let mut mg = Multigrid::default();
    mg.build(
        &system,
        &types,
        &super::super::tests_support::fluid_of(&system),
        ny,
    );
    let mut level = mg.levels.swap_remove(0);
    for &c in &level.cells {
        let c = c as usize;
        level.x[c] = ((c * 7919) % 211) as f32 / 211.0 - 0.5;
        level.b[c] = ((c * 104_729) % 197) as f32 / 197.0 - 0.5;
    }
    assert!(
        level.span_cells > level.cells.len(),
        "no holes in the spans"
    );
    level
}

#[test]
fn dense_sweeps_and_residuals_agree_bit_for_bit_on_every_kernel_and_executor() {
    let run = |kernels: Kernels, threads: bool| {
        let mut level = holey_level();
        for red in [true, false, false, true] {
            if threads {
                sweep_with(&mut level, red, &ScopedThreads, kernels);
            } else {
                sweep_with(&mut level, red, &Serial, kernels);
            }
        }
        if threads {
            residual_with(&mut level, &ScopedThreads, kernels);
        } else {
            residual_with(&mut level, &Serial, kernels);
        }
        (level.x, level.r, level.cells, level.kind)
    };
    let portable = Kernels {
        avx2: false,
        parallel_span: usize::MAX,
    };
    let reference = run(portable, false);
    let parallel = |k: Kernels| Kernels {
        parallel_span: 0,
        ..k
    };
    for (kernels, threads) in [
        (Kernels::best(&Serial), false),
        (parallel(portable), true),
        (parallel(Kernels::best(&Serial)), true),
    ] {
        let out = run(kernels, threads);
        assert!(
            out.0
                .iter()
                .zip(&reference.0)
                .all(|(a, b)| a.to_bits() == b.to_bits()),
            "x differs with {kernels:?}, threads {threads}"
        );
        assert!(
            out.1
                .iter()
                .zip(&reference.1)
                .all(|(a, b)| a.to_bits() == b.to_bits()),
            "r differs with {kernels:?}, threads {threads}"
        );
    }
    // Cells that are not fluid stay at zero, and the residual is zero there.
    let (x, r, cells, kind) = reference;
    assert!(cells.len() > 10_000);
    for c in 0..x.len() {
        if kind[c] != super::super::FLUID {
            assert_eq!(x[c], 0.0, "x at non-fluid cell {c}");
            assert_eq!(r[c], 0.0, "residual at non-fluid cell {c}");
        }
    }
}

#[test]
fn a_pair_of_half_sweeps_is_both_half_sweeps_bit_for_bit_on_every_kernel_and_executor() {
    let portable = Kernels {
        avx2: false,
        parallel_span: usize::MAX,
    };
    let best = Kernels::best(&Serial);
    let banded = |k: Kernels| Kernels {
        parallel_span: 0,
        ..k
    };
    for red_first in [true, false] {
        let mut reference = holey_level();
        sweep_with(&mut reference, red_first, &Serial, portable);
        sweep_with(&mut reference, !red_first, &Serial, portable);
        for (kernels, threads) in [
            (portable, false),
            (best, false),
            (banded(portable), true),
            (banded(best), true),
        ] {
            let mut level = holey_level();
            if threads {
                // A team of three whatever the machine, so the bands run beside each other.
                let team = crate::sim::team::Team::new(3);
                assert!(parallel(&level, &team, kernels));
                sweep_pair_with(&mut level, red_first, &team, kernels);
            } else {
                sweep_pair_with(&mut level, red_first, &Serial, kernels);
            }
            assert!(
                level
                    .x
                    .iter()
                    .zip(&reference.x)
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "red first {red_first}: x differs with {kernels:?}, threads {threads}"
            );
        }
    }
}

#[test]
fn a_half_sweep_is_gauss_seidel_on_its_colour_only() {
    let mut level = holey_level();
    let before = level.x.clone();
    sweep(&mut level, true, &Serial);
    let nx = level.nx;
    for &c in &level.cells {
        let c = c as usize;
        let (i, j) = (c % nx, c / nx);
        if (i + j) % 2 == 0 {
            let expect =
                (level.b[c] + before[c - 1] + before[c + 1] + before[c - nx] + before[c + nx])
                    * level.inv_diag[c];
            assert_eq!(level.x[c], expect, "red cell {c}");
        } else {
            assert_eq!(level.x[c], before[c], "black cell {c} moved");
        }
    }
}

#[test]
fn bands_share_the_water_not_the_rows_among_the_threads() {
    // 120 rows, water in the lower 40 (spans of 100 cells), air above: the rows cut evenly
    // would give the upper two thirds of the threads nothing to do.
    let spans: Vec<[u32; 2]> = (0..120)
        .map(|j| {
            if (1..=40).contains(&j) {
                [1, 101]
            } else {
                [0, 0]
            }
        })
        .collect();
    for threads in [1, 2, 4, 8, 16, 64] {
        let bands: Vec<(usize, usize)> = bands_of(&spans, &Threads(threads)).collect();
        let pieces = threads.min(PIECES);
        assert_eq!(bands.len(), pieces, "{threads} threads: {bands:?}");
        // Every row from 1 to ny − 2, once, in order.
        assert_eq!(bands[0].0, 1);
        assert_eq!(bands[pieces - 1].1, 119);
        assert!(
            bands
                .windows(2)
                .all(|w| w[0].1 == w[1].0 && w[0].0 < w[0].1)
        );
        // Each band's share of the span cells and rows' cost, within a row's worth.
        let cost = |(j0, j1): (usize, usize)| -> usize {
            (j0..j1)
                .map(|j| (spans[j][1] - spans[j][0]) as usize + ROW_COST)
                .sum()
        };
        let total = cost((1, 119));
        for &b in &bands {
            let share = total / pieces;
            assert!(
                cost(b).abs_diff(share) <= 108,
                "{threads} threads: band {b:?} costs {} of {share}",
                cost(b)
            );
        }
    }
}
