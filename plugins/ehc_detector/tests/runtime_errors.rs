//! A missing or unusable ONNX Runtime library is an error naming the file, never a panic. Its own
//! test binary (its own process): the runtime is loaded once per process and this file never
//! loads the real one.
use std::path::Path;

use ehc_detector::{DetectorConfig, DetectorError, DetectorPlugin, OnnxRuntime, resolve_library_path};

#[test]
fn a_missing_library_is_named_with_the_fix() {
    let err = OnnxRuntime::load(Path::new("/nonexistent/libonnxruntime.so.1.32.0")).unwrap_err();
    assert!(matches!(err, DetectorError::RuntimeMissing { .. }), "{err:?}");
    let text = err.to_string();
    assert!(
        text.contains("/nonexistent/libonnxruntime.so.1.32.0") && text.contains("scripts/setup.sh"),
        "{text}"
    );
}

#[test]
fn a_file_that_is_not_a_library_is_refused() {
    // The labels file is a file, but no shared object.
    let labels = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/models/coco_labels.txt");
    let err = OnnxRuntime::load(&labels).unwrap_err();
    assert!(matches!(err, DetectorError::RuntimeLoad { .. }), "{err:?}");
    assert!(err.to_string().contains("coco_labels.txt"), "{err}");
}

#[test]
fn the_plugin_reports_the_missing_runtime_instead_of_panicking() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let config = DetectorConfig {
        labels: root.join("assets/models/coco_labels.txt"),
        model: root.join("assets/models/ssd_mobilenet_v2_coco_quant.onnx"),
        onnxruntime_library: "/nonexistent/lib/libonnxruntime.so".into(),
        ..DetectorConfig::default()
    };
    // ORT_DYLIB_PATH, when set, overrides the config key: then that file is the one named.
    let expected = resolve_library_path(&config.onnxruntime_library);
    match DetectorPlugin::onnx(config) {
        Err(err) => assert!(err.to_string().contains(&*expected.to_string_lossy()), "{err}"),
        Ok(_) => assert!(expected.is_file(), "loaded a runtime from nowhere"),
    }
}
