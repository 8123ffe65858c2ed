//! `ehc replay` on Debian opencv-doc's vtest.avi (people walking): the real detector and the
//! flow tracker write an annotated video and MOTChallenge results, and print the FPS; errors
//! name the file.
use crate::common;

use std::collections::BTreeMap;

use crate::common::{VTEST, ehc, text};

#[test]
fn replay_tracks_people_in_vtest_and_writes_video_results_and_fps() {
    let dir = common::temp_dir("replay-vtest");
    let out = dir.join("out");
    // Every tile on every 2nd frame: people are found early and confirmed within the 16 frames.
    let config = dir.join("all_tiles.toml");
    let base = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/default.toml"),
    )
    .unwrap();
    assert!(base.contains("tiles_per_run = 1 "), "configs/default.toml changed: update this test");
    std::fs::write(&config, base.replacen("tiles_per_run = 1 ", "tiles_per_run = 6 ", 1)).unwrap();
    let o = ehc(&[
        "replay",
        "--video",
        VTEST,
        "--frames",
        "16",
        "--detect-every",
        "2",
        "--config",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stdout}\n{stderr}");
    assert!(stdout.starts_with("replayed 16 frames (768x576"), "{stdout}");
    let fps: f64 = stdout
        .split_whitespace()
        .zip(stdout.split_whitespace().skip(1))
        .find(|(_, unit)| *unit == "FPS")
        .map(|(v, _)| v.parse().unwrap())
        .unwrap_or_else(|| panic!("no FPS printed: {stdout}"));
    assert!(fps > 0.0, "{stdout}");
    assert!(stdout.contains("(8 runs,"), "{stdout}");
    // CPU time and peak memory, measured from /proc: the model and frames take tens of MB.
    let line = stdout.lines().find(|l| l.starts_with("CPU ")).unwrap_or_else(|| panic!("{stdout}"));
    let mb: f64 = line.rsplit("peak memory ").next().unwrap().trim_end_matches(" MB").parse().unwrap();
    assert!(mb > 20.0 && mb < 2000.0, "{line}");
    assert!(!line.contains("unknown"), "{line}");

    let video = out.join("tracks.avi");
    assert!(std::fs::metadata(&video).unwrap().len() > 10_000, "{stdout}");
    let mut frames = ehc_detector::media::VideoFrames::open(&video).unwrap();
    let mut written = 0;
    while frames.next_frame().unwrap().is_some() {
        written += 1;
    }
    assert_eq!(written, 16);

    // Results: 10 fields, 1-based frames within the replay, each id once per frame, and people
    // tracked over several frames under the same id.
    let results = std::fs::read_to_string(out.join("results.txt")).unwrap();
    let mut frames_of: BTreeMap<u64, Vec<u64>> = BTreeMap::new();
    let mut last = (0u64, 0u64);
    for line in results.lines() {
        let f: Vec<f64> = line.split(',').map(|v| v.parse().unwrap()).collect();
        assert_eq!(f.len(), 10, "{line}");
        assert_eq!(&f[7..], &[-1.0, -1.0, -1.0], "{line}");
        let (frame, id) = (f[0] as u64, f[1] as u64);
        assert!((1..=16).contains(&frame) && id >= 1, "{line}");
        assert!(f[4] > 0.0 && f[5] > 0.0 && (0.0..=1.0).contains(&f[6]), "{line}");
        assert!((frame, id) > last, "not sorted by frame then id, or a duplicate: {line}");
        last = (frame, id);
        frames_of.entry(id).or_default().push(frame);
    }
    let long: Vec<_> = frames_of.iter().filter(|(_, fs)| fs.len() >= 5).collect();
    assert!(long.len() >= 2, "fewer than 2 tracks kept for 5+ frames: {frames_of:?}\n{stdout}");
    // A track's box moves smoothly between consecutive frames (the same person, not a swap).
    let boxes: Vec<(u64, u64, [f64; 4])> = results
        .lines()
        .map(|l| {
            let f: Vec<f64> = l.split(',').map(|v| v.parse().unwrap()).collect();
            (f[1] as u64, f[0] as u64, [f[2], f[3], f[4], f[5]])
        })
        .collect();
    for (id, frame, b) in &boxes {
        if let Some((_, _, prev)) = boxes.iter().find(|(i, fr, _)| i == id && *fr + 1 == *frame) {
            let centre = |b: &[f64; 4]| (b[0] + b[2] / 2.0, b[1] + b[3] / 2.0);
            let (a, c) = (centre(prev), centre(b));
            let jump = ((a.0 - c.0).powi(2) + (a.1 - c.1).powi(2)).sqrt();
            assert!(jump < 0.5 * b[3].max(prev[3]), "track {id} jumped {jump:.0} px into frame {frame}");
        }
    }
    let det = std::fs::read_to_string(out.join("det.txt")).unwrap();
    assert!(det.lines().all(|l| l.split(',').next().unwrap().parse::<u64>().unwrap() % 2 == 1), "{det}");
}

#[test]
fn replay_errors_name_the_video() {
    let o = ehc(&["replay", "--video", "/nonexistent/flight.mp4"]);
    let (_, stderr) = text(&o);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("/nonexistent/flight.mp4") && stderr.contains("does not exist"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");

    let dir = common::temp_dir("replay-errors");
    let junk = dir.join("junk.avi");
    std::fs::write(&junk, b"not a video at all").unwrap();
    let o = ehc(&["replay", "--video", junk.to_str().unwrap(), "--out", dir.join("out").to_str().unwrap()]);
    let (_, stderr) = text(&o);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("junk.avi") && !stderr.contains("panicked"), "{stderr}");
}

#[test]
fn replay_resizes_footage_to_the_camera_size_and_reads_image_sequences() {
    let dir = common::temp_dir("replay-size");
    let out = dir.join("out");
    let o = ehc(&[
        "replay",
        "--video",
        common::VTEST,
        "--frames",
        "4",
        "--size",
        "640x360",
        "--out",
        out.to_str().unwrap(),
    ]);
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stdout}\n{stderr}");
    assert!(stdout.starts_with("replayed 4 frames (640x360"), "{stdout}");
    // The annotated frames, written as a video, come back at that size.
    let mut v = ehc_detector::media::VideoFrames::open(&out.join("tracks.avi")).unwrap();
    let f = v.next_frame().unwrap().unwrap();
    assert_eq!((f.width, f.height), (640, 360));

    // An image sequence (`ehc render`'s layout) reads as a video.
    let seq = dir.join("img1");
    std::fs::create_dir_all(&seq).unwrap();
    for i in 1..=3u32 {
        let img = image::RgbImage::from_fn(96, 64, |x, y| {
            image::Rgb([(x * 2) as u8, (y * 3) as u8, (i * 40) as u8])
        });
        img.save(seq.join(format!("{i:06}.png"))).unwrap();
    }
    let pattern = seq.join("%06d.png");
    let o =
        ehc(&["replay", "--video", pattern.to_str().unwrap(), "--out", dir.join("out2").to_str().unwrap()]);
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stdout}\n{stderr}");
    assert!(stdout.starts_with("replayed 3 frames (96x64"), "{stdout}");

    for bad in ["1280", "10x10", "1280x720x3", "wide"] {
        let o = ehc(&["replay", "--video", common::VTEST, "--size", bad]);
        let (_, stderr) = text(&o);
        assert!(!o.status.success() && stderr.contains(bad), "{bad}: {stderr}");
    }
}
