//! The `ehc` command line: a normal run, and clear errors (never a panic) for bad input.
use crate::common;

use std::process::Output;

use crate::common::ehc;

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn assert_clean_failure(o: &Output, must_mention: &[&str]) {
    let err = stderr(o);
    // 1: the input was refused; 2: a command-line usage error (clap's convention).
    assert!(matches!(o.status.code(), Some(1) | Some(2)), "exit code {:?}; stderr: {err}", o.status.code());
    assert!(!err.contains("panicked"), "panic: {err}");
    assert!(err.starts_with("error: "), "{err}");
    for m in must_mention {
        assert!(err.contains(m), "error should mention {m:?}: {err}");
    }
}

#[test]
fn sim_writes_report_trajectories_and_map() {
    let dir = common::temp_dir("cli-run");
    let out = dir.join("out");
    let o = ehc(&["sim", "--seed", "3", "--duration", "90", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["scenario"], "default");
    assert_eq!(report["seed"], 3);
    assert!((report["sim_seconds"].as_f64().unwrap() - 90.0).abs() < 0.05);
    assert!(report["real_time_factor"].as_f64().unwrap() > 1.0);
    let csv = std::fs::read_to_string(out.join("trajectories.csv")).unwrap();
    assert!(csv.starts_with(ehc::record::TRAJECTORY_HEADER));
    // 90 s at 10 rows/s, for the drone and six elephants.
    assert_eq!(csv.lines().count(), 1 + 900 * 7);
    let png = std::fs::read(out.join("map.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    // The mission's events are printed as they happen.
    assert!(stderr(&o).contains("dispatch: Idle → Takeoff"), "{}", stderr(&o));
}

#[test]
fn help_explains_every_flag() {
    let o = ehc(&["sim", "--help"]);
    let text = String::from_utf8_lossy(&o.stdout);
    for flag in ["--scenario", "--config", "--seed", "--out", "--duration", "--bench"] {
        assert!(text.contains(flag), "--help lacks {flag}: {text}");
    }
}

#[test]
fn missing_scenario_is_a_clear_error() {
    let o = ehc(&["sim", "--scenario", "configs/scenarios/no-such-file.toml"]);
    assert_clean_failure(&o, &["no-such-file.toml"]);
}

#[test]
fn malformed_scenarios_name_the_key_and_the_file() {
    let dir = common::temp_dir("cli-bad");
    let cases = [
        ("unknown.toml", "[sim.drone]\nmass_kgs = 3.0\n", "mass_kgs"),
        ("wrong_type.toml", "[sim.drone]\nmass_kg = 'heavy'\n", "sim.drone.mass_kg"),
        ("range.toml", "[sim.battery]\ncapacity_mah = -5.0\n", "sim.battery.capacity_mah"),
        (
            "herd.toml",
            "[[sim.herds]]\nsize = 40\ncenter_m = [0.0, 0.0]\nheading_deg = 0.0\ndrive = 'raid'\nspread_m = 1.0\n",
            "sim.herds[0].size",
        ),
        ("syntax.toml", "[sim.drone\n", "TOML"),
    ];
    for (file, text, key) in cases {
        let path = dir.join(file);
        std::fs::write(&path, text).unwrap();
        let o = ehc(&["sim", "--scenario", path.to_str().unwrap(), "--out", dir.join("o").to_str().unwrap()]);
        assert_clean_failure(&o, &[file, key]);
    }
}

#[test]
fn unwritable_output_directory_is_a_clear_error() {
    let dir = common::temp_dir("cli-unwritable");
    let blocker = dir.join("a-file");
    std::fs::write(&blocker, "not a directory").unwrap();
    let target = blocker.join("out");
    let o = ehc(&["sim", "--duration", "5", "--out", target.to_str().unwrap()]);
    assert_clean_failure(&o, &["output directory", "a-file"]);
}

#[test]
fn bad_duration_is_rejected() {
    let o = ehc(&["sim", "--duration=-3"]);
    assert_clean_failure(&o, &["--duration"]);
}

#[test]
fn tag_budget_prints_the_papers_figures() {
    let o = ehc(&["tag-budget"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("= 10.5"), "average power: {text}");
    assert!(text.contains(": 198 days"), "{text}");
    assert!(text.contains("3.7 V: 146 days") || text.contains("3.7 V: 147 days"), "{text}");
    let busy = ehc(&["tag-budget", "--awake-hours", "4"]);
    assert!(String::from_utf8_lossy(&busy.stdout).contains(": 55 days"));
    assert_clean_failure(&ehc(&["tag-budget", "--awake-hours", "30"]), &["--awake-hours"]);
}

fn mot15(seq: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/mot15").join(seq)
}

#[test]
fn track_writes_motchallenge_results() {
    let dir = common::temp_dir("cli-track");
    let out = dir.join("TUD-Campus.txt");
    let seq = mot15("TUD-Campus");
    let o = ehc(&[
        "track",
        "--det",
        seq.join("det/det.txt").to_str().unwrap(),
        "--seqinfo",
        seq.join("seqinfo.ini").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&out).unwrap();
    let rows: Vec<Vec<f64>> =
        text.lines().map(|l| l.split(',').map(|f| f.parse::<f64>().unwrap()).collect()).collect();
    assert!(rows.len() > 100, "{} rows", rows.len());
    for r in &rows {
        assert_eq!(r.len(), 10);
        assert!((1.0..=71.0).contains(&r[0]), "frame {}", r[0]);
        assert!(r[1] >= 1.0 && r[4] > 0.0 && r[5] > 0.0);
        assert_eq!(&r[7..], &[-1.0, -1.0, -1.0]);
    }
    // Confirmation takes three hits: nothing in frames 1 and 2.
    assert!(rows.iter().all(|r| r[0] >= 3.0));
}

#[test]
fn track_errors_name_the_file() {
    let dir = common::temp_dir("cli-track-bad");
    let bad = dir.join("det.txt");
    std::fs::write(&bad, "1,-1,10,10,5,5,0.9,-1,-1,-1\n2,-1,ten,10,5,5,0.9,-1,-1,-1\n").unwrap();
    let seq = mot15("TUD-Campus");
    let seqinfo = seq.join("seqinfo.ini");
    let o = ehc(&[
        "track",
        "--det",
        bad.to_str().unwrap(),
        "--seqinfo",
        seqinfo.to_str().unwrap(),
        "--out",
        "/tmp/x",
    ]);
    assert_clean_failure(&o, &["det.txt", ":2"]);
    let o = ehc(&["track", "--det", "nope.txt", "--seqinfo", seqinfo.to_str().unwrap(), "--out", "/tmp/x"]);
    assert_clean_failure(&o, &["nope.txt"]);
}

/// The detections-only path (MOT15 without images) must write exactly what it wrote when its
/// README figures were measured (HOTA 37.05, MOTA 35.66, IDF1 49.27, IDSW 199 combined): the
/// SHA-256 of each sequence's result file from that build's `track_mot`, default configuration.
#[test]
fn mot15_detections_only_results_are_unchanged() {
    use ehc_association::{AssociationConfig, mot};
    use sha2::{Digest, Sha256};
    const EXPECTED: [(&str, &str); 6] = [
        ("ADL-Rundle-8", "f65931b011757bff03c46aa38e5e9d16148dc81edbe69969a766a31e09cd88ca"),
        ("ETH-Pedcross2", "16a6e9974fac022d9ccda4fcbe51e234b50e166a4f3be3a390e40c0a5134d925"),
        ("ETH-Sunnyday", "2fec0fe19f82307572d001e2b38afa3d068d8e5b76ff6201f78ed316a5339e91"),
        ("KITTI-17", "a05f7da776dfd9656539160563dfa1c2315e775bd422e5f093317015390a594f"),
        ("TUD-Campus", "628f10f0b6f3b5cae90ca0f914f6ac1df3708935297132c0a249f29c11e9fd64"),
        ("Venice-2", "40750b734cd0d0505f847782ebfd0d0f1c10a348cb724574ebef8947e8a0134d"),
    ];
    for (name, expected) in EXPECTED {
        let seq = mot15(name);
        let info = mot::read_seqinfo(&seq.join("seqinfo.ini")).unwrap();
        let detections = mot::read_detections(&seq.join("det/det.txt")).unwrap();
        let text =
            mot::format_results(&mot::track_sequence(&detections, &info, &AssociationConfig::default()));
        let digest: String = Sha256::digest(text.as_bytes()).iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(digest, expected, "{name}: results differ from the evaluated build");
    }
}

#[test]
fn campaign_writes_a_summary_and_plots() {
    let dir = common::temp_dir("cli-campaign");
    let out = dir.join("campaign");
    let o = ehc(&["campaign", "--runs", "2", "--seed", "40", "--jobs", "2", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("2 runs from seed 40"), "{stdout}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["runs"], 2);
    assert_eq!(summary["per_run"][1]["draw"]["seed"], 41);
    for f in ["map.png", "time_to_expel.png", "min_distance.png", "trajectory_match.png"] {
        assert_eq!(&std::fs::read(out.join(f)).unwrap()[1..4], b"PNG", "{f}");
    }
    // Zero runs is a clear error.
    let o = ehc(&["campaign", "--runs", "0", "--out", out.to_str().unwrap()]);
    assert_clean_failure(&o, &["--runs"]);
}

#[test]
fn cost_reproduces_the_papers_annual_table_and_rejects_a_bad_overlay() {
    let o = ehc(&["cost"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("drones (3 kits): USD 3484.5 a year"), "{text}");
    assert!(text.contains("collars (10): USD 695.0 a year"), "{text}");
    assert!(text.contains("total: USD 4679.5 a year"), "{text}");
    assert!(text.contains("against USD 15000.0 a year for human-piloted drones: 68.8% saved"), "{text}");
    let dir = common::temp_dir("cli-cost");
    let bad = dir.join("cost.toml");
    std::fs::write(&bad, "[cost]\ndrones = 3\nnights = 2\n").unwrap();
    assert_clean_failure(&ehc(&["cost", "--config", bad.to_str().unwrap()]), &["cost.toml", "nights"]);
}

#[test]
fn cost_of_a_campaign_counts_its_flight_time_and_charge() {
    let dir = common::temp_dir("cli-cost-campaign");
    let out = dir.join("campaign");
    let o = ehc(&[
        "campaign",
        "--runs",
        "2",
        "--seed",
        "40",
        "--jobs",
        "2",
        "--no-plots",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let runs = summary["per_run"].as_array().unwrap();
    let hours: f64 = runs.iter().map(|r| r["airborne_s"].as_f64().unwrap()).sum::<f64>() / 3600.0;
    let cycles: f64 = runs.iter().map(|r| r["charge_used"].as_f64().unwrap()).sum();
    assert!(hours > 0.0 && cycles > 0.0, "a sortie flies and uses charge: {hours} h, {cycles}");
    let o = ehc(&["cost", "--campaign", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains(&format!("{:.2} flight hours, {:.2} pack cycles", hours, cycles)), "{text}");
    // Two nights' share of the annual cost, plus the wear those hours and cycles cost.
    let expected = 2.0 * 4679.5 / 365.0 + cycles * 83.0 / 300.0 + hours * 240.0 / 100.0;
    assert!(text.contains(&format!("USD {:.2} per night", expected / 2.0)), "{text}");
    let missing = ehc(&["cost", "--campaign", dir.join("nope").to_str().unwrap()]);
    assert_clean_failure(&missing, &["summary.json"]);
}

#[test]
fn numbers_on_the_command_line_are_range_checked() {
    for args in [
        &["render", "--frames", "1", "--skip", "1e9", "--bench"][..],
        &["render", "--frames", "1", "--skip", "nan", "--bench"],
        &["sim", "--duration", "inf"],
        &["sim", "--duration=-5"],
        &["campaign", "--runs", "0"],
        &["campaign", "--runs", "10", "--jobs", "1e9"],
        &["render", "--frames", "0", "--bench"],
        &["tag-budget", "--awake-hours", "25"],
    ] {
        let o = ehc(args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("invalid value") && !err.contains("panicked"), "{args:?}: {err}");
    }
}

#[test]
fn an_endless_scenario_file_is_refused_at_its_size_limit() {
    if !std::path::Path::new("/dev/zero").exists() {
        return;
    }
    let o = ehc(&["sim", "--scenario", "/dev/zero", "--duration", "1"]);
    assert_clean_failure(&o, &["/dev/zero", "larger than"]);
}

#[test]
fn an_image_with_too_many_pixels_is_refused_before_decoding() {
    let dir = common::temp_dir("cli-huge-png");
    let path = dir.join("huge.png");
    // A PNG header declaring 30000 x 30000 RGB pixels (2.7 GB decoded).
    let mut png = b"\x89PNG\r\n\x1a\n\0\0\0\x0dIHDR".to_vec();
    png.extend(30000u32.to_be_bytes());
    png.extend(30000u32.to_be_bytes());
    png.extend([8, 2, 0, 0, 0, 0, 0, 0, 0]);
    std::fs::write(&path, &png).unwrap();
    let o = ehc(&["detect", "--image", path.to_str().unwrap(), "--out", dir.join("out").to_str().unwrap()]);
    assert_clean_failure(&o, &["huge.png", "30000x30000"]);
}
