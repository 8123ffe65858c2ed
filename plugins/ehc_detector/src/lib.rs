//! # ehc_detector — the tiled SSD elephant detector (to be filled by the detector issue)
//!
//! Will own: the SSD MobileNet v2 (COCO, 300x300) on ONNX Runtime through `ort`, run on six
//! overlapping tiles of the 1280x720 frame chosen by an attention-and-aging scheduler every N
//! frames, boxes merged by class-aware NMS, and the simulated detector that uses the same
//! scheduler. Reads `CameraFrame` and `Tracks`, writes `Detections`, runs in `EhcPhase::Perceive`.
//! Nothing is implemented yet.
