//! `ehc sim`'s outputs survive a signal: a run stopped by SIGINT still ends every file on a whole
//! row and its report says `ended_because: "interrupted"`; an earlier run's files are replaced,
//! never left beside the new ones; an unsafe run exits non-zero unless `--allow-unsafe`.
use crate::common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::common::{ehc, text};

fn partial_files(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".partial-"))
        .collect()
}

#[test]
fn a_sim_stopped_by_a_signal_writes_whole_rows_and_says_interrupted() {
    let dir = common::temp_dir("sim-interrupted");
    // An earlier run's files, and one of the user's: the former are replaced, the latter kept.
    std::fs::write(dir.join("report.json"), "{\"stale\": true}").unwrap();
    std::fs::write(dir.join("tags.geojson"), "stale").unwrap();
    std::fs::write(dir.join("notes.txt"), "mine").unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_ehc"))
        .args(["sim", "--duration", "1800", "--out", dir.to_str().unwrap()])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start ehc sim");
    // Wait until rows stream into the trajectory log's temporary file, then interrupt.
    let start = Instant::now();
    loop {
        let streaming = partial_files(&dir).iter().any(|n| {
            n.starts_with(".trajectories") && std::fs::metadata(dir.join(n)).is_ok_and(|m| m.len() > 200_000)
        });
        if streaming {
            break;
        }
        assert!(start.elapsed() < Duration::from_secs(600), "no trajectory rows after 10 min");
        assert!(child.try_wait().unwrap().is_none(), "the run ended before it was interrupted");
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(!dir.join("report.json").exists(), "the earlier run's report is gone once this run starts");
    assert!(!dir.join("tags.geojson").exists());
    let status = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(status.success());
    let out = child.wait_with_output().unwrap();
    let (stdout, stderr) = text(&out);
    assert_eq!(out.status.code(), Some(130), "stdout:\n{stdout}\nstderr:\n{stderr}");
    assert!(stderr.contains("interrupted at"), "{stderr}");

    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["ended_because"], "interrupted");
    let sim_s = report["sim_seconds"].as_f64().unwrap();
    assert!(sim_s > 0.0 && sim_s < 1800.0, "{sim_s}");
    let csv = std::fs::read_to_string(dir.join("trajectories.csv")).unwrap();
    assert!(csv.ends_with('\n'), "the log ends on a whole row");
    let columns = ehc::record::TRAJECTORY_HEADER.split(',').count();
    let mut last_time = 0.0;
    for (i, row) in csv.lines().enumerate().skip(1) {
        assert_eq!(row.split(',').count(), columns, "row {i} is cut: {row}");
        last_time = row.split(',').next().unwrap().parse::<f64>().unwrap();
    }
    assert!((last_time - sim_s).abs() < 1.0, "the log runs to the report's end: {last_time} vs {sim_s}");
    for f in ehc::run::RUN_OUTPUTS {
        assert!(dir.join(f).exists(), "{f} written");
    }
    assert_eq!(std::fs::read_to_string(dir.join("notes.txt")).unwrap(), "mine");
    assert!(partial_files(&dir).is_empty(), "temporaries left: {:?}", partial_files(&dir));
}

#[test]
fn an_unsafe_run_exits_non_zero_unless_allowed() {
    let dir = common::temp_dir("sim-unsafe");
    // An elephant grazing on the home pad: the drone starts within the 10 m bound.
    let scenario = dir.join("unsafe.toml");
    std::fs::write(
        &scenario,
        "[scenario]\nname = \"elephant-on-the-pad\"\ndescription = \"an elephant beside the pad\"\nduration_s = 3.0\n\n\
         [[sim.herds]]\nsize = 1\ncenter_m = [-16.0, -15.0]\nheading_deg = 0.0\ndrive = \"graze\"\nspread_m = 0.0\n",
    )
    .unwrap();
    let out = dir.join("out");
    let args = ["sim", "--scenario", scenario.to_str().unwrap(), "--out", out.to_str().unwrap()];
    let o = ehc(&args);
    let (_, stderr) = text(&o);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("the run was unsafe") && stderr.contains("of an elephant"), "{stderr}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert!(report["safety_violations"][0].as_str().unwrap().contains("within"), "{report}");
    let mut allowed = args.to_vec();
    allowed.push("--allow-unsafe");
    let o = ehc(&allowed);
    assert!(o.status.success(), "{}", text(&o).1);
    assert!(text(&o).1.contains("unsafe run (allowed by --allow-unsafe)"));
}
