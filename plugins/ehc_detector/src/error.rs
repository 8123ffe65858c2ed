//! What can go wrong in the detector, each case naming the file, library or tensor at fault.
use std::path::PathBuf;

/// A detector error.
#[derive(Debug, thiserror::Error)]
pub enum DetectorError {
    /// The ONNX Runtime shared library is not at the configured path.
    #[error(
        "ONNX Runtime library not found at {path} (set `detector.onnxruntime_library` or ORT_DYLIB_PATH; scripts/setup.sh fetches it)"
    )]
    RuntimeMissing {
        /// Where it was looked for.
        path: PathBuf,
    },
    /// The library exists but could not be loaded (wrong file, architecture or version).
    #[error("cannot load ONNX Runtime from {path}: {message}")]
    RuntimeLoad {
        /// The library.
        path: PathBuf,
        /// The loader's message.
        message: String,
    },
    /// ONNX Runtime was already loaded from another file in this process.
    #[error("ONNX Runtime is already loaded from {loaded}; cannot switch to {requested} in the same process")]
    RuntimeConflict {
        /// The library in use.
        loaded: PathBuf,
        /// The one asked for.
        requested: PathBuf,
    },
    /// The model file does not exist.
    #[error("detector model not found at {path} (see assets/models/README.md)")]
    ModelMissing {
        /// The path.
        path: PathBuf,
    },
    /// ONNX Runtime could not make a session from the model file (corrupt or unsupported).
    #[error("cannot load detector model {path}: {message}")]
    ModelLoad {
        /// The model.
        path: PathBuf,
        /// ONNX Runtime's message.
        message: String,
    },
    /// The model loads but its inputs or outputs are not those of the SSD it must be.
    #[error("detector model {path} does not fit: {problem}")]
    ModelInterface {
        /// The model.
        path: PathBuf,
        /// What is wrong (which tensor, expected vs found).
        problem: String,
    },
    /// The configured execution provider could not be registered.
    #[error("execution provider `{provider}` is not available in {library}: {message}")]
    ExecutionProvider {
        /// The provider.
        provider: String,
        /// The runtime library in use.
        library: PathBuf,
        /// ONNX Runtime's message.
        message: String,
    },
    /// Running the model failed.
    #[error("inference failed: {0}")]
    Inference(String),
    /// The labels file is unreadable or malformed.
    #[error("labels file {path}: {message}")]
    Labels {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A configured class name is not in the labels.
    #[error("class `{name}` in `detector.classes` is not a label of {labels}")]
    UnknownClass {
        /// The name.
        name: String,
        /// The labels file.
        labels: PathBuf,
    },
    /// A frame whose size does not match its buffer, or is too small for the tiles.
    #[error("bad frame: {0}")]
    Frame(String),
}
