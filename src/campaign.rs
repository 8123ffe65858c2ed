//! `ehc campaign`: many randomized intrusions of one scenario, run in parallel, summarised.
//!
//! Each run `i` takes the scenario with seed `S + i` and draws, from that seed's `campaign`
//! stream, the ranges of `[campaign]`: the herd's size, the bearing it comes from and its
//! distance from the protected area's centre (it walks in, raiding), the time of day, the wind
//! (speed, direction, gusts) and the radio's loss. Everything else is the scenario's. A run
//! depends on nothing but the base configuration, `S` and `i`, so any split of the indices
//! over processes or machines ([`shard`]) gives the same per-run records, and [`merge`] joins
//! them into the summary one process would have written.
//!
//! * [`records`] — the campaign folder: `campaign.json`, `runs.jsonl` (one line per finished
//!   run, appended as it finishes), `tracks.jsonl` (the map's tracks).
//! * [`runner`] — [`run_campaign`]: threads, `--resume`, a clean stop on SIGINT/SIGTERM.
//! * [`summary`] — `summary.json` and the plots, from one streaming pass over `runs.jsonl`.
//! * [`shard`] — `--shard K/N` and `--shard auto` (Slurm arrays, Kubernetes Indexed Jobs).
//! * [`merge`] — `ehc campaign merge`: shards of one campaign checked and joined.
//! * [`bench`] — synthetic shards for `ehc bench campaign-merge`.
use bevy::math::Vec2;
use ehc_core::SeededRng;
use ehc_core::config::{Validate, Validator};
use ehc_sim::config::{HerdDrive, HerdSpawn};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::config::EhcConfig;

pub mod bench;
pub mod merge;
pub mod records;
pub mod runner;
pub mod shard;
pub mod summary;

pub use merge::merge_campaigns;
pub use runner::{CampaignOptions, CampaignOutput, run_campaign};
pub use shard::Shard;
pub use summary::{CampaignSummary, RunSummary, quantile, wilson_95};

/// `[campaign]`: the ranges runs are drawn from (inclusive).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CampaignConfig {
    /// Elephants in the herd.
    pub herd_size: [u32; 2],
    /// Bearing of the herd's start from the area's centre, degrees clockwise from north.
    pub entry_bearing_deg: [f32; 2],
    /// Distance of the herd's start from the area's centre, metres.
    pub entry_distance_m: [f32; 2],
    /// Initial scatter of the herd, metres.
    pub spread_m: [f32; 2],
    /// Start of the run after the scenario's `sim.start_unix_s`, hours (time of day).
    pub start_offset_h: [f32; 2],
    /// Steady wind speed, m/s (its direction is uniform).
    pub wind_speed_m_s: [f32; 2],
    /// Gust standard deviation, m/s.
    pub gust_std_m_s: [f32; 2],
    /// Packet loss of the collars' link at short range (`sim.radio.base_loss`).
    pub radio_base_loss: [f32; 2],
    /// Share of runs whose matriarch's collar is dead from the start: the family then wears a
    /// collar on every other member (`sim.tags.collared = "all"`), and the drone is sent to one
    /// of those, wherever it walks in the family. Lone elephants (herd size 1) keep theirs.
    #[serde(default)]
    pub collar_loss_share: f32,
}

impl Validate for CampaignConfig {
    fn validate(&self, v: &mut Validator) {
        let mut range = |name: &str, r: [f64; 2], lo: f64, hi: f64| {
            v.range(&format!("{name}[0]"), r[0], lo, hi);
            v.range(&format!("{name}[1]"), r[1], lo, hi);
            if r[0] > r[1] {
                v.fail(name, format!("[{}, {}] is empty", r[0], r[1]));
            }
        };
        let f = |r: [f32; 2]| [f64::from(r[0]), f64::from(r[1])];
        range("herd_size", [f64::from(self.herd_size[0]), f64::from(self.herd_size[1])], 1.0, 12.0);
        range("entry_bearing_deg", f(self.entry_bearing_deg), -360.0, 720.0);
        range("entry_distance_m", f(self.entry_distance_m), 0.0, 10_000.0);
        range("spread_m", f(self.spread_m), 0.0, 200.0);
        range("start_offset_h", f(self.start_offset_h), -48.0, 48.0);
        range("wind_speed_m_s", f(self.wind_speed_m_s), 0.0, 20.0);
        range("gust_std_m_s", f(self.gust_std_m_s), 0.0, 10.0);
        range("radio_base_loss", f(self.radio_base_loss), 0.0, 0.9);
        v.range("collar_loss_share", self.collar_loss_share.into(), 0.0, 1.0);
    }
}

