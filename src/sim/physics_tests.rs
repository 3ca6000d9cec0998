//! Scenario tests of the core: each runs a scene and asserts a physical quantity.

use super::*;
use glam::Vec2;

/// A scene at `resolution`, ready to step.
pub(super) fn scene(kind: SceneKind, resolution: u32) -> Simulation {
    super::test_scenes::simulation(kind, resolution)
}

fn run_for(sim: &mut Simulation, seconds: f32, dt: f32) -> Vec<StepDiagnostics> {
    let steps = (seconds / dt).round() as usize;
    (0..steps).map(|_| *sim.step(dt)).collect()
}

#[test]
fn still_water_stays_still() {
    let mut sim = scene(SceneKind::Still, 50);
    assert_eq!(sim.params.solver, PressureSolver::Pcg);
    let history = run_for(&mut sim, 5.0, 1.0 / 60.0);
    let last = history.last().unwrap();
    assert!(
        last.rms_speed < 1e-3,
        "RMS speed after 5 s: {} m/s",
        last.rms_speed
    );
    assert!(
        (last.surface_left - 0.5).abs() < 0.02,
        "surface at {} m",
        last.surface_left
    );
    assert!(history.iter().all(|d| d.leaks == 0));
}

#[test]
fn volume_is_kept_while_sloshing() {
    let mut sim = scene(SceneKind::Slosh, 40);
    let history = run_for(&mut sim, 30.0, 1.0 / 60.0);
    let (lo, hi) = history.iter().fold((f32::MAX, f32::MIN), |(lo, hi), d| {
        (lo.min(d.volume_ratio), hi.max(d.volume_ratio))
    });
    assert!(
        lo > 0.99 && hi < 1.01,
        "volume ratio ranged {lo:.4}..{hi:.4}"
    );
    // It really sloshed: the surface at the walls moved.
    let swing = history
        .iter()
        .map(|d| d.surface_left - d.surface_right)
        .fold(0.0f32, |m, s| m.max(s.abs()));
    assert!(swing > 0.03, "surface difference only reached {swing} m");
}

#[test]
fn projection_meets_the_tolerance_in_a_running_scene() {
    let mut sim = scene(SceneKind::DamBreak, 40);
    sim.params.drift_compensation = false;
    sim.params.tolerance = 1e-4;
    for d in run_for(&mut sim, 0.5, 1.0 / 60.0) {
        assert!(
            d.solver_residual <= 1e-4,
            "step {}: residual {}",
            d.step,
            d.solver_residual
        );
    }
    // The divergence left behind is tiny next to the flow's own scale (speed / cell size).
    let d = sim.diagnostics;
    let scale = d.max_speed / sim.state.grid.cell_size;
    assert!(
        d.div_max < 1e-3 * scale,
        "div_max {} against {scale}",
        d.div_max
    );
}

#[test]
fn sor_with_few_iterations_leaves_more_divergence_than_pcg() {
    let mut pcg = scene(SceneKind::DamBreak, 40);
    let mut sor = scene(SceneKind::DamBreak, 40);
    sor.params.solver = PressureSolver::Sor;
    sor.params.sor_iterations = 20;
    let a = run_for(&mut pcg, 0.5, 1.0 / 60.0);
    let b = run_for(&mut sor, 0.5, 1.0 / 60.0);
    let mean = |h: &[StepDiagnostics]| h.iter().map(|d| d.div_rms).sum::<f32>() / h.len() as f32;
    assert!(
        mean(&b) > 5.0 * mean(&a),
        "SOR-20 div {} vs PCG {}",
        mean(&b),
        mean(&a)
    );
}

#[test]
fn fast_obstacle_through_water_leaks_nothing() {
    let mut sim = scene(SceneKind::Tank, 100);
    sim.obstacles[0].position = Vec2::new(0.3, 1.0);
    sim.obstacles[0].velocity = Vec2::new(10.0, 0.0);
    let before: f32 = sim.positions.iter().map(|p| p.x).sum();
    let mut substeps = 0;
    for _ in 0..20 {
        let d = *sim.step(1.0 / 60.0);
        assert_eq!(d.leaks, 0, "step {}", d.step);
        assert!(!d.has_nan());
        substeps = substeps.max(d.substeps);
        // Sweep back and forth through the block.
        let o = &mut sim.obstacles[0];
        if o.position.x > 3.0 {
            o.velocity.x = -10.0;
        } else if o.position.x < 0.4 {
            o.velocity.x = 10.0;
        }
    }
    assert!(
        substeps >= 2,
        "10 m/s should force sub-steps, got {substeps}"
    );
    assert!(sim.positions.iter().all(|p| p.is_finite()));
    let after: f32 = sim.positions.iter().map(|p| p.x).sum();
    assert!(after != before, "the obstacle moved no water");
}

