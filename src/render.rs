//! `ehc render`: fly a scenario and write what the drone's camera sees as a MOTChallenge
//! sequence: `DIR/img1/000001.png …`, `DIR/gt/gt.txt` (`frame,id,x,y,w,h,1,1,visibility`,
//! 1-based frames, ids and pixel coordinates, as MOT15 gt files) and `DIR/seqinfo.ini`; with
//! `--overlay`, the same frames with the ground-truth boxes drawn, in `DIR/overlay/`.
//!
//! The frames are rendered by [`ehc_sim::render::SceneRenderer`] from the simulator's ground truth
//! after each step (the drone's rapier pose with its tilt, the elephants' poses), the same
//! renderer and inputs that `ehc_sim::SimCameraPlugin` publishes as `CameraFrame`s. No video is
//! written (the root crate does not depend on OpenCV); `ffmpeg -i DIR/img1/%06d.png` makes one.
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use ehc_core::time::thread_cpu_ns;
use ehc_sim::camera::{CameraPose, Lighting};
use ehc_sim::render::{ElephantPose, GaitTracker, GtBox, RenderedFrame, Scene, SceneRenderer};

use crate::config::EhcConfig;
use crate::run::Simulation;

/// What `ehc render` does.
#[derive(Debug, Clone)]
pub struct RenderOptions {
    /// Frames to render.
    pub frames: u32,
    /// Simulated seconds to fly before the first frame.
    pub skip_s: f64,
    /// Output directory (MOTChallenge layout); `None` with `bench`.
    pub out_dir: Option<PathBuf>,
    /// Also write frames with the ground-truth boxes drawn.
    pub overlay: bool,
}

/// What a render produced.
#[derive(Debug, Clone)]
pub struct RenderSummary {
    /// Frames rendered.
    pub frames: u32,
    /// Ground-truth boxes over all frames.
    pub boxes: usize,
    /// Seconds to bake the ground texture (once per seed).
    pub bake_s: f64,
    /// Milliseconds per frame of the renderer alone (no simulation, no PNG), each frame: wall.
    pub render_ms: Vec<f64>,
    /// The same, CPU time of the rendering thread (Linux; empty elsewhere): what one core
    /// spends, whatever else the machine runs.
    pub render_cpu_ms: Vec<f64>,
    /// Files written.
    pub files: Vec<PathBuf>,
}

/// The camera's view of everything the simulator knows, after the latest step.
pub fn scene_inputs(
    sim: &Simulation,
    gait: &mut GaitTracker,
    dt_s: f32,
) -> (CameraPose, Vec<ElephantPose>, Lighting) {
    let cfg = sim.config();
    let truth = sim.truth();
    let stride = cfg.sim.camera.elephant_stride_m;
    let elephants = truth
        .elephants
        .iter()
        .map(|e| {
            let speed = e.velocity_m_s.truncate().length();
            ElephantPose {
                id: e.id,
                position_m: e.position_m,
                yaw_rad: e.yaw_rad,
                gait_phase_rad: gait.advance(e.id, speed, dt_s, stride),
                speed_m_s: speed,
            }
        })
        .collect();
    let pose = CameraPose::on_drone(&cfg.sim.camera, truth.drone.position_m, truth.drone.attitude);
    let unix_s = cfg.sim.start_unix_s as f64 + truth.time_s;
    let lighting = Lighting::at(unix_s, cfg.world.base.lat_deg, cfg.world.base.lon_deg);
    (pose, elephants, lighting)
}

