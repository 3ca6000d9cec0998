//! Tests of the speed/accuracy points: forced settings on every scene, medians against slow spells.

use super::*;
use bevy::prelude::default;

#[test]
fn a_boundary_point_forces_its_free_surface_on_every_scene() {
    // The still scene's file asks for the sub-cell surface: forcing it changes nothing,
    // forcing the cell-centre surface changes the run.
    let d = FluidSettings::default();
    let run = |surface| {
        let forced = Forced {
            surface,
            ..Forced::default()
        };
        run_scene_with(&d, SceneKind::Still, 24, 30, None, forced)
    };
    let speeds = |h: &[StepDiagnostics]| h.iter().map(|d| d.rms_speed).collect::<Vec<_>>();
    let (file, sub_cell, cell) = (run(None), run(Some(true)), run(Some(false)));
    assert_eq!(speeds(&file), speeds(&sub_cell));
    assert_ne!(speeds(&file), speeds(&cell));
    // And the chart has the three boundary points.
    let labels: Vec<String> = configs(false)
        .into_iter()
        .filter(|c| c.group == "boundary")
        .map(|c| c.label)
        .collect();
    assert_eq!(
        labels,
        ["cell surface", "sub-cell surface", "obstacles cut faces"]
    );
}

#[test]
fn the_cut_faces_point_cuts_the_tanks_obstacle_over_its_scene_file() {
    // The tank's file keeps its obstacle voxelised; the point's run cuts its faces (the
    // projection then has cut rows, and the flow differs), and forcing voxels changes nothing.
    let d = FluidSettings::default();
    let run = |cut_faces| {
        let forced = Forced {
            cut_faces,
            ..Forced::default()
        };
        run_scene_with(&d, SceneKind::Tank, 24, 20, None, forced)
    };
    let energy = |h: &[StepDiagnostics]| h.iter().map(|d| d.kinetic_energy).collect::<Vec<_>>();
    let (file, cut, voxel) = (run(None), run(Some(true)), run(Some(false)));
    assert_eq!(energy(&file), energy(&voxel));
    assert_ne!(energy(&file), energy(&cut));
    let point = configs(false)
        .into_iter()
        .find(|c| c.label == "obstacles cut faces")
        .expect("the chart has a cut-faces point");
    assert_eq!(point.forced.cut_faces, Some(true));
}

#[test]
fn an_advection_point_forces_its_moves_on_every_scene() {
    // The tank's file asks for midpoint moves: forcing them changes nothing, forcing Euler
    // changes the run; the still scene's file asks for Euler, and forcing midpoint moves
    // changes it.
    let d = FluidSettings::default();
    let run = |scene, midpoint| {
        let forced = Forced {
            midpoint,
            ..Forced::default()
        };
        let h = run_scene_with(&d, scene, 24, 30, None, forced);
        h.iter().map(|d| d.rms_speed).collect::<Vec<_>>()
    };
    let tank = run(SceneKind::Tank, None);
    assert_eq!(tank, run(SceneKind::Tank, Some(true)));
    assert_ne!(tank, run(SceneKind::Tank, Some(false)));
    assert_ne!(
        run(SceneKind::Still, None),
        run(SceneKind::Still, Some(true))
    );
    let labels: Vec<String> = configs(true)
        .into_iter()
        .filter(|c| c.group == "advection")
        .map(|c| c.label)
        .collect();
    assert_eq!(labels, ["Euler moves", "midpoint moves"]);
}

#[test]
fn a_stalled_step_moves_the_mean_step_time_but_not_the_median() {
    let steps = |ms: &[f32]| -> Vec<StepDiagnostics> {
        ms.iter()
            .map(|&step_ms| StepDiagnostics {
                step_ms,
                ..default()
            })
            .collect()
    };
    // Five steps of 2 ms and one stall of 200 ms: the median is 2, the mean 35.
    let h = steps(&[2.0, 2.0, 200.0, 2.0, 2.0, 2.0]);
    assert_eq!(median(&h, |d| d.step_ms), 2.0);
    assert!(mean(&h, |d| d.step_ms) > 30.0);
    // The upper middle of an even count, as the scaling chart takes it; none is 0.
    assert_eq!(median(&steps(&[4.0, 1.0, 3.0, 2.0]), |d| d.step_ms), 3.0);
    assert_eq!(median(&[], |d| d.step_ms), 0.0);
}

#[test]
fn a_point_in_a_slow_spell_takes_the_median_of_its_rounds() {
    // Point 0 ran its first timing in a slow spell (9 ms), then 4 and 5; point 1 was steady.
    let mut first = vec![
        Measured {
            ms_per_step: 9.0,
            ..default()
        },
        Measured {
            ms_per_step: 3.0,
            ..default()
        },
    ];
    median_of_rounds(&mut first, &[vec![4.0, 3.1], vec![5.0, 2.9]]);
    assert_eq!(first[0].ms_per_step, 5.0);
    assert_eq!(first[1].ms_per_step, 3.0);
    // No rounds (`--quick`): the first timing stands.
    let mut alone = vec![Measured {
        ms_per_step: 9.0,
        ..default()
    }];
    median_of_rounds(&mut alone, &[]);
    assert_eq!(alone[0].ms_per_step, 9.0);
}
