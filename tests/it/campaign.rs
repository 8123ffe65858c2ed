//! `ehc campaign`: the randomization, and a CI-sized campaign of the default scenario (the
//! detector as measured on real elephants) that must expel at least 95% of its intrusions within
//! the safety bounds.
use crate::common;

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

/// The median distance from the ideal stand-off point the CI campaign must stay within, metres
/// (these 20 runs: 6.8 m; all 20 expelled, median 235 s).
const STANDOFF_ERROR_BOUND_M: f32 = 8.0;

#[test]
fn a_ci_sized_campaign_expels_95_percent_safely() {
    let cfg = load_scenario(None).unwrap();
    let dir = common::temp_dir("campaign");
    let options =
        CampaignOptions { runs: 20, seed: 100, jobs: 2, out_dir: dir.clone(), ..Default::default() };
    let out = run_campaign(&cfg, &options).unwrap();
    let s = &out.summary;
    let per_run = out.per_run().unwrap();
    assert_eq!((s.runs, s.errors), (20, 0), "{s:#?}");
    assert!(s.success_rate >= 0.95, "{} of 20 expelled: {:#?}", s.expelled, per_run);
    assert!(s.min_distance_m.unwrap() >= 10.0, "{s:#?}");
    assert_eq!(s.crashes, 0);
    assert_eq!(s.below_reserve, 0, "battery under the reserve: {s:#?}");
    assert!(s.success_rate_95[0] <= s.success_rate && s.success_rate <= s.success_rate_95[1]);
    assert!(s.median_time_to_expel_s.unwrap() <= s.p90_time_to_expel_s.unwrap());
    assert!(s.median_time_to_expel_s.unwrap() <= 300.0, "{s:#?}");
    // Under the detector as measured on real elephants the camera sees little of the family and
    // the drone herds mostly on the matriarch's collar: metres from the ideal stand-off point,
    // not the sub-metre of a clear camera. A regression bound at what is reached.
    let error = s.median_standoff_error_m.unwrap();
    assert!(error <= STANDOFF_ERROR_BOUND_M, "median stand-off error {error} m: {:#?}", per_run);
    assert!(s.complete && !out.interrupted);
    for f in [
        "summary.json",
        "runs.jsonl",
        "campaign.json",
        "time_to_expel.png",
        "min_distance.png",
        "trajectory_match.png",
        "map.png",
    ] {
        let bytes = std::fs::read(dir.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        assert!(bytes.len() > 100, "{f}");
    }
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(json["runs"], 20);
    assert_eq!(json["per_run"].as_array().unwrap().len(), 20);
}