/// Fly `cfg` and render `options.frames` frames at the camera's frame rate.
pub fn render_sequence(cfg: &EhcConfig, options: &RenderOptions) -> Result<RenderSummary> {
    anyhow::ensure!(options.frames > 0, "--frames must be at least 1");
    anyhow::ensure!(
        options.skip_s.is_finite() && options.skip_s >= 0.0,
        "--skip must be a non-negative number of seconds, got {}",
        options.skip_s
    );
    let cam = &cfg.sim.camera;
    let steps_per_frame = (cfg.core.step_hz / cam.frame_rate_hz).round().max(1.0) as u64;
    let frame_dt = steps_per_frame as f64 / cfg.core.step_hz;
    let mut files = Vec::new();
    if let Some(dir) = &options.out_dir {
        for sub in ["img1", "gt"].iter().chain(options.overlay.then_some(&"overlay")) {
            let d = dir.join(sub);
            fs::create_dir_all(&d)
                .with_context(|| format!("cannot create output directory {}", d.display()))?;
        }
    }
    // The simulation itself never renders: frames are made here, from its ground truth.
    let mut sim_cfg = cfg.clone();
    sim_cfg.sim.camera.enabled = false;
    let mut sim = Simulation::new(&sim_cfg);
    sim.run_for(options.skip_s);
    let t0 = Instant::now();
    let mut renderer = SceneRenderer::new(cam, &cfg.world, cfg.sim.elephants.half_extents_m, cfg.core.seed);
    let bake_s = t0.elapsed().as_secs_f64();
    let mut gait = GaitTracker::default();
    let mut gt_text = String::new();
    let mut render_ms = Vec::with_capacity(options.frames as usize);
    let mut render_cpu_ms = Vec::with_capacity(options.frames as usize);
    let mut boxes = 0;
    for k in 0..options.frames {
        if k > 0 {
            for _ in 0..steps_per_frame {
                sim.step();
            }
        }
        let (pose, elephants, lighting) =
            scene_inputs(&sim, &mut gait, if k > 0 { frame_dt as f32 } else { 0.0 });
        let (t, cpu) = (Instant::now(), thread_cpu_ns());
        let frame =
            renderer.render(&pose, &Scene { elephants: &elephants, lighting, markers: &[] }, u64::from(k));
        render_ms.push(t.elapsed().as_secs_f64() * 1e3);
        if let (Some(a), Some(b)) = (cpu, thread_cpu_ns()) {
            render_cpu_ms.push(b.saturating_sub(a) as f64 * 1e-6);
        }
        boxes += frame.gt.len();
        for b in &frame.gt {
            writeln!(gt_text, "{}", b.mot_line(u64::from(k) + 1)).expect("writing to a String");
        }
        if let Some(dir) = &options.out_dir {
            let name = format!("{:06}.png", k + 1);
            let path = dir.join("img1").join(&name);
            write_png(&path, &frame)?;
            if k == 0 {
                files.push(dir.join("img1"));
            }
            if options.overlay {
                let mut shown = frame.clone();
                draw_boxes(&mut shown, &frame.gt);
                write_png(&dir.join("overlay").join(&name), &shown)?;
                if k == 0 {
                    files.push(dir.join("overlay"));
                }
            }
        }
    }
    if let Some(dir) = &options.out_dir {
        let gt = dir.join("gt/gt.txt");
        crate::output::write_atomic(&gt, gt_text.as_bytes())?;
        files.push(gt);
        let seqinfo = dir.join("seqinfo.ini");
        let name = dir.file_name().map_or_else(|| "ehc".to_string(), |n| n.to_string_lossy().into_owned());
        let text = format!(
            "[Sequence]\nname={name}\nimDir=img1\nframeRate={}\nseqLength={}\nimWidth={}\nimHeight={}\nimExt=.png\n",
            cam.frame_rate_hz, options.frames, cam.width_px, cam.height_px
        );
        crate::output::write_atomic(&seqinfo, text.as_bytes())?;
        files.push(seqinfo);
    }
    Ok(RenderSummary { frames: options.frames, boxes, bake_s, render_ms, render_cpu_ms, files })
}

/// Write `frame` as an 8-bit RGB PNG.
pub fn write_png(path: &Path, frame: &RenderedFrame) -> Result<()> {
    crate::output::write_with(path, |temp| {
        image::save_buffer_with_format(
            temp,
            &frame.rgb,
            frame.width,
            frame.height,
            image::ColorType::Rgb8,
            image::ImageFormat::Png,
        )
        .with_context(|| format!("cannot write {}", path.display()))
    })
}

/// Draw each box as a 2-pixel yellow outline (cyan when less than half visible).
pub fn draw_boxes(frame: &mut RenderedFrame, boxes: &[GtBox]) {
    let (w, h) = (frame.width as i64, frame.height as i64);
    for b in boxes {
        let colour = if b.visibility() >= 0.5 { [255, 230, 0] } else { [0, 230, 255] };
        let (x0, y0) = (b.x as i64 - 1, b.y as i64 - 1);
        let (x1, y1) = ((b.x + b.w) as i64, (b.y + b.h) as i64);
        let mut put = |x: i64, y: i64| {
            if (0..w).contains(&x) && (0..h).contains(&y) {
                let i = ((y * w + x) * 3) as usize;
                frame.rgb[i..i + 3].copy_from_slice(&colour);
            }
        };
        for k in 0..2 {
            for x in x0 - k..=x1 + k {
                put(x, y0 - k);
                put(x, y1 + k);
            }
            for y in y0 - k..=y1 + k {
                put(x0 - k, y);
                put(x1 + k, y);
            }
        }
    }
}
