//! Two runs with the same seed are identical in every simulated quantity; another seed differs.
use crate::common;

use ehc::config::load_scenario;
use ehc::run::{RunOptions, run_scenario};

fn run(seed: u64, tag: &str) -> (Vec<u8>, serde_json::Value) {
    let mut cfg = load_scenario(None).unwrap();
    cfg.core.seed = seed;
    let dir = common::temp_dir(tag);
    let options = RunOptions { out_dir: Some(dir.clone()), duration_s: Some(240.0), ..Default::default() };
    run_scenario(&cfg, &options).unwrap();
    let csv = std::fs::read(dir.join("trajectories.csv")).unwrap();
    let mut report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    // Only the wall-clock fields may differ between runs.
    let obj = report.as_object_mut().unwrap();
    assert!(obj.remove("wall_seconds").is_some());
    assert!(obj.remove("real_time_factor").is_some());
    assert!(dir.join("map.png").metadata().unwrap().len() > 10_000);
    (csv, report)
}

#[test]
fn same_seed_same_run_other_seed_other_run() {
    let (csv_a, report_a) = run(7, "det-a");
    let (csv_b, report_b) = run(7, "det-b");
    assert!(csv_a.len() > 100_000, "a real trajectory log: {} bytes", csv_a.len());
    assert!(csv_a == csv_b, "trajectories.csv differs between two runs with seed 7");
    assert_eq!(report_a, report_b);
    assert_eq!(report_a["steps"], 7200);

    let (csv_c, report_c) = run(8, "det-c");
    assert!(csv_a != csv_c, "seed 8 gave the same trajectories as seed 7");
    assert_ne!(report_a["outcome"], report_c["outcome"]);
}
