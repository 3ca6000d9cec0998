use super::*;
use crate::sim::{SceneKind, test_scenes};

/// The tank at res 20 resumed from one resting particle and `flow`.
fn resumed(flow: Flow) -> Result<Scene, SceneError> {
    let mut spec = test_scenes::spec(SceneKind::Tank);
    let fresh = spec.build(Some(20)).expect("builds");
    spec.snapshot = Some(ParticleSnapshot {
        resolution: 20,
        time: 1.0,
        steps: 60,
        positions: vec![fresh.positions[0]],
        velocities: vec![Vec2::ZERO],
        affine: Vec::new(),
        pressure: Vec::new(),
        flow,
    });
    spec.build(Some(20))
}

#[test]
fn a_snapshots_flow_must_cover_every_cell_with_finite_velocities_and_known_flags() {
    let cells = {
        let s = test_scenes::spec(SceneKind::Tank).build(Some(20)).unwrap();
        s.cells.0 * s.cells.1
    };
    let good = Flow {
        u: vec![0.5; cells],
        v: vec![-0.25; cells],
        known: vec![3; cells],
    };
    assert_eq!(resumed(good.clone()).expect("resumes").flow, good);
    assert!(resumed(Flow::default()).expect("resumes").flow.is_empty());
    let short = Flow {
        known: vec![3; cells - 1],
        ..good.clone()
    };
    assert_eq!(resumed(short).unwrap_err().key, "snapshot.flow");
    let mut nan = good.clone();
    nan.v[7] = f32::NAN;
    let err = resumed(nan).unwrap_err();
    assert_eq!(err.key, format!("snapshot.flow value {}", cells + 7));
    let mut flags = good;
    flags.known[5] = 4;
    assert_eq!(resumed(flags).unwrap_err().key, "snapshot.flow.known[5]");
}
