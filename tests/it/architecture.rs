//! The design card's rule: autonomy crates depend on `ehc_core`, never on the simulator or a
//! hardware backend. Checked on the real dependency graph with `cargo tree`.
use std::process::Command;

const AUTONOMY_CRATES: [&str; 9] = [
    "ehc_core",
    "ehc_tag_radio",
    "ehc_gps",
    "ehc_detector",
    "ehc_tracker",
    "ehc_association",
    "ehc_pid",
    "ehc_mission",
    "ehc_flight",
];

fn dependencies(krate: &str) -> Vec<String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args(["tree", "--offline", "-p", krate, "-e", "normal,build", "--prefix", "none", "--format", "{p}"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run cargo tree");
    assert!(out.status.success(), "cargo tree -p {krate} failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| l.split_whitespace().next().unwrap_or("").to_string())
        .collect()
}

#[test]
fn autonomy_crates_do_not_depend_on_the_simulator() {
    for krate in AUTONOMY_CRATES {
        let deps = dependencies(krate);
        assert_eq!(deps.first().map(String::as_str), Some(krate), "cargo tree listed {deps:?}");
        for banned in ["ehc_sim", "bevy_rapier3d", "rapier3d", "ehc_camera", "ehc_mavlink"] {
            assert!(!deps.iter().any(|d| d == banned), "{krate} depends on {banned}");
        }
        if krate != "ehc_core" {
            assert!(deps.iter().any(|d| d == "ehc_core"), "{krate} should build on ehc_core");
        }
    }
}

/// Hardware backends: they talk to devices, never to the simulator or the autonomy's logic.
const HARDWARE_BACKENDS: [&str; 2] = ["ehc_mavlink", "ehc_camera"];

#[test]
fn hardware_backends_depend_on_neither_the_simulator_nor_the_mission() {
    for krate in HARDWARE_BACKENDS {
        let deps = dependencies(krate);
        assert_eq!(deps.first().map(String::as_str), Some(krate), "cargo tree listed {deps:?}");
        for banned in ["ehc_sim", "bevy_rapier3d", "rapier3d", "ehc_mission", "ehc_pid", "opencv"] {
            // The camera backend is OpenCV's VideoCapture; no other backend needs OpenCV.
            if krate == "ehc_camera" && banned == "opencv" {
                continue;
            }
            assert!(!deps.iter().any(|d| d == banned), "{krate} depends on {banned}");
        }
        assert!(deps.iter().any(|d| d == "ehc_core"), "{krate} should build on ehc_core");
    }
}

#[test]
fn the_app_uses_the_simulator_only_as_a_backend() {
    let deps = dependencies("ehc_sim");
    assert!(deps.iter().any(|d| d == "bevy_rapier3d"));
    assert!(!deps.iter().any(|d| d == "ehc_mission"), "the simulator must not contain autonomy");
}

#[test]
fn the_association_reads_flow_without_the_flow_tracker() {
    // Flow arrives as an ehc_core message, so the association is reusable without OpenCV.
    let deps = dependencies("ehc_association");
    for banned in ["ehc_tracker", "opencv"] {
        assert!(!deps.iter().any(|d| d == banned), "ehc_association depends on {banned}");
    }
}

#[test]
fn opencv_is_used_through_ehc_tracker_only() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args([
            "tree",
            "--offline",
            "-p",
            "ehc",
            "-e",
            "normal",
            "--depth",
            "1",
            "--prefix",
            "none",
            "--format",
            "{p}",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run cargo tree");
    let text = String::from_utf8(out.stdout).unwrap();
    let direct: Vec<&str> = text.lines().filter_map(|l| l.split_whitespace().next()).collect();
    assert!(direct.contains(&"ehc_tracker"), "{direct:?}");
    assert!(!direct.contains(&"opencv"), "the root crate must not use OpenCV directly: {direct:?}");
}
