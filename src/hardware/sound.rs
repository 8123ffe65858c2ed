//! The bee-sound emitter on hardware: a player program run while the mission wants the sound.
//!
//! The mission writes `SoundCommand { on }` every step (`Control`); [`SoundPlayerPlugin`]
//! drains it in `Act`. While on, the `[sound] player` command runs (started again whenever it
//! exits, so a short clip loops); off kills it. `{wav}` in the command is replaced by the path
//! of a synthesised buzz ([`bee_buzz_wav`]) written next to the run's log. With no player
//! (`player = []`) the switches are only logged, so a drone without a speaker still flies.
//! A player that cannot be started is logged once per switch-on and the loop goes on.
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};

use bevy::prelude::*;
use ehc_core::config::{Validate, Validator};
use ehc_core::prelude::*;
use serde::Deserialize;

/// `[sound]`: the speaker on the drone.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SoundConfig {
    /// The player's argv, e.g. `["aplay", "-q", "{wav}"]`; empty: no speaker, switches logged.
    pub player: Vec<String>,
    /// Fundamental of the synthesised buzz, Hz.
    pub buzz_hz: f32,
    /// Length of the synthesised clip, seconds (the player loops it).
    pub clip_s: f32,
    /// Sample rate of the clip, Hz.
    pub sample_rate_hz: u32,
}

impl Default for SoundConfig {
    fn default() -> Self {
        Self { player: Vec::new(), buzz_hz: 230.0, clip_s: 2.0, sample_rate_hz: 16_000 }
    }
}

impl Validate for SoundConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("buzz_hz", self.buzz_hz.into(), 50.0, 2000.0);
        v.range("clip_s", self.clip_s.into(), 0.1, 60.0);
        v.range("sample_rate_hz", self.sample_rate_hz.into(), 8000.0, 96_000.0);
        if self.sample_rate_hz as f32 <= 8.0 * self.buzz_hz {
            v.fail("sample_rate_hz", "must be above 8 x buzz_hz (the buzz has harmonics up to the 4th)");
        }
        if self.player.first().is_some_and(|p| p.trim().is_empty()) {
            v.fail("player", "the program name is empty");
        }
    }
}

/// A mono 16-bit PCM WAV of a swarm-like buzz: a fundamental at `buzz_hz` with three
/// harmonics (1, 1/2, 1/3, 1/4), a slow 0.8 % frequency wobble and 6 Hz amplitude flutter (many
/// wings slightly out of step), faded in and out over 20 ms so the loop does not click.
pub fn bee_buzz_wav(buzz_hz: f32, clip_s: f32, sample_rate_hz: u32) -> Vec<u8> {
    let n = (clip_s * sample_rate_hz as f32) as usize;
    let rate = sample_rate_hz as f32;
    let fade = (0.02 * rate) as usize;
    let mut phase = 0.0f32;
    let mut pcm = Vec::with_capacity(n);
    for i in 0..n {
        let t = i as f32 / rate;
        let f = buzz_hz * (1.0 + 0.008 * (std::f32::consts::TAU * 0.7 * t).sin());
        phase = (phase + std::f32::consts::TAU * f / rate) % (std::f32::consts::TAU * 12.0);
        let tone: f32 = (1..=4).map(|k| (phase * k as f32).sin() / k as f32).sum::<f32>() / 2.08;
        let flutter = 0.85 + 0.15 * (std::f32::consts::TAU * 6.0 * t).sin();
        let edge = (i.min(n - 1 - i) as f32 / fade as f32).min(1.0);
        pcm.push((tone * flutter * edge * 0.8 * i16::MAX as f32) as i16);
    }
    let data_len = (pcm.len() * 2) as u32;
    let mut w = Vec::with_capacity(44 + data_len as usize);
    w.extend_from_slice(b"RIFF");
    w.extend_from_slice(&(36 + data_len).to_le_bytes());
    w.extend_from_slice(b"WAVEfmt ");
    w.extend_from_slice(&16u32.to_le_bytes());
    w.extend_from_slice(&1u16.to_le_bytes()); // PCM
    w.extend_from_slice(&1u16.to_le_bytes()); // mono
    w.extend_from_slice(&sample_rate_hz.to_le_bytes());
    w.extend_from_slice(&(sample_rate_hz * 2).to_le_bytes());
    w.extend_from_slice(&2u16.to_le_bytes());
    w.extend_from_slice(&16u16.to_le_bytes());
    w.extend_from_slice(b"data");
    w.extend_from_slice(&data_len.to_le_bytes());
    for s in pcm {
        w.extend_from_slice(&s.to_le_bytes());
    }
    w
}

