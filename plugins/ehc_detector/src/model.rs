//! The SSD MobileNet v2 network on ONNX Runtime: load, check its interface, run one 300×300 tile.
//!
//! The model must have exactly the interface of `assets/models/ssd_mobilenet_v2_coco_quant.onnx`
//! (see `assets/models/README.md`); [`SsdModel::load`] refuses anything else and names the tensor
//! and what differs, so a wrong file is caught at start-up and not as garbage boxes in flight.
use std::path::{Path, PathBuf};

use ort::session::Session;
use ort::session::builder::GraphOptimizationLevel;
use ort::value::{TensorElementType, TensorRef, ValueType};

use crate::error::DetectorError;
use crate::runtime::{ExecutionProvider, OnnxRuntime};

/// Side of the network's square input, pixels.
pub const INPUT_SIDE: u32 = 300;
/// The input tensor's name.
pub const INPUT_NAME: &str = "normalized_input_image_tensor";
/// The output tensors' names: boxes, classes, scores, count.
pub const OUTPUT_NAMES: [&str; 4] = [
    "TFLite_Detection_PostProcess",
    "TFLite_Detection_PostProcess:1",
    "TFLite_Detection_PostProcess:2",
    "TFLite_Detection_PostProcess:3",
];

/// One raw network output, in normalised tile coordinates (0..1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawDetection {
    /// Left.
    pub x_min: f32,
    /// Top.
    pub y_min: f32,
    /// Right.
    pub x_max: f32,
    /// Bottom.
    pub y_max: f32,
    /// Class id (index into the labels file).
    pub class_id: u16,
    /// Score, 0..1.
    pub score: f32,
}

/// How to make the session.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SessionOptions {
    /// Execution provider.
    pub provider: ExecutionProvider,
    /// GPU index for CUDA / TensorRT.
    pub device_id: i32,
    /// Intra-op threads on the CPU (0: ONNX Runtime's default, one per core).
    pub intra_threads: usize,
}

impl SessionOptions {
    /// The options `[detector]` names.
    pub fn from_config(config: &crate::config::DetectorConfig) -> Self {
        Self {
            provider: config.execution_provider,
            device_id: config.device_id,
            intra_threads: config.intra_threads as usize,
        }
    }
}

impl Default for SessionOptions {
    fn default() -> Self {
        Self { provider: ExecutionProvider::Cpu, device_id: 0, intra_threads: 1 }
    }
}

/// The loaded, checked network.
pub struct SsdModel {
    session: Session,
    path: PathBuf,
    max_detections: usize,
}

impl std::fmt::Debug for SsdModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SsdModel")
            .field("path", &self.path)
            .field("max_detections", &self.max_detections)
            .finish()
    }
}

fn describe(t: &ValueType) -> String {
    match t {
        ValueType::Tensor { ty, shape, .. } => format!("{ty:?} {:?}", &shape[..]),
        other => format!("{other:?}"),
    }
}

impl SsdModel {
    /// Loads the model at `path` on `runtime` and checks its interface.
    pub fn load(runtime: &OnnxRuntime, path: &Path, options: SessionOptions) -> Result<Self, DetectorError> {
        let session = open_session(runtime, path, options)?;
        let max_detections = check_interface(&session)
            .map_err(|problem| DetectorError::ModelInterface { path: path.to_owned(), problem })?;
        Ok(Self { session, path: path.to_owned(), max_detections })
    }

    /// The model file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Runs the network on one `300 × 300` RGB8 image (row-major, channels last) and returns every
    /// output slot with a positive score (the graph has applied its own NMS).
    pub fn infer(&mut self, rgb: &[u8], out: &mut Vec<RawDetection>) -> Result<(), DetectorError> {
        let side = INPUT_SIDE as usize;
        if rgb.len() != side * side * 3 {
            return Err(DetectorError::Frame(format!(
                "network input must be {side}×{side}×3 bytes, got {}",
                rgb.len()
            )));
        }
        let input = TensorRef::from_array_view(([1usize, side, side, 3], rgb))
            .map_err(|e| DetectorError::Inference(e.to_string()))?;
        let outputs = self
            .session
            .run(ort::inputs![INPUT_NAME => input])
            .map_err(|e| DetectorError::Inference(e.to_string()))?;
        let extract = |name: &str| -> Result<&[f32], DetectorError> {
            outputs[name]
                .try_extract_tensor::<f32>()
                .map(|(_, data)| data)
                .map_err(|e| DetectorError::Inference(format!("output {name}: {e}")))
        };
        let boxes = extract(OUTPUT_NAMES[0])?;
        let classes = extract(OUTPUT_NAMES[1])?;
        let scores = extract(OUTPUT_NAMES[2])?;
        let count = extract(OUTPUT_NAMES[3])?.first().copied().unwrap_or(0.0);
        let n = (count.max(0.0) as usize).min(scores.len()).min(classes.len()).min(boxes.len() / 4);
        out.clear();
        for i in 0..n {
            let score = scores[i];
            let class = classes[i];
            if score.is_nan() || score <= 0.0 || !class.is_finite() || class < 0.0 || class > u16::MAX as f32
            {
                continue;
            }
            let b = &boxes[i * 4..i * 4 + 4];
            out.push(RawDetection {
                y_min: b[0],
                x_min: b[1],
                y_max: b[2],
                x_max: b[3],
                class_id: class.round() as u16,
                score,
            });
        }
        Ok(())
    }
}

