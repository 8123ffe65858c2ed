//! Campaigns beyond one process: a campaign killed by a real signal resumes to the summary of an
//! uninterrupted one; shards merge to the single-machine folder byte for byte; mismatched,
//! overlapping or incomplete shards are clear errors. Tiny campaigns of short runs.
use crate::common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::common::{ehc, text};

const RUNS: &str = "6";
const SEED: &str = "500";
/// Simulated seconds per run: the herd walks in and the drone is dispatched; enough for records
/// with real figures, short enough for the fast suite.
const DURATION: &str = "400";

fn campaign_args<'a>(out: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut a = vec!["campaign", "--runs", RUNS, "--seed", SEED, "--duration", DURATION, "--out", out];
    a.extend_from_slice(extra);
    a
}

fn ok(o: &std::process::Output) -> String {
    let (stdout, stderr) = text(o);
    assert!(o.status.success(), "status {:?}\nstdout:\n{stdout}\nstderr:\n{stderr}", o.status);
    stdout
}

fn failure(o: &std::process::Output, must_mention: &[&str]) {
    let (_, stderr) = text(o);
    assert!(!o.status.success(), "expected a failure: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    for m in must_mention {
        assert!(stderr.contains(m), "error should mention `{m}`: {stderr}");
    }
}

/// Lines of `path` (0 when missing).
fn lines(path: &Path) -> usize {
    std::fs::read_to_string(path).map_or(0, |t| t.lines().count())
}