/// What the emitter did (for the run summary).
#[derive(Resource, Debug, Clone, Default, PartialEq, Eq)]
pub struct SoundStatus {
    /// The mission wants the sound now.
    pub on: bool,
    /// Times it was switched on.
    pub switched_on: u64,
    /// Times the player was started (restarts of a finished clip included).
    pub player_starts: u64,
    /// Player start failures.
    pub player_errors: u64,
}

/// The running player, if any.
#[derive(Resource, Default)]
pub struct SoundPlayer {
    argv: Vec<String>,
    child: Option<Child>,
    failed_this_switch: bool,
}

impl Drop for SoundPlayer {
    fn drop(&mut self) {
        stop(&mut self.child);
    }
}

fn stop(child: &mut Option<Child>) {
    if let Some(mut c) = child.take() {
        let _ = c.kill();
        let _ = c.wait();
    }
}

/// Adds the emitter; the clip (if the player names `{wav}`) is written into `dir`.
pub struct SoundPlayerPlugin {
    /// `[sound]`.
    pub config: SoundConfig,
    /// Where `bee.wav` goes.
    pub dir: PathBuf,
}

impl SoundPlayerPlugin {
    /// The player's argv with `{wav}` resolved, writing the clip if it is needed.
    pub fn prepare(&self) -> std::io::Result<Vec<String>> {
        let c = &self.config;
        if !c.player.iter().any(|a| a.contains("{wav}")) {
            return Ok(c.player.clone());
        }
        let wav = self.dir.join("bee.wav");
        std::fs::write(&wav, bee_buzz_wav(c.buzz_hz, c.clip_s, c.sample_rate_hz))?;
        let path = wav.to_string_lossy();
        Ok(c.player.iter().map(|a| a.replace("{wav}", &path)).collect())
    }
}

impl Plugin for SoundPlayerPlugin {
    fn build(&self, app: &mut App) {
        let argv = self.prepare().unwrap_or_else(|e| {
            log::error!(target: "ehc::sound", "cannot write the buzz clip in {}: {e}; no sound", self.dir.display());
            Vec::new()
        });
        app.insert_resource(SoundPlayer { argv, child: None, failed_this_switch: false })
            .init_resource::<SoundStatus>()
            .add_systems(FixedUpdate, drive_player.in_set(EhcPhase::Act));
    }
}

fn spawn(argv: &[String]) -> std::io::Result<Child> {
    Command::new(&argv[0])
        .args(&argv[1..])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
}

