//! `ehc campaign`: the randomization, and a CI-sized campaign of the default scenario that must
//! expel at least 95% of its intrusions within the safety bounds.
mod common;

use ehc::campaign::{CampaignOptions, randomized, run_campaign};
use ehc::config::load_scenario;

#[test]
fn runs_are_drawn_from_the_campaign_ranges_and_repeat_for_a_seed() {
    let cfg = load_scenario(None).unwrap();
    let c = &cfg.campaign;
    let mut sizes = std::collections::BTreeSet::new();
    let mut dead = 0;
    for i in 0..200 {
        let (run, draw) = randomized(&cfg, 7, i);
        assert_eq!(run.core.seed, 7 + i);
        assert_eq!(run.sim.herds.len(), 1);
        let h = &run.sim.herds[0];
        assert!((c.herd_size[0]..=c.herd_size[1]).contains(&h.size));
        sizes.insert(h.size);
        let d = Vec2::from_array(h.center_m).distance(cfg.world.protected_area.centroid());
        assert!(d >= c.entry_distance_m[0] - 0.01 && d <= c.entry_distance_m[1] + 0.01, "{d}");
        let wind = Vec2::new(run.sim.wind.steady_m_s[0], run.sim.wind.steady_m_s[1]).length();
        assert!(wind <= c.wind_speed_m_s[1] + 1e-3);
        assert!((c.radio_base_loss[0]..=c.radio_base_loss[1]).contains(&run.sim.radio.base_loss));
        assert_eq!(run.sim.tags.matriarch_collars_dead, draw.matriarch_collar_dead);
        if draw.matriarch_collar_dead {
            dead += 1;
            assert!(h.size >= 2 && run.sim.tags.collared == ehc_sim::tag_device::Collared::All);
        }
        assert_eq!(randomized(&cfg, 7, i).1, draw, "the same seed draws the same run");
    }
    assert_eq!(sizes.len(), 12, "every herd size 1-12 is drawn: {sizes:?}");
    // The share of dead matriarch collars, less the lone elephants (1 in 12) that keep theirs.
    let expected = 200.0 * c.collar_loss_share * 11.0 / 12.0;
    assert!(
        (f64::from(dead) - f64::from(expected)).abs() < 15.0,
        "{dead} dead collars of 200, expected ~{expected}"
    );
}

use bevy::math::Vec2;

#[test]
fn a_ci_sized_campaign_expels_95_percent_safely() {
    let cfg = load_scenario(None).unwrap();
    let dir = common::temp_dir("campaign");
    let options =
        CampaignOptions { runs: 20, seed: 100, jobs: 2, out_dir: Some(dir.clone()), progress: false };
    let out = run_campaign(&cfg, &options).unwrap();
    let s = &out.summary;
    assert_eq!((s.runs, s.errors), (20, 0), "{s:#?}");
    assert!(s.success_rate >= 0.95, "{} of 20 expelled: {:#?}", s.expelled, s.per_run);
    assert!(s.min_distance_m.unwrap() >= 10.0, "{s:#?}");
    assert_eq!(s.crashes, 0);
    assert_eq!(s.below_reserve, 0, "battery under the reserve: {s:#?}");
    assert!(s.success_rate_95[0] <= s.success_rate && s.success_rate <= s.success_rate_95[1]);
    assert!(s.median_time_to_expel_s.unwrap() <= s.p90_time_to_expel_s.unwrap());
    // The share of herding time within 1 m of the ideal stand-off point (issue 7's goal is 95%
    // on 500 runs; these 20 gave 96% median, 94% before the square-root approach and the herd's
    // acceleration lead, 79% before the herd's members out of view were remembered): a
    // regression bound.
    let matched = s.median_trajectory_match.unwrap();
    assert!(matched >= 0.93, "median trajectory match {matched}: {:#?}", s.per_run);
    for f in ["summary.json", "time_to_expel.png", "min_distance.png", "trajectory_match.png", "map.png"] {
        let bytes = std::fs::read(dir.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        assert!(bytes.len() > 100, "{f}");
    }
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(json["runs"], 20);
    assert_eq!(json["per_run"].as_array().unwrap().len(), 20);
}

/// The hand-fitted stand-in for a detector fitted to real aerial photographs (about a fifth of
/// the elephants found at the herding geometry, scored 0.58-0.79): the camera rarely confirms a
/// track, and the mission herds mostly on the collar.
const HONEST_DETECTOR: &str = "[detector.simulated]\np_max = 0.70\nsize_50_px = 95.0\nsize_width_px = 15.0\nscore_max = 0.75\nscore_noise_std = 0.08\nbox_jitter_std = 0.08\n";

#[test]
fn a_ci_sized_campaign_under_an_honest_detector_expels_safely_on_the_collar() {
    let base =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/configs/scenarios/default.toml")).unwrap();
    let cfg = common::config_from("campaign-honest", &format!("{base}\n{HONEST_DETECTOR}"));
    let options = CampaignOptions { runs: 20, seed: 300, jobs: 2, out_dir: None, progress: false };
    let s = run_campaign(&cfg, &options).unwrap().summary;
    assert_eq!((s.runs, s.errors), (20, 0), "{s:#?}");
    // Regression bounds at what the collar-led herding reaches (20 of 20 on these seeds; 99 of
    // 100 on seeds 1-100, the one a family that stopped reacting to the sound).
    assert!(s.success_rate >= 0.95, "{} of 20 expelled: {:#?}", s.expelled, s.per_run);
    assert!(s.median_time_to_expel_s.unwrap() <= 300.0, "{s:#?}");
    assert!(s.min_distance_m.unwrap() >= 10.0, "{s:#?}");
    assert_eq!((s.crashes, s.below_reserve), (0, 0), "{s:#?}");
    // On the collar alone the drone holds the stand-off from the matriarch's fix less the offset
    // it learnt: metres from the ideal point, not the camera's sub-metre (a median of 6.4 m on
    // seeds 1-100).
    let error = s.median_standoff_error_m.unwrap();
    assert!(error <= 8.0, "median stand-off error {error} m: {:#?}", s.per_run);
}