#[test]
fn pic_loses_more_kinetic_energy_than_flip() {
    let mut energies = Vec::new();
    for flip_ratio in [0.0, 1.0] {
        let mut sim = scene(SceneKind::DamBreak, 40);
        // The blend, whatever transfer the scene file chooses.
        sim.params.transfer = Transfer::Flip;
        sim.params.flip_ratio = flip_ratio;
        let history = run_for(&mut sim, 0.6, 1.0 / 60.0);
        energies.push(history.iter().map(|d| d.kinetic_energy).sum::<f32>());
    }
    let (pic, flip) = (energies[0], energies[1]);
    assert!(pic < 0.97 * flip, "PIC kept {pic:.1}, FLIP {flip:.1}");
}

#[test]
fn large_time_step_stays_stable_by_substepping() {
    let mut sim = scene(SceneKind::DamBreak, 40);
    let history = run_for(&mut sim, 2.0, 0.1);
    assert!(
        history.iter().any(|d| d.substeps > 1),
        "dt = 0.1 s never sub-stepped"
    );
    for d in &history {
        assert!(!d.has_nan() && d.leaks == 0, "step {}: {d:?}", d.step);
        assert!(
            d.max_speed < 15.0,
            "step {}: max speed {}",
            d.step,
            d.max_speed
        );
        assert!(
            d.volume_ratio > 0.9,
            "step {}: volume {}",
            d.step,
            d.volume_ratio
        );
    }
}

#[test]
fn dam_break_front_follows_martin_and_moyce_and_never_moves_back() {
    // Martin & Moyce (1952), square column: Z = x/a ≈ 2.56 at T = t·√(2g/a) ≈ 2.2, i.e. t = 0.5 s for a = 1 m.
    // Inviscid solvers lead the experiment by some 5–10% (gate removal, bed friction).
    // Res 128 from starts jittered by a quarter radius: there the bin measure before this one
    // fell back by up to 10 cm when a bin at the tongue's tip went dry.
    let runs = [40, 48, 64, 96]
        .map(|res| (res, None))
        .into_iter()
        .chain((1..=4).map(|seed| (128, Some(seed))));
    for (res, seed) in runs {
        let mut sim = scene(SceneKind::DamBreak, res);
        if let Some(seed) = seed {
            super::scene::jitter(&mut sim.positions, sim.state.particle_radius, seed);
        }
        // 0.9 s: with the scene's APIC the front reaches the far wall just before 1 s.
        let history = run_for(&mut sim, 0.9, 1.0 / 60.0);
        if res == 48 {
            let front = history[29].front_x;
            assert!(
                (2.45..2.95).contains(&front),
                "front at {front} m after 0.5 s"
            );
        }
        let last = history.last().unwrap().front_x;
        assert!(last < 5.9, "res {res}: reached the wall already: {last}");
        // Until it reaches the far wall at 6 m, the front never moves back at all: water only
        // arrives beyond any point of a surge that runs right.
        for w in history.windows(2) {
            assert!(
                w[1].front_x >= w[0].front_x,
                "res {res}, seed {seed:?}: the front retreated from {} to {} m at step {}",
                w[0].front_x,
                w[1].front_x,
                w[1].step
            );
        }
    }
}

#[test]
fn same_scene_and_settings_give_a_bit_identical_state() {
    let hash = |transfer| {
        let mut sim = scene(SceneKind::Tank, 30);
        sim.params.transfer = transfer;
        sim.obstacles[0].velocity = Vec2::new(-2.0, 0.5);
        run_for(&mut sim, 0.5, 1.0 / 60.0);
        sim.state_hash()
    };
    assert_eq!(hash(Transfer::Flip), hash(Transfer::Flip));
    assert_eq!(hash(Transfer::Apic), hash(Transfer::Apic));
    assert_ne!(hash(Transfer::Flip), hash(Transfer::Apic));
}

#[test]
fn apic_runs_the_dam_break_without_leaks_or_blow_up() {
    let mut sim = scene(SceneKind::DamBreak, 40);
    sim.params.transfer = Transfer::Apic;
    for d in run_for(&mut sim, 1.0, 1.0 / 60.0) {
        assert!(!d.has_nan() && d.leaks == 0 && d.max_speed < 12.0, "{d:?}");
    }
}

