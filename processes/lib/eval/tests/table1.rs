//! End-to-end behaviour of the evaluation: small runs of both modes write every output, and
//! the same seed gives the same table.

use eval::{report, run_table1, Mode, Table1Options};

fn small(mode: Mode, seed: u64) -> Table1Options {
    let mut options = Table1Options {
        configs: 2,
        seed,
        mode,
        ..Table1Options::default()
    };
    if mode == Mode::Receding {
        options.receding.duration_s = 4.0;
    }
    options
}

#[test]
fn small_runs_of_both_modes_write_every_output_file() {
    let dir = tempfile::tempdir().unwrap();
    for mode in [Mode::Single, Mode::Receding] {
        let outcome = run_table1(&small(mode, 5), &|_| {}).unwrap();
        assert_eq!(outcome.runs.len(), 2 * 2 * 3);
        assert_eq!(outcome.table.cells.len(), 6);
        let files = report::write_outputs(&outcome, dir.path()).unwrap();
        let m = mode.label();
        let mut expected = vec![
            format!("{m}_table1.md"),
            format!("{m}_runs.csv"),
            format!("{m}_runs.json"),
            format!("{m}_visibility.png"),
        ];
        for l in [1, 20, 40] {
            expected.push(format!("{m}_spheres{l}_top.png"));
            expected.push(format!("{m}_spheres{l}_side.png"));
        }
        for name in expected {
            let path = dir.path().join(&name);
            assert!(files.contains(&path), "{name} not reported");
            assert!(
                std::fs::metadata(&path).unwrap().len() > 100,
                "{name} is empty"
            );
        }
        let csv = std::fs::read_to_string(dir.path().join(format!("{m}_runs.csv"))).unwrap();
        assert_eq!(csv.lines().count(), 1 + 12);
        let json: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.path().join(format!("{m}_runs.json"))).unwrap(),
        )
        .unwrap();
        assert_eq!(json["runs"].as_array().unwrap().len(), 12);
    }
}

#[test]
fn same_seed_gives_the_same_table() {
    let strip = |mode| {
        let o = run_table1(&small(mode, 11), &|_| {}).unwrap();
        // Plan times are wall-clock; everything else must repeat exactly.
        o.runs
            .iter()
            .map(|r| {
                (
                    r.spheres,
                    r.config,
                    r.setting,
                    r.visibility_pct,
                    r.mean_shot_distance_m,
                    r.min_clearance_m,
                    r.collision,
                    r.iterations_mean,
                )
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(strip(Mode::Single), strip(Mode::Single));
    let other = run_table1(&small(Mode::Single, 12), &|_| {}).unwrap();
    let first = run_table1(&small(Mode::Single, 11), &|_| {}).unwrap();
    assert_ne!(
        first
            .runs
            .iter()
            .map(|r| r.mean_shot_distance_m)
            .collect::<Vec<_>>(),
        other
            .runs
            .iter()
            .map(|r| r.mean_shot_distance_m)
            .collect::<Vec<_>>()
    );
}