/// `Act`: follow the latest `SoundCommand`.
fn drive_player(
    mut commands: MessageReader<SoundCommand>,
    mut player: ResMut<SoundPlayer>,
    mut status: ResMut<SoundStatus>,
) {
    let Some(on) = commands.read().last().map(|c| c.on) else { return };
    let player = &mut *player;
    if on != status.on {
        status.on = on;
        if on {
            status.switched_on += 1;
            player.failed_this_switch = false;
        }
        log::info!(target: "ehc::sound", "bee sound {}", if on { "on" } else { "off" });
    }
    if !on {
        stop(&mut player.child);
        return;
    }
    if player.argv.is_empty() {
        return;
    }
    // Running still? A clip that ended starts again.
    if let Some(c) = player.child.as_mut()
        && matches!(c.try_wait(), Ok(None))
    {
        return;
    }
    player.child = None;
    match spawn(&player.argv) {
        Ok(c) => {
            status.player_starts += 1;
            player.child = Some(c);
        }
        Err(e) => {
            status.player_errors += 1;
            if !std::mem::replace(&mut player.failed_this_switch, true) {
                log::error!(target: "ehc::sound", "cannot start the sound player `{}`: {e}", player.argv[0]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whether `path` holds a RIFF/WAVE file with its format chunk first, as written here.
    fn is_pcm_wav(path: &std::path::Path) -> bool {
        std::fs::read(path).is_ok_and(|b| b.len() > 44 && &b[0..4] == b"RIFF" && &b[8..16] == b"WAVEfmt ")
    }

    fn samples(wav: &[u8]) -> Vec<f32> {
        wav[44..].chunks_exact(2).map(|b| i16::from_le_bytes([b[0], b[1]]) as f32).collect()
    }

    /// Power at `f` Hz (Goertzel), normalised by the clip's length.
    fn power(x: &[f32], f: f32, rate: f32) -> f32 {
        let w = std::f32::consts::TAU * f / rate;
        let (mut s1, mut s2) = (0.0f32, 0.0f32);
        for &v in x {
            let s = v + 2.0 * w.cos() * s1 - s2;
            s2 = s1;
            s1 = s;
        }
        (s1 * s1 + s2 * s2 - 2.0 * w.cos() * s1 * s2) / (x.len() as f32).powi(2)
    }

    #[test]
    fn the_buzz_is_a_valid_wav_with_its_energy_at_the_fundamental_and_harmonics() {
        let wav = bee_buzz_wav(230.0, 1.0, 16_000);
        assert_eq!(&wav[0..4], b"RIFF");
        assert_eq!(u32::from_le_bytes(wav[4..8].try_into().unwrap()) as usize, wav.len() - 8);
        assert_eq!(u32::from_le_bytes(wav[24..28].try_into().unwrap()), 16_000);
        let x = samples(&wav);
        assert_eq!(x.len(), 16_000);
        let fundamental = power(&x, 230.0, 16_000.0);
        let second = power(&x, 460.0, 16_000.0);
        // Between the harmonics, and far above them, there is next to nothing.
        for off in [345.0, 1500.0, 3000.0] {
            assert!(power(&x, off, 16_000.0) < fundamental / 100.0, "{off} Hz");
        }
        assert!(second < fundamental && second > fundamental / 20.0, "{fundamental} {second}");
        // Faded at both ends, so the loop does not click.
        assert!(x[0].abs() < 1.0 && x[x.len() - 1].abs() < 400.0);
        assert!(x.iter().all(|v| v.abs() < i16::MAX as f32));
    }

    #[test]
    fn the_player_runs_while_on_restarts_when_it_ends_and_is_killed_off() {
        let dir = std::env::temp_dir().join(format!("ehc-sound-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let marker = dir.join("starts");
        // A "player" that records each start and plays for 0.2 s; {wav} must be the clip.
        let script = format!("test -s \"$0\" && echo x >> {} && sleep 0.2", marker.display());
        let config = SoundConfig {
            player: vec!["sh".into(), "-c".into(), script, "{wav}".into()],
            ..SoundConfig::default()
        };
        let mut app = App::new();
        app.add_plugins((MinimalPlugins, EhcCorePlugin::simulated(30.0, 1)))
            .add_plugins(SoundPlayerPlugin { config, dir: dir.clone() });
        app.update();
        assert!(is_pcm_wav(&dir.join("bee.wav")));
        let step = |app: &mut App, on: bool, wall_s: f64| {
            let t = std::time::Instant::now();
            while t.elapsed().as_secs_f64() < wall_s {
                app.world_mut().write_message(SoundCommand { on });
                app.world_mut().run_schedule(FixedUpdate);
                std::thread::sleep(std::time::Duration::from_millis(10));
            }
        };
        step(&mut app, true, 0.7);
        let starts = app.world().resource::<SoundStatus>().player_starts;
        assert!(starts >= 2, "a 0.2 s clip over 0.7 s is started again: {starts}");
        step(&mut app, false, 0.3);
        let after_off = std::fs::read_to_string(&marker).unwrap().lines().count();
        step(&mut app, false, 0.3);
        assert_eq!(
            std::fs::read_to_string(&marker).unwrap().lines().count(),
            after_off,
            "nothing plays while off"
        );
        let status = app.world().resource::<SoundStatus>().clone();
        assert_eq!((status.on, status.switched_on, status.player_errors), (false, 1, 0));
        assert!(app.world().resource::<SoundPlayer>().child.is_none());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_player_that_cannot_start_is_counted_and_the_loop_goes_on() {
        let config = SoundConfig { player: vec!["/nonexistent/aplay".into()], ..SoundConfig::default() };
        let mut app = App::new();
        app.add_plugins((MinimalPlugins, EhcCorePlugin::simulated(30.0, 1)))
            .add_plugins(SoundPlayerPlugin { config, dir: std::env::temp_dir() });
        app.update();
        for _ in 0..3 {
            app.world_mut().write_message(SoundCommand { on: true });
            app.world_mut().run_schedule(FixedUpdate);
        }
        let s = app.world().resource::<SoundStatus>();
        assert_eq!((s.switched_on, s.player_starts), (1, 0));
        assert!(s.player_errors >= 1);
    }
}