/// Checks the session's inputs and outputs against the SSD's; returns the number of detection
/// slots, or what is wrong.
fn check_interface(session: &Session) -> Result<usize, String> {
    let inputs = session.inputs();
    if inputs.len() != 1 {
        let names: Vec<&str> = inputs.iter().map(|i| i.name()).collect();
        return Err(format!("expected one input `{INPUT_NAME}`, found {} inputs {names:?}", inputs.len()));
    }
    let input = &inputs[0];
    if input.name() != INPUT_NAME {
        return Err(format!("input is named `{}`, expected `{INPUT_NAME}`", input.name()));
    }
    let side = INPUT_SIDE as i64;
    match input.dtype() {
        ValueType::Tensor { ty: TensorElementType::Uint8, shape, .. }
            if shape.len() == 4 && (shape[0] == 1 || shape[0] == -1) && shape[1..] == [side, side, 3] => {}
        other => {
            return Err(format!(
                "input `{INPUT_NAME}` is {}, expected Uint8 [1, {side}, {side}, 3] (RGB, channels last)",
                describe(other)
            ));
        }
    }
    let outputs = session.outputs();
    let names: Vec<&str> = outputs.iter().map(|o| o.name()).collect();
    let mut slots: Option<i64> = None;
    for (k, expected) in OUTPUT_NAMES.iter().enumerate() {
        let Some(output) = outputs.iter().find(|o| o.name() == *expected) else {
            return Err(format!("output `{expected}` is missing (outputs are {names:?})"));
        };
        let ValueType::Tensor { ty: TensorElementType::Float32, shape, .. } = output.dtype() else {
            return Err(format!(
                "output `{expected}` is {}, expected a Float32 tensor",
                describe(output.dtype())
            ));
        };
        let ok = match k {
            0 => shape.len() == 3 && shape[2] == 4,
            1 | 2 => shape.len() == 2,
            _ => shape.len() == 1,
        };
        if !ok {
            let want = ["[1, N, 4]", "[1, N]", "[1, N]", "[1]"][k];
            return Err(format!("output `{expected}` has shape {:?}, expected {want}", &shape[..]));
        }
        if k < 3 && shape[1] > 0 {
            match slots {
                Some(n) if n != shape[1] => {
                    return Err(format!("output `{expected}` has {} slots, the boxes have {n}", shape[1]));
                }
                _ => slots = Some(shape[1]),
            }
        }
    }
    Ok(slots.unwrap_or(100) as usize)
}

/// An ONNX Runtime session on the model at `path`, with the execution provider `options` asks
/// for (any network format: the SSD and the YOLO models open alike).
pub(crate) fn open_session(
    runtime: &OnnxRuntime,
    path: &Path,
    options: SessionOptions,
) -> Result<Session, DetectorError> {
    if !path.is_file() {
        return Err(DetectorError::ModelMissing { path: path.to_owned() });
    }
    let load_err = |e: &dyn std::fmt::Display| DetectorError::ModelLoad {
        path: path.to_owned(),
        message: e.to_string(),
    };
    let mut builder = Session::builder(runtime.environment()).map_err(|e| load_err(&e))?;
    builder = builder.with_optimization_level(GraphOptimizationLevel::Level3).map_err(|e| load_err(&e))?;
    if options.intra_threads > 0 {
        builder = builder.with_intra_threads(options.intra_threads).map_err(|e| load_err(&e))?;
    }
    let provider_err = |e: &dyn std::fmt::Display| DetectorError::ExecutionProvider {
        provider: options.provider.name().to_owned(),
        library: runtime.library().to_owned(),
        message: e.to_string(),
    };
    match options.provider {
        ExecutionProvider::Cpu => {}
        ExecutionProvider::Cuda => {
            let ep = ort::ep::CUDA::default().with_device_id(options.device_id).build().error_on_failure();
            builder = builder.with_execution_providers([ep]).map_err(|e| provider_err(&e))?;
        }
        ExecutionProvider::Tensorrt => {
            let trt =
                ort::ep::TensorRT::default().with_device_id(options.device_id).build().error_on_failure();
            let cuda = ort::ep::CUDA::default().with_device_id(options.device_id).build().error_on_failure();
            builder = builder.with_execution_providers([trt, cuda]).map_err(|e| provider_err(&e))?;
        }
    }
    builder.commit_from_file(path).map_err(|e| load_err(&e))
}
