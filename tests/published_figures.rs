//! Every accuracy figure the README and `assets/bench/` publish, measured again at the same
//! settings and held to the published value (errors at most 1.5× worse, positions within 5%).
//! The published files come from `flipbox bench`; rerun it and copy `figures.csv` and
//! `stability.md` into `assets/bench/` when the physics changes on purpose.

use flipbox::cli::figures::{FIGURES, measure, parse};
use flipbox::sim::SceneKind;
use flipbox::sim::stability::{StabilityCase, parse_table, run_case};

const FIGURES_CSV: &str = include_str!("../assets/bench/figures.csv");
const STABILITY_MD: &str = include_str!("../assets/bench/stability.md");

#[test]
fn readme_accuracy_figures_hold_at_their_settings() {
    let published = parse(FIGURES_CSV).expect("figures.csv parses");
    assert_eq!(
        published.len(),
        FIGURES.len(),
        "figures.csv does not list every figure"
    );
    // Two groups on two threads: the slosh run is the long one.
    let (a, b) = std::thread::scope(|s| {
        let slow = s.spawn(|| measure("slosh"));
        let rest: Vec<_> = ["still", "dam", "tank_div_rms_pcg", "tank_div_rms_sor"]
            .into_iter()
            .flat_map(measure)
            .collect();
        (slow.join().unwrap(), rest)
    });
    let measured: Vec<_> = a.into_iter().chain(b).collect();
    let mut failures = Vec::new();
    for spec in FIGURES {
        let value = published
            .iter()
            .find(|(k, _)| k == spec.key)
            .map(|(_, v)| *v)
            .unwrap_or_else(|| panic!("{} is not published", spec.key));
        let now = measured
            .iter()
            .find(|(k, _)| *k == spec.key)
            .map(|(_, v)| *v)
            .unwrap_or_else(|| panic!("{} was not measured", spec.key));
        if let Err(e) = spec.bound.check(now, value) {
            failures.push(format!("{}: {e}", spec.key));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn stability_matrix_holds_at_its_published_settings() {
    let published = parse_table(STABILITY_MD).expect("stability.md parses");
    assert_eq!(published.len(), StabilityCase::ALL.len());
    // The matrix is published at resolution 50 over 10 s; the cases run on two threads.
    let rows: Vec<_> = std::thread::scope(|s| {
        let halves: Vec<_> = StabilityCase::ALL
            .chunks(4)
            .map(|cases| {
                s.spawn(move || {
                    cases
                        .iter()
                        .map(|&c| {
                            let tank = flipbox::scene_file::builtin_spec(SceneKind::Tank)
                                .expect("tank.ron parses")
                                .build(Some(50))
                                .expect("tank.ron builds");
                            run_case(c, tank, 10.0)
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        halves.into_iter().flat_map(|h| h.join().unwrap()).collect()
    });
    let mut failures = Vec::new();
    for (row, (label, max_speed, lo, hi, last, div, leaks, non_finite)) in
        rows.iter().zip(&published)
    {
        assert_eq!(row.case.label(), label, "row order changed");
        let mut check = |what: &str, ok: bool| {
            if !ok {
                failures.push(format!("{label}: {what} ({row:?})"));
            }
        };
        // Volumes are published to four decimals: half a unit of the last is rounding.
        let rounding = 1e-4;
        check("max speed", row.max_speed <= 1.5 * max_speed);
        check(
            "volume min",
            1.0 - row.volume.0 <= 1.5 * (1.0 - lo).max(0.0) + rounding,
        );
        check(
            "volume max",
            row.volume.1 - 1.0 <= 1.5 * (hi - 1.0).max(0.0) + rounding,
        );
        check(
            "final volume",
            (1.0 - row.final_volume).abs() <= 1.5 * (1.0 - last).abs() + rounding,
        );
        check("div RMS", row.div_rms <= 1.5 * div);
        check("leaks", row.leaks <= *leaks);
        check("non-finite", row.non_finite <= *non_finite);
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