/// What was drawn for one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunDraw {
    /// The run's seed.
    pub seed: u64,
    /// Herd size.
    pub herd_size: u32,
    /// Entry bearing, degrees.
    pub entry_bearing_deg: f32,
    /// Start distance from the centre, metres.
    pub entry_distance_m: f32,
    /// Hours after the scenario's start time.
    pub start_offset_h: f32,
    /// Steady wind, m/s (east, north).
    pub wind_m_s: [f32; 2],
    /// Gusts, m/s.
    pub gust_std_m_s: f32,
    /// Radio base loss.
    pub radio_base_loss: f32,
    /// The matriarch's collar is dead from the start.
    pub matriarch_collar_dead: bool,
}

fn draw(rng: &mut impl Rng, r: [f32; 2]) -> f32 {
    if r[1] > r[0] { rng.random_range(r[0]..=r[1]) } else { r[0] }
}

/// The configuration of run `index` of a campaign on `base` from `seed`, and what was drawn.
pub fn randomized(base: &EhcConfig, seed: u64, index: u64) -> (EhcConfig, RunDraw) {
    let c = &base.campaign;
    let run_seed = seed.wrapping_add(index);
    let mut rng = SeededRng::new(run_seed).stream("campaign");
    let size = rng.random_range(c.herd_size[0]..=c.herd_size[1]);
    let bearing = draw(&mut rng, c.entry_bearing_deg);
    let distance = draw(&mut rng, c.entry_distance_m);
    let spread = draw(&mut rng, c.spread_m);
    let offset_h = draw(&mut rng, c.start_offset_h);
    let wind_speed = draw(&mut rng, c.wind_speed_m_s);
    let wind_dir = rng.random_range(0.0..std::f32::consts::TAU);
    let gust = draw(&mut rng, c.gust_std_m_s);
    let loss = draw(&mut rng, c.radio_base_loss);
    // A lone elephant whose only collar is dead raises no intrusion at all: nothing to herd.
    let collar_dead = c.collar_loss_share > 0.0 && rng.random::<f32>() < c.collar_loss_share && size >= 2;
    let mut cfg = base.clone();
    cfg.core.seed = run_seed;
    let centre = base.world.protected_area.centroid();
    let b = bearing.to_radians();
    let start = centre + Vec2::new(b.sin(), b.cos()) * distance;
    cfg.sim.herds = vec![HerdSpawn {
        size,
        center_m: start.to_array(),
        heading_deg: (bearing + 180.0).rem_euclid(360.0),
        drive: HerdDrive::Raid,
        spread_m: spread,
    }];
    cfg.sim.start_unix_s = (base.sim.start_unix_s as i64 + (offset_h * 3600.0) as i64).max(0) as u64;
    let wind = Vec2::from_angle(wind_dir) * wind_speed;
    cfg.sim.wind.steady_m_s = [wind.x, wind.y, 0.0];
    cfg.sim.wind.gust_std_m_s = gust;
    cfg.sim.radio.base_loss = loss;
    if collar_dead {
        cfg.sim.tags.collared = ehc_sim::tag_device::Collared::All;
        cfg.sim.tags.matriarch_collars_dead = true;
    }
    let d = RunDraw {
        seed: run_seed,
        herd_size: size,
        entry_bearing_deg: bearing,
        entry_distance_m: distance,
        start_offset_h: offset_h,
        wind_m_s: wind.to_array(),
        gust_std_m_s: gust,
        radio_base_loss: loss,
        matriarch_collar_dead: collar_dead,
    };
    (cfg, d)
}
