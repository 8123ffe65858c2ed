//! `[camera]`: which camera `ehc run` opens and how it is mounted (the hardware counterpart of
//! `[sim.camera]`'s geometry keys).
use std::path::PathBuf;

use bevy::math::Vec3;
use ehc_core::camera::CameraGeometry;
use ehc_core::config::{Validate, Validator};
use serde::Deserialize;

use crate::CameraSource;

/// `[camera]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// `device:N` (V4L2 `/dev/videoN`), `gstreamer:PIPELINE` (ending in `appsink`) or
    /// `file:PATH` (a recorded video).
    pub source: String,
    /// Image width the geometry is calibrated at, pixels (frames of another size rescale it).
    pub width_px: u32,
    /// Image height, pixels.
    pub height_px: u32,
    /// Horizontal field of view, degrees.
    pub hfov_deg: f32,
    /// Gimbal pitch below the body's horizon, degrees (−90 = nadir).
    pub gimbal_pitch_deg: f32,
    /// Gimbal yaw right of the nose, degrees.
    pub gimbal_yaw_deg: f32,
    /// A 3-axis gimbal that cancels roll and pitch.
    pub stabilised: bool,
    /// Optical centre from the body centre (forward, left, up), metres.
    pub mount_offset_m: [f32; 3],
    /// Wait between reopen attempts after the device dropped, seconds.
    pub reconnect_interval_s: f64,
    /// A `file:` source is read at this rate, frames per second (0: as fast as it decodes).
    pub file_rate_hz: f64,
    /// A `file:` source starts again when it ends (bench footage standing in for a camera).
    pub loop_file: bool,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            source: "device:0".into(),
            width_px: 1280,
            height_px: 720,
            hfov_deg: 75.0,
            gimbal_pitch_deg: -53.0,
            gimbal_yaw_deg: 0.0,
            stabilised: true,
            mount_offset_m: [0.05, 0.0, -0.08],
            reconnect_interval_s: 0.5,
            file_rate_hz: 30.0,
            loop_file: false,
        }
    }
}

impl CameraConfig {
    /// The source `source` names, or why it names none.
    pub fn parsed_source(&self) -> Result<CameraSource, String> {
        parse_source(&self.source)
    }

    /// The geometry the autonomy projects with.
    pub fn geometry(&self) -> CameraGeometry {
        CameraGeometry {
            stabilised: self.stabilised,
            mount_offset_m: Vec3::from_array(self.mount_offset_m),
            ..CameraGeometry::new(
                self.width_px,
                self.height_px,
                self.hfov_deg,
                self.gimbal_pitch_deg,
                self.gimbal_yaw_deg,
            )
        }
    }
}

/// `device:N` | `gstreamer:PIPELINE` | `file:PATH`.
pub fn parse_source(s: &str) -> Result<CameraSource, String> {
    let (kind, rest) = s
        .split_once(':')
        .ok_or_else(|| format!("`{s}`: expected `device:N`, `gstreamer:PIPELINE` or `file:PATH`"))?;
    match kind {
        "device" => rest
            .parse::<i32>()
            .ok()
            .filter(|i| *i >= 0)
            .map(CameraSource::Device)
            .ok_or_else(|| format!("`{s}`: the device index must be a number 0 or more")),
        "gstreamer" if rest.contains("appsink") => Ok(CameraSource::Pipeline(rest.to_string())),
        "gstreamer" => Err(format!("`{s}`: a GStreamer pipeline for OpenCV must end in `appsink`")),
        "file" if !rest.is_empty() => Ok(CameraSource::File(PathBuf::from(rest))),
        "file" => Err(format!("`{s}`: the file path is empty")),
        _ => Err(format!("`{s}`: unknown source kind `{kind}` (device, gstreamer or file)")),
    }
}

impl Validate for CameraConfig {
    fn validate(&self, v: &mut Validator) {
        if let Err(e) = self.parsed_source() {
            v.fail("source", e);
        }
        v.range("width_px", self.width_px.into(), 16.0, 16384.0);
        v.range("height_px", self.height_px.into(), 16.0, 16384.0);
        v.range("hfov_deg", self.hfov_deg.into(), 1.0, 170.0);
        v.range("gimbal_pitch_deg", self.gimbal_pitch_deg.into(), -90.0, 30.0);
        v.range("gimbal_yaw_deg", self.gimbal_yaw_deg.into(), -180.0, 180.0);
        for (i, m) in self.mount_offset_m.iter().enumerate() {
            v.range(&format!("mount_offset_m[{i}]"), (*m).into(), -2.0, 2.0);
        }
        v.range("reconnect_interval_s", self.reconnect_interval_s, 0.01, 60.0);
        v.range("file_rate_hz", self.file_rate_hz, 0.0, 1000.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sources_parse_and_bad_ones_say_why() {
        assert_eq!(parse_source("device:2"), Ok(CameraSource::Device(2)));
        assert_eq!(parse_source("file:/tmp/a b.avi"), Ok(CameraSource::File("/tmp/a b.avi".into())));
        let gst = "nvarguscamerasrc ! video/x-raw(memory:NVMM),width=1280,height=720 ! nvvidconv ! video/x-raw,format=BGRx ! videoconvert ! video/x-raw,format=BGR ! appsink";
        assert_eq!(parse_source(&format!("gstreamer:{gst}")), Ok(CameraSource::Pipeline(gst.into())));
        for (bad, says) in [
            ("/dev/video0", "expected"),
            ("device:-1", "number"),
            ("device:zero", "number"),
            ("gstreamer:v4l2src ! autovideosink", "appsink"),
            ("file:", "empty"),
            ("usb:0", "unknown source kind `usb`"),
        ] {
            let e = parse_source(bad).unwrap_err();
            assert!(e.contains(says) && e.contains(bad), "{bad}: {e}");
        }
    }

    #[test]
    fn the_geometry_is_the_configured_camera() {
        let c = CameraConfig::default();
        let g = c.geometry();
        assert_eq!((g.width_px, g.height_px), (1280, 720));
        // f = (w/2) / tan(hfov/2) = 640 / tan(37.5°) = 834.05 px.
        assert!((g.focal_px - 834.05).abs() < 0.05, "{}", g.focal_px);
        assert!(g.stabilised && g.gimbal_pitch_deg == -53.0);
        assert_eq!(g.mount_offset_m, Vec3::new(0.05, 0.0, -0.08));
        let mut v = Validator::new();
        c.validate(&mut v);
        assert!(v.into_issues().is_empty());
        let bad = CameraConfig { source: "usb:0".into(), hfov_deg: 0.0, ..c };
        let mut v = Validator::new();
        bad.validate(&mut v);
        let issues: Vec<String> = v.into_issues().into_iter().map(|i| i.key).collect();
        assert!(issues.iter().any(|i| i.contains("source")), "{issues:?}");
        assert!(issues.iter().any(|i| i.contains("hfov_deg")), "{issues:?}");
    }
}
