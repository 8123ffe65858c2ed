//! A model that is missing, corrupt or of the wrong interface is refused with an error that
//! names the file and what is wrong. The wrong-interface models are tiny ONNX graphs encoded
//! here by hand (an `Identity` node), so the fixture is the code that makes it.
mod common;

use std::path::{Path, PathBuf};

use ehc_detector::*;

/// Protobuf wire format, just what an ONNX `ModelProto` needs.
mod onnx {
    fn varint(mut v: u64, out: &mut Vec<u8>) {
        while v >= 0x80 {
            out.push((v as u8) | 0x80);
            v >>= 7;
        }
        out.push(v as u8);
    }
    fn key(field: u32, wire: u32, out: &mut Vec<u8>) {
        varint(u64::from(field << 3 | wire), out);
    }
    fn int(field: u32, v: u64, out: &mut Vec<u8>) {
        key(field, 0, out);
        varint(v, out);
    }
    fn bytes(field: u32, b: &[u8], out: &mut Vec<u8>) {
        key(field, 2, out);
        varint(b.len() as u64, out);
        out.extend_from_slice(b);
    }

    /// `ValueInfoProto` of a tensor: name, element type (1 float, 2 uint8), fixed dims.
    fn value_info(name: &str, elem_type: u64, dims: &[u64]) -> Vec<u8> {
        let mut shape = Vec::new();
        for &d in dims {
            let mut dim = Vec::new();
            int(1, d, &mut dim); // Dimension.dim_value
            bytes(1, &dim, &mut shape); // TensorShapeProto.dim
        }
        let mut tensor = Vec::new();
        int(1, elem_type, &mut tensor); // elem_type
        bytes(2, &shape, &mut tensor); // shape
        let mut ty = Vec::new();
        bytes(1, &tensor, &mut ty); // TypeProto.tensor_type
        let mut vi = Vec::new();
        bytes(1, name.as_bytes(), &mut vi);
        bytes(2, &ty, &mut vi);
        vi
    }

    /// A model of `Identity` nodes, one per output, all fed by the single input.
    pub fn identity_model(input: (&str, u64, &[u64]), outputs: &[(&str, u64, &[u64])]) -> Vec<u8> {
        let mut graph = Vec::new();
        for (name, _, _) in outputs {
            let mut node = Vec::new();
            bytes(1, input.0.as_bytes(), &mut node); // input
            bytes(2, name.as_bytes(), &mut node); // output
            bytes(4, b"Identity", &mut node); // op_type
            bytes(1, &node, &mut graph); // GraphProto.node
        }
        bytes(2, b"fixture", &mut graph); // name
        bytes(11, &value_info(input.0, input.1, input.2), &mut graph);
        for &(name, elem, dims) in outputs {
            bytes(12, &value_info(name, elem, dims), &mut graph);
        }
        let mut opset = Vec::new();
        int(2, 13, &mut opset); // version
        let mut model = Vec::new();
        int(1, 8, &mut model); // ir_version
        bytes(7, &graph, &mut model); // graph
        bytes(8, &opset, &mut model); // opset_import
        model
    }
}

fn temp_file(name: &str, contents: &[u8]) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ehc_detector_model_errors_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, contents).unwrap();
    path
}

fn load(path: &Path) -> Result<SsdModel, DetectorError> {
    SsdModel::load(&common::runtime(), path, SessionOptions::default())
}

#[test]
fn a_missing_model_is_named() {
    let err = load(Path::new("/nonexistent/ssd.onnx")).unwrap_err();
    assert!(matches!(err, DetectorError::ModelMissing { .. }));
    assert!(err.to_string().contains("/nonexistent/ssd.onnx"), "{err}");
}

#[test]
fn a_corrupt_model_is_refused_with_onnx_runtimes_reason() {
    // The real model cut in half, and plain garbage.
    let real = std::fs::read(common::config().model).unwrap();
    for (name, bytes) in
        [("truncated.onnx", &real[..real.len() / 2]), ("garbage.onnx", b"not a model at all".as_slice())]
    {
        let path = temp_file(name, bytes);
        let err = load(&path).unwrap_err();
        assert!(matches!(err, DetectorError::ModelLoad { .. }), "{name}: {err:?}");
        assert!(err.to_string().contains(name), "{err}");
    }
}

#[test]
fn a_model_with_the_wrong_input_shape_is_refused_naming_the_tensor() {
    // A classifier-style input: float [1, 3, 224, 224].
    let bytes = onnx::identity_model(
        (model::INPUT_NAME, 1, &[1, 3, 224, 224]),
        &[("TFLite_Detection_PostProcess", 1, &[1, 3, 224, 224])],
    );
    let err = load(&temp_file("wrong_input.onnx", &bytes)).unwrap_err();
    let text = err.to_string();
    assert!(matches!(err, DetectorError::ModelInterface { .. }), "{err:?}");
    assert!(text.contains("normalized_input_image_tensor") && text.contains("[1, 3, 224, 224]"), "{text}");
    assert!(text.contains("expected Uint8 [1, 300, 300, 3]"), "{text}");

    // The right input under another name.
    let bytes = onnx::identity_model(("image", 2, &[1, 300, 300, 3]), &[("out", 2, &[1, 300, 300, 3])]);
    let text = load(&temp_file("renamed_input.onnx", &bytes)).unwrap_err().to_string();
    assert!(text.contains("input is named `image`"), "{text}");

    // The right input, but not the SSD's outputs.
    let bytes =
        onnx::identity_model((model::INPUT_NAME, 2, &[1, 300, 300, 3]), &[("logits", 2, &[1, 300, 300, 3])]);
    let text = load(&temp_file("wrong_outputs.onnx", &bytes)).unwrap_err().to_string();
    assert!(
        text.contains("output `TFLite_Detection_PostProcess` is missing") && text.contains("logits"),
        "{text}"
    );
}

#[test]
fn the_shipped_model_is_the_documented_one() {
    use std::io::Read;
    let mut bytes = Vec::new();
    std::fs::File::open(common::config().model).unwrap().read_to_end(&mut bytes).unwrap();
    assert_eq!(bytes.len(), 6_277_304, "assets/models/README.md gives its size and SHA-256");
    assert!(load(&common::config().model).is_ok());
}

#[test]
fn an_unknown_class_in_the_config_is_named() {
    let config = DetectorConfig { classes: vec!["elephant".into(), "mammoth".into()], ..common::config() };
    let err = DetectorPlugin::simulated(config).err().expect("refused").to_string();
    assert!(err.contains("`mammoth`") && err.contains("coco_labels.txt"), "{err}");
}

#[test]
fn asking_for_cuda_on_the_cpu_build_is_an_error_not_a_silent_fallback() {
    // The PyPI wheel scripts/setup.sh installs is the CPU build: no CUDA, no TensorRT.
    for provider in [ExecutionProvider::Cuda, ExecutionProvider::Tensorrt] {
        let options = SessionOptions { provider, ..SessionOptions::default() };
        let err = SsdModel::load(&common::runtime(), &common::config().model, options).unwrap_err();
        assert!(matches!(err, DetectorError::ExecutionProvider { .. }), "{provider:?}: {err:?}");
        let text = err.to_string();
        assert!(text.contains(provider.name()) && text.contains("libonnxruntime"), "{text}");
    }
}
