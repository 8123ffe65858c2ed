//! Loading ONNX Runtime (once per process) and choosing its execution provider.
//!
//! ehc builds `ort` with `load-dynamic`: the shared library is opened at run time with
//! `ort::init_from`, so a missing or wrong library is a [`DetectorError`], not a panic or a link
//! failure. Which file: the `ORT_DYLIB_PATH` environment variable when set, else
//! `detector.onnxruntime_library` (default `vendor/onnxruntime/libonnxruntime.so.1.32.0`, which
//! `scripts/setup.sh` extracts from the pinned PyPI `onnxruntime` 1.32.0 wheel: the CPU build).
//! ONNX Runtime allows one environment per process, so the first successful load is kept and a
//! later request for another file is refused ([`DetectorError::RuntimeConflict`]).
//!
//! # Execution providers (`detector.execution_provider`)
//! - `cpu` (default): the PyPI wheel's only provider; threads from `detector.intra_threads`.
//! - `cuda` / `tensorrt`: NVIDIA GPUs (a Jetson with JetPack, a desktop GPU). They need an ONNX
//!   Runtime built with them: on a Jetson, the `onnxruntime-gpu` wheel of NVIDIA's Jetson Zoo for
//!   your JetPack (or a build with `--use_cuda --use_tensorrt`); point the library key at its
//!   `libonnxruntime.so.*` (`libonnxruntime_providers_cuda.so` etc. must sit beside it). TensorRT
//!   builds an engine for the model on first use (tens of seconds on a Jetson); set
//!   `ORT_TENSORRT_ENGINE_CACHE_ENABLE=1` to keep it between runs. A provider that cannot be
//!   registered is an error naming the provider and library: ehc never silently falls back to the
//!   CPU on a machine that was configured for a GPU.
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use ort::environment::Environment;
use serde::{Deserialize, Serialize};

use crate::error::DetectorError;

/// Where inference runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ExecutionProvider {
    /// ONNX Runtime's CPU provider.
    #[default]
    Cpu,
    /// NVIDIA CUDA.
    Cuda,
    /// NVIDIA TensorRT (falls back to CUDA for unsupported nodes inside ONNX Runtime).
    Tensorrt,
}

impl ExecutionProvider {
    /// The name used in config and errors.
    pub fn name(self) -> &'static str {
        match self {
            Self::Cpu => "cpu",
            Self::Cuda => "cuda",
            Self::Tensorrt => "tensorrt",
        }
    }
}

/// The library to load: `ORT_DYLIB_PATH` when set and non-empty, else `configured`.
pub fn resolve_library_path(configured: &Path) -> PathBuf {
    match std::env::var_os("ORT_DYLIB_PATH") {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => configured.to_owned(),
    }
}

/// A loaded ONNX Runtime: the process's environment and the library it came from.
#[derive(Clone)]
pub struct OnnxRuntime {
    environment: Environment,
    library: PathBuf,
}

impl std::fmt::Debug for OnnxRuntime {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxRuntime").field("library", &self.library).finish_non_exhaustive()
    }
}

static LOADED: Mutex<Option<OnnxRuntime>> = Mutex::new(None);

impl OnnxRuntime {
    /// Loads the library at `path` (exactly this path; see [`resolve_library_path`]) or returns
    /// the runtime already loaded from it.
    pub fn load(path: &Path) -> Result<Self, DetectorError> {
        let mut loaded = LOADED.lock().unwrap_or_else(|e| e.into_inner());
        let canonical = path.canonicalize().ok();
        if let Some(rt) = loaded.as_ref() {
            if canonical.as_deref() == Some(rt.library.as_path()) {
                return Ok(rt.clone());
            }
            return Err(DetectorError::RuntimeConflict {
                loaded: rt.library.clone(),
                requested: path.to_owned(),
            });
        }
        let Some(library) = canonical.filter(|p| p.is_file()) else {
            return Err(DetectorError::RuntimeMissing { path: path.to_owned() });
        };
        let builder = ort::init_from(&library)
            .map_err(|e| DetectorError::RuntimeLoad { path: library.clone(), message: e.to_string() })?;
        let environment = builder
            .with_name("ehc")
            .build()
            .map_err(|e| DetectorError::RuntimeLoad { path: library.clone(), message: e.to_string() })?;
        let rt = Self { environment, library };
        *loaded = Some(rt.clone());
        Ok(rt)
    }

    /// The process's ONNX Runtime environment.
    pub fn environment(&self) -> &Environment {
        &self.environment
    }

    /// The library file in use (canonical path).
    pub fn library(&self) -> &Path {
        &self.library
    }
}