#[test]
fn without_fluid_solve_raised_water_falls_back_and_rests() {
    let mut sim = scene(SceneKind::Still, 30);
    sim.params.fluid_solve = false;
    let mean_y = |sim: &Simulation| {
        sim.positions.iter().map(|p| p.y).sum::<f32>() / sim.positions.len() as f32
    };
    let resting = mean_y(&sim);
    for p in &mut sim.positions {
        p.y += 0.3;
    }
    let history = run_for(&mut sim, 2.0, 1.0 / 60.0);
    // Free fall from 0.3 m takes 0.25 s and reaches about 2.4 m/s.
    let fastest = history.iter().map(|d| d.max_speed).fold(0.0, f32::max);
    assert!(fastest > 2.0, "never fell: fastest {fastest} m/s");
    // Without pressure it lands as a loose granular pile, higher than packed water but settled.
    assert!(
        mean_y(&sim) < resting + 0.3,
        "mean height {} vs {resting}",
        mean_y(&sim)
    );
    let last = history.last().unwrap();
    assert!(history.iter().all(|d| d.leaks == 0 && !d.has_nan()));
    // Two separation passes cannot settle a pile exactly: it jitters (about 0.7 m/s RMS here),
    // but boundedly, where velocities used to grow by g·dt every step.
    let late = history[history.len() - 30..]
        .iter()
        .map(|d| d.rms_speed)
        .fold(0.0, f32::max);
    assert!(
        late < 1.0,
        "the pile keeps moving at RMS {late} m/s (max {})",
        last.max_speed
    );
    assert!(last.max_speed < 4.0, "max speed {}", last.max_speed);
}

#[test]
fn stability_matrix_keeps_defaults_bounded_and_flags_bad_settings() {
    use stability::{StabilityCase, run_case, table};
    let rows: Vec<_> = StabilityCase::ALL
        .iter()
        .map(|&c| {
            run_case(
                c,
                super::test_scenes::spec(SceneKind::Tank)
                    .build(Some(40))
                    .unwrap(),
                10.0,
            )
        })
        .collect();
    println!("{}", table(&rows));
    let row = |c: StabilityCase| *rows.iter().find(|r| r.case == c).unwrap();
    for r in &rows {
        // Whatever the setting, the state is never corrupted: no NaN, nothing inside a solid,
        // speeds bounded (a wall moving at v can throw water at up to about 2v).
        assert!(!r.nan, "{}: NaN", r.case.label());
        assert_eq!(r.leaks, 0, "{}: leaks", r.case.label());
        let drag: f32 = if r.case == StabilityCase::FastObstacle {
            20.0
        } else {
            4.0
        };
        assert!(
            r.max_speed < 3.0 * drag.max(10.0),
            "{}: max speed {}",
            r.case.label(),
            r.max_speed
        );
    }
    let defaults = row(StabilityCase::Defaults);
    assert!(
        defaults.volume.0 > 0.97 && defaults.volume.1 < 1.02,
        "defaults volume {:?}",
        defaults.volume
    );
    for bounded in [
        StabilityCase::PureFlip,
        StabilityCase::LargeStep,
        StabilityCase::FastObstacle,
    ] {
        let r = row(bounded);
        assert!(
            r.volume.0 > 0.9,
            "{}: volume fell to {}",
            r.case.label(),
            r.volume.0
        );
    }
    assert!(
        row(StabilityCase::LargeStep).substeps > 1,
        "dt 0.1 s must sub-step"
    );
    // Known-bad settings show up in the diagnostics instead of passing silently.
    let sor5 = row(StabilityCase::Sor5);
    assert!(
        sor5.div_rms > 10.0 * defaults.div_rms,
        "SOR-5 divergence {} vs {}",
        sor5.div_rms,
        defaults.div_rms
    );
    let sor20 = row(StabilityCase::Sor20);
    assert!(
        sor20.div_rms > 3.0 * defaults.div_rms,
        "SOR-20 divergence {} vs {}",
        sor20.div_rms,
        defaults.div_rms
    );
    // The tank moves its particles by the midpoint rule, which holds the volume without drift
    // compensation: switched off, the lowest volume is within half a percent of the defaults'.
    let no_drift = row(StabilityCase::NoDrift);
    assert!(
        no_drift.volume.0 > defaults.volume.0 - 0.005,
        "drift off: volume {:?} vs {:?}",
        no_drift.volume,
        defaults.volume
    );
    // With Euler moves it is a bad setting, and the volume shows it.
    let euler = || {
        let mut spec = super::test_scenes::spec(SceneKind::Tank);
        spec.advection = Advection::Euler;
        spec.build(Some(40)).unwrap()
    };
    let euler_defaults = run_case(StabilityCase::Defaults, euler(), 10.0);
    let euler_no_drift = run_case(StabilityCase::NoDrift, euler(), 10.0);
    assert!(
        euler_no_drift.volume.0 < euler_defaults.volume.0 - 0.01,
        "Euler, drift off: volume {:?} vs {:?}",
        euler_no_drift.volume,
        euler_defaults.volume
    );
}
