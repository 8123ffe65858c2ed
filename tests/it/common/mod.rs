//! Helpers shared by the integration tests.
#![allow(dead_code)]

pub mod scene;

use std::path::PathBuf;

use bevy::prelude::*;
use ehc::config::{EhcConfig, default_config_path, load};
use ehc_core::prelude::*;

/// Debian opencv-doc's sample video (people walking), installed by `scripts/setup.sh`.
pub const VTEST: &str = "/usr/share/doc/opencv-doc/examples/data/vtest.avi";

/// Run the `ehc` binary in the project root.
pub fn ehc(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_ehc"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run ehc")
}

/// A finished command's stdout and stderr as text.
pub fn text(o: &std::process::Output) -> (String, String) {
    (String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

/// A fresh temporary directory for one test.
pub fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ehc-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `configs/default.toml` overlaid by the scenario text `toml`.
pub fn config_from(tag: &str, toml: &str) -> EhcConfig {
    let dir = temp_dir(&format!("cfg-{tag}"));
    let path = dir.join("scenario.toml");
    std::fs::write(&path, toml).unwrap();
    load(&default_config_path(), Some(&path)).unwrap_or_else(|e| panic!("{e}"))
}

/// The velocity command a test wants flown this step.
#[derive(Resource, Default, Clone, Copy)]
pub struct TestCommand(pub Option<VelocityCommand>);

/// Writes [`TestCommand`] every step, in `Control`.
pub fn send_test_command(cmd: Res<TestCommand>, mut out: MessageWriter<VelocityCommand>) {
    if let Some(c) = cmd.0 {
        out.write(c);
    }
}