/// Wait for `what` to hold (polling), at most `limit`.
fn wait_for(limit: Duration, what: &str, mut done: impl FnMut() -> bool) {
    let start = Instant::now();
    while !done() {
        assert!(start.elapsed() < limit, "gave up waiting {limit:?} for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn signal(pid: u32, sig: &str) {
    let status = Command::new("kill").args([sig, &pid.to_string()]).status().expect("run kill");
    assert!(status.success(), "kill {sig} {pid}");
}

/// The deterministic outputs of a campaign folder.
fn outputs(dir: &Path) -> Vec<(String, Vec<u8>)> {
    ["summary.json", "time_to_expel.png", "min_distance.png", "trajectory_match.png", "map.png"]
        .iter()
        .map(|f| {
            (
                f.to_string(),
                std::fs::read(dir.join(f)).unwrap_or_else(|e| panic!("{}: {e}", dir.join(f).display())),
            )
        })
        .collect()
}

fn assert_same_outputs(a: &Path, b: &Path) {
    for ((name, x), (_, y)) in outputs(a).iter().zip(outputs(b)) {
        assert!(*x == y, "{name} differs between {} and {}", a.display(), b.display());
    }
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn killed_resumed_and_sharded_campaigns_give_the_single_machine_summary() {
    let root = common::temp_dir("campaign-shards");
    let path = |name: &str| -> PathBuf { root.join(name) };
    let s = |p: &PathBuf| p.to_str().unwrap().to_string();

    // The reference: one uninterrupted process.
    let single = path("single");
    let stdout = ok(&ehc(&campaign_args(&s(&single), &["--jobs", "2"])));
    assert!(stdout.contains("runs per core-hour"), "{stdout}");
    let reference = summary(&single);
    assert_eq!((reference["runs"].as_u64(), reference["complete"].as_bool()), (Some(6), Some(true)));
    assert_eq!(lines(&single.join("runs.jsonl")), 6);
    // A folder holding a campaign is not overwritten.
    failure(&ehc(&campaign_args(&s(&single), &[])), &["earlier campaign", "--resume"]);
    // Resuming it with another configuration or seed is a clear error.
    let o = ehc(&[
        "campaign",
        "--runs",
        RUNS,
        "--seed",
        "501",
        "--duration",
        DURATION,
        "--out",
        &s(&single),
        "--resume",
    ]);
    failure(&o, &["another campaign", "first seed 500 is not 501"]);
    let o = ehc(&[
        "campaign",
        "--runs",
        RUNS,
        "--seed",
        SEED,
        "--duration",
        "100",
        "--out",
        &s(&single),
        "--resume",
    ]);
    failure(&o, &["another campaign", "config hash"]);
    // Resuming a finished campaign runs nothing and changes nothing.
    let again = ok(&ehc(&campaign_args(&s(&single), &["--resume"])));
    assert!(again.contains("ran 0 runs (6 already recorded)"), "{again}");
    assert_eq!(summary(&single), reference);

    // A real SIGTERM to a real process once a run is recorded: the finished runs stay, and a
    // summary of them is written.
    let killed = path("killed");
    let mut child = Command::new(env!("CARGO_BIN_EXE_ehc"))
        .args(campaign_args(&s(&killed), &["--jobs", "1"]))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start ehc campaign");
    let runs = killed.join("runs.jsonl");
    wait_for(Duration::from_secs(600), "the first recorded run", || lines(&runs) >= 1);
    signal(child.id(), "-TERM");
    let status = child.wait().unwrap();
    let partial = summary(&killed);
    let done = partial["runs"].as_u64().unwrap();
    assert_eq!(status.code(), Some(130), "an interrupted campaign exits 130");
    assert!((1..6).contains(&done), "{done} runs recorded before the signal took effect");
    assert_eq!(partial["complete"], false);
    assert_eq!(lines(&runs) as u64, done, "every finished run is recorded, nothing else");
    assert_eq!(partial["per_run"].as_array().unwrap().len() as u64, done);
    // Resumed: the rest run, and the result is the uninterrupted campaign's.
    let resumed = ok(&ehc(&campaign_args(&s(&killed), &["--jobs", "2", "--resume"])));
    assert!(resumed.contains(&format!("({done} already recorded)")), "{resumed}");
    assert_same_outputs(&single, &killed);

    // Three shards, each its own process and folder, merged: the single-machine outputs.
    let shards: Vec<PathBuf> = (0..3).map(|k| path(&format!("shard-{k}"))).collect();
    for (k, dir) in shards.iter().enumerate() {
        let shard = format!("{k}/3");
        let stdout = ok(&ehc(&campaign_args(&s(dir), &["--jobs", "1", "--shard", &shard, "--no-plots"])));
        assert!(stdout.contains(&format!("(shard {k}/3)")), "{stdout}");
        assert!(!dir.join("map.png").exists(), "--no-plots");
        assert_eq!(summary(dir)["runs"], 2);
    }
    let merged = path("merged");
    let dirs: Vec<String> = shards.iter().map(&s).collect();
    let mut args = vec!["campaign", "merge"];
    args.extend(dirs.iter().map(String::as_str));
    let merged_s = s(&merged);
    args.extend(["--out", &merged_s]);
    let stdout = ok(&ehc(&args));
    assert!(stdout.contains("merged 3 shards"), "{stdout}");
    assert_same_outputs(&single, &merged);

    // Merge refuses what is not one whole campaign.
    let two = |a: &PathBuf, b: &PathBuf, out: &str| {
        ehc(&["campaign", "merge", &s(a), &s(b), "--out", &s(&path(out))])
    };
    failure(
        &two(&shards[0], &shards[2], "m-missing"),
        &["2 of the campaign's 6 runs are missing", "seeds 502-503"],
    );
    failure(&two(&shards[0], &shards[0], "m-twice"), &["seed 500 is recorded twice", "overlap"]);
    let other = path("other");
    ok(&ehc(&[
        "campaign",
        "--runs",
        RUNS,
        "--seed",
        SEED,
        "--duration",
        "30",
        "--out",
        &s(&other),
        "--shard",
        "2/3",
        "--no-plots",
    ]));
    failure(
        &ehc(&["campaign", "merge", &dirs[0], &dirs[1], &s(&other), "--out", &s(&path("m-other"))]),
        &["another campaign", "config hash"],
    );
    failure(&ehc(&["campaign", "merge", &dirs[0], "--out", &dirs[0]]), &["one of the shard folders"]);
}

#[test]
fn unwritable_campaign_folder_fails_before_any_run() {
    let dir = common::temp_dir("campaign-unwritable");
    let file = dir.join("not-a-dir");
    std::fs::write(&file, "x").unwrap();
    let o = ehc(&campaign_args(file.join("out").to_str().unwrap(), &[]));
    failure(&o, &["cannot create output directory"]);
    assert!(text(&o).0.is_empty(), "no run was simulated: {}", text(&o).0);
}
