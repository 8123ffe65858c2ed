//! The ground base: the farm's station that hears the collars, keeps a geofence over the
//! protected area and calls the drone.
//!
//! It lives in `ehc_mission` because what it does is a decision (is this elephant an intruder,
//! must the drone go?) taken in `Decide`, on authenticated `TagReport`s from `ehc_tag_radio`; the
//! mission consumes its `DispatchRequest`s.
//!
//! **Geofence with hysteresis**: a tag is *inside* once its fix is at least `entry_margin_m`
//! inside the boundary and *outside* again only once it is `exit_margin_m` beyond it, so GPS noise
//! near the fence (σ ≈ HDOP·UERE ≈ 4 m) cannot raise a stream of alternating events.
//! Each change is an `IntrusionEvent`; each entry also a `DispatchRequest`. Every event is
//! appended to the alert log (JSON lines, written and synced per event, so a crash loses none).
//!
//! **Silent collars**: a collar that hears the beacon stays awake and reports (it sleeps only
//! after `sleep_after_silence_s` without the beacon, and says so in each report meanwhile). One
//! whose last report said it heard the beacon, then silent for `collar_silent_after_s`, has lost
//! its radio (or the base its receiver): a `collar_silent` alert (a `MissionEvent` and a line of
//! the alert log), once per silence, and `collar_heard_again` when it reports again.
//! The tag tracks are kept for export as GeoJSON and as a Movebank-style CSV.
use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use bevy::prelude::*;
use ehc_core::config::{Validate, Validator};
use ehc_core::prelude::*;
use serde::Deserialize;

/// `[[ground_base.herds]]`: which tags belong to which herd.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HerdTags {
    /// The herd's name.
    pub name: String,
    /// Its collars.
    pub tags: Vec<u16>,
}

/// `[ground_base]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroundBaseConfig {
    /// A fix this far inside the boundary makes the tag an intruder, metres.
    pub entry_margin_m: f32,
    /// A fix this far outside the boundary ends the intrusion, metres.
    pub exit_margin_m: f32,
    /// Herds, for naming them in events.
    #[serde(default)]
    pub herds: Vec<HerdTags>,
    /// A collar whose last report heard the beacon, silent for this long, raises
    /// `collar_silent`, seconds.
    pub collar_silent_after_s: f32,
}

impl Validate for GroundBaseConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("entry_margin_m", self.entry_margin_m.into(), 0.0, 1000.0);
        v.range("exit_margin_m", self.exit_margin_m.into(), 0.0, 1000.0);
        v.range("collar_silent_after_s", self.collar_silent_after_s.into(), 1.0, 86_400.0);
    }
}

/// One recorded tag fix (for the exports).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TagFixRecord {
    /// Tag.
    pub tag_id: u16,
    /// UTC time of the fix, Unix seconds.
    pub fix_time_unix_s: u32,
    /// Latitude, degrees.
    pub lat_deg: f64,
    /// Longitude, degrees.
    pub lon_deg: f64,
    /// HDOP.
    pub hdop: f32,
    /// Satellites.
    pub satellites: u8,
}

#[derive(Debug, Clone, Default)]
struct TagState {
    inside: bool,
    last: Option<(f64, Vec3)>,
    velocity_m_s: Vec3,
    /// When it was last heard (any report), seconds.
    heard_s: f64,
    /// Its last report said it heard the beacon.
    hears_beacon: bool,
    /// `collar_silent` was raised for the current silence.
    silent: bool,
}

/// The ground base's state.
#[derive(Resource, Debug, Default)]
pub struct GroundBase {
    tags: BTreeMap<u16, TagState>,
    /// Every fix heard, in order.
    pub track: Vec<TagFixRecord>,
    /// Events raised so far.
    pub events: Vec<IntrusionEvent>,
    alert_log: Option<(PathBuf, File)>,
    /// The first error writing the alert log (the base keeps working; the log is reported).
    pub alert_log_error: Option<String>,
}

impl GroundBase {
    /// Append every future event to the JSON-lines file `path` (created or appended to).
    pub fn open_alert_log(&mut self, path: &Path) -> std::io::Result<()> {
        let file = OpenOptions::new().create(true).append(true).open(path)?;
        self.alert_log = Some((path.to_path_buf(), file));
        Ok(())
    }

    /// Whether `tag_id` is currently inside.
    pub fn is_inside(&self, tag_id: u16) -> bool {
        self.tags.get(&tag_id).is_some_and(|t| t.inside)
    }

    fn log(&mut self, event: &IntrusionEvent) {
        self.log_line(serde_json::json!({
            "time_s": event.stamp_s,
            "event": match event.kind { IntrusionKind::Entered => "entered", IntrusionKind::Left => "left" },
            "tag_id": event.tag_id,
            "herd": event.herd,
            "east_m": event.position_m.x,
            "north_m": event.position_m.y,
        }));
    }

    fn log_line(&mut self, line: serde_json::Value) {
        let Some((path, file)) = self.alert_log.as_mut() else { return };
        let result = writeln!(file, "{line}").and_then(|_| file.sync_data());
        if let Err(e) = result {
            let message = format!("cannot append to alert log {}: {e}", path.display());
            log::error!("{message}");
            self.alert_log_error.get_or_insert(message);
        }
    }
}

/// Public sets of the ground base.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct GroundBaseSystems;

/// The ground base's geofence (in `Decide`).
pub struct GroundBasePlugin(pub GroundBaseConfig);

/// The configuration as a resource.
#[derive(Resource, Debug, Clone)]
pub struct GroundBaseConfigRes(pub GroundBaseConfig);

impl Plugin for GroundBasePlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(GroundBaseConfigRes(self.0.clone()))
            .init_resource::<GroundBase>()
            .configure_sets(FixedUpdate, GroundBaseSystems.in_set(EhcPhase::Decide))
            .add_systems(FixedUpdate, watch_geofence.in_set(GroundBaseSystems));
    }
}

#[allow(clippy::too_many_arguments)]
fn watch_geofence(
    mut reports: MessageReader<TagReport>,
    config: Res<GroundBaseConfigRes>,
    world: Res<ehc_core::world::WorldConfig>,
    mut base: ResMut<GroundBase>,
    mut intrusions: MessageWriter<IntrusionEvent>,
    mut dispatch: MessageWriter<DispatchRequest>,
    step: Res<ControlStep>,
    mut alerts: MessageWriter<MissionEvent>,
) {
    let c = &config.0;
    let now = step.elapsed_s();
    let reports: Vec<TagReport> = reports.read().cloned().collect();
    for r in &reports {
        let herd = c.herds.iter().find(|h| h.tags.contains(&r.tag_id)).map(|h| h.name.clone());
        let state = base.tags.entry(r.tag_id).or_default();
        state.heard_s = now;
        state.hears_beacon = r.hears_beacon;
        if std::mem::take(&mut state.silent) {
            let reason = format!("ground base: tag {} ({herd:?}) is heard again", r.tag_id);
            alerts.write(MissionEvent { stamp_s: now, kind: "collar_heard_again".into(), reason });
            base.log_line(serde_json::json!({ "time_s": now, "event": "collar_heard_again", "tag_id": r.tag_id, "herd": herd }));
        }
    }
    let mut silent = Vec::new();
    for (id, t) in base.tags.iter_mut() {
        let quiet_s = now - t.heard_s;
        if !t.silent && t.hears_beacon && quiet_s > f64::from(c.collar_silent_after_s) {
            t.silent = true;
            silent.push((*id, quiet_s));
        }
    }
    for (id, quiet_s) in silent {
        let herd = c.herds.iter().find(|h| h.tags.contains(&id)).map(|h| h.name.clone());
        let reason = format!(
            "ground base: tag {id} ({herd:?}) silent for {quiet_s:.0} s after hearing the beacon: its radio or the base's receiver has failed"
        );
        log::warn!("{reason}");
        alerts.write(MissionEvent { stamp_s: now, kind: "collar_silent".into(), reason });
        base.log_line(serde_json::json!({ "time_s": now, "event": "collar_silent", "tag_id": id, "herd": herd, "silent_s": quiet_s }));
    }
    for r in &reports {
        if r.fix.quality == FixQuality::NoFix {
            continue;
        }
        let p = r.fix.enu_m;
        base.track.push(TagFixRecord {
            tag_id: r.tag_id,
            fix_time_unix_s: r.fix_time_unix_s,
            lat_deg: r.fix.lat_deg,
            lon_deg: r.fix.lon_deg,
            hdop: r.fix.hdop,
            satellites: r.fix.satellites,
        });
        let state = base.tags.entry(r.tag_id).or_default();
        if let Some((t0, p0)) = state.last
            && r.stamp_s > t0
        {
            state.velocity_m_s = (p - p0) / (r.stamp_s - t0) as f32;
        }
        state.last = Some((r.stamp_s, p));
        let d = world.protected_area.signed_distance(p.truncate());
        let kind = match state.inside {
            false if d <= -c.entry_margin_m => IntrusionKind::Entered,
            true if d >= c.exit_margin_m => IntrusionKind::Left,
            _ => continue,
        };
        state.inside = kind == IntrusionKind::Entered;
        let velocity_m_s = state.velocity_m_s;
        let herd = c.herds.iter().find(|h| h.tags.contains(&r.tag_id)).map(|h| h.name.clone());
        let event = IntrusionEvent { kind, stamp_s: r.stamp_s, tag_id: r.tag_id, herd, position_m: p };
        log::info!("ground base: tag {} {:?} at ({:.0}, {:.0}) m", r.tag_id, kind, p.x, p.y);
        base.log(&event);
        base.events.push(event.clone());
        if kind == IntrusionKind::Entered {
            dispatch.write(DispatchRequest {
                stamp_s: r.stamp_s,
                tag_id: r.tag_id,
                position_m: p,
                velocity_m_s,
            });
        }
        intrusions.write(event);
    }
}

/// Write `track` as GeoJSON: one LineString feature per tag (RFC 7946 order: longitude, latitude).
pub fn write_geojson(path: &Path, track: &[TagFixRecord]) -> std::io::Result<()> {
    let mut by_tag: BTreeMap<u16, Vec<&TagFixRecord>> = BTreeMap::new();
    for r in track {
        by_tag.entry(r.tag_id).or_default().push(r);
    }
    let features: Vec<serde_json::Value> = by_tag
        .iter()
        .map(|(tag, fixes)| {
            serde_json::json!({
                "type": "Feature",
                "properties": {
                    "tag_id": tag,
                    "fixes": fixes.len(),
                    "start": utc_timestamp(fixes[0].fix_time_unix_s),
                    "end": utc_timestamp(fixes[fixes.len() - 1].fix_time_unix_s),
                },
                "geometry": {
                    "type": "LineString",
                    "coordinates": fixes.iter().map(|f| [f.lon_deg, f.lat_deg]).collect::<Vec<_>>(),
                },
            })
        })
        .collect();
    let doc = serde_json::json!({ "type": "FeatureCollection", "features": features });
    std::fs::write(path, serde_json::to_string(&doc)? + "\n")
}

/// Header of the Movebank-style CSV.
pub const MOVEBANK_HEADER: &str =
    "timestamp,location_lat,location_long,individual_local_identifier,gps_hdop,gps_satellite_count";

/// Write `track` as a Movebank-style CSV (timestamps `YYYY-MM-DD HH:MM:SS.sss`, UTC).
pub fn write_movebank_csv(path: &Path, track: &[TagFixRecord]) -> std::io::Result<()> {
    let mut out = String::with_capacity(track.len() * 80 + 100);
    out.push_str(MOVEBANK_HEADER);
    out.push('\n');
    for r in track {
        out.push_str(&format!(
            "{}.000,{:.7},{:.7},tag-{},{:.2},{}\n",
            utc_timestamp(r.fix_time_unix_s),
            r.lat_deg,
            r.lon_deg,
            r.tag_id,
            r.hdop,
            r.satellites
        ));
    }
    std::fs::write(path, out)
}

/// `YYYY-MM-DD HH:MM:SS` for Unix seconds (proleptic Gregorian, UTC).
pub fn utc_timestamp(unix_s: u32) -> String {
    let days = i64::from(unix_s / 86_400);
    let secs = unix_s % 86_400;
    let (y, m, d) = civil_from_days(days);
    format!("{y:04}-{m:02}-{d:02} {:02}:{:02}:{:02}", secs / 3600, secs % 3600 / 60, secs % 60)
}

/// Date from days since 1970-01-01 (the era-based method of H. Hinnant's "chrono-compatible
/// low-level date algorithms").
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ehc_core::world::{GeoOrigin, ProtectedArea, WorldConfig};

    #[test]
    fn timestamps() {
        assert_eq!(utc_timestamp(0), "1970-01-01 00:00:00");
        assert_eq!(utc_timestamp(951_782_400), "2000-02-29 00:00:00");
        assert_eq!(utc_timestamp(1_765_000_000), "2025-12-06 05:46:40");
    }

    fn report(tag: u16, t: f64, east: f32) -> TagReport {
        TagReport {
            tag_id: tag,
            sequence: t as u32,
            stamp_s: t,
            fix_time_unix_s: 1_765_000_000 + t as u32,
            fix: GpsFix {
                source: GpsSource::Tag(tag),
                stamp_s: t,
                lat_deg: 7.9,
                lon_deg: 80.7 + f64::from(east) * 1e-5,
                alt_m: 100.0,
                enu_m: Vec3::new(east, 0.0, 0.0),
                hdop: 1.2,
                satellites: 8,
                quality: FixQuality::Gps,
            },
            battery_mv: 4000,
            hears_beacon: true,
        }
    }

    /// A farm of radius 500 m around the base, home at its centre.
    fn farm_500m() -> WorldConfig {
        WorldConfig {
            base: GeoOrigin { lat_deg: 7.9, lon_deg: 80.7, alt_m: 100.0 },
            home_m: [0.0, 0.0],
            protected_area: ProtectedArea::Circle { center_m: [0.0, 0.0], radius_m: 500.0 },
        }
    }

    /// A collar that heard the beacon and falls silent raises one `collar_silent`, and one
    /// `collar_heard_again` when it comes back; one that stopped hearing the beacon (walking
    /// out of range, about to sleep) raises nothing.
    #[test]
    fn a_collar_silent_after_hearing_the_beacon_raises_an_alert() {
        let mut app = App::new();
        app.add_plugins((MinimalPlugins, EhcCorePlugin::simulated(30.0, 1)))
            .insert_resource(farm_500m())
            .add_plugins(GroundBasePlugin(GroundBaseConfig {
                entry_margin_m: 0.0,
                exit_margin_m: 20.0,
                herds: vec![],
                collar_silent_after_s: 2.0,
            }));
        #[derive(Resource, Default)]
        struct Kinds(Vec<String>);
        app.init_resource::<Kinds>();
        app.add_systems(
            FixedUpdate,
            (|mut e: MessageReader<MissionEvent>, mut k: ResMut<Kinds>| {
                k.0.extend(e.read().map(|e| e.kind.clone()))
            })
            .in_set(EhcPhase::Control),
        );
        app.update();
        let steps = |app: &mut App, n: usize| (0..n).for_each(|_| app.update());
        // Tag 3 hears the beacon, then goes quiet for 3 s (90 steps): one alert.
        app.world_mut().write_message(report(3, 0.0, 600.0));
        // Tag 4 had stopped hearing it: its silence is the collar going to sleep.
        app.world_mut().write_message(TagReport { hears_beacon: false, ..report(4, 0.0, 700.0) });
        steps(&mut app, 90);
        assert_eq!(app.world().resource::<Kinds>().0, ["collar_silent"]);
        steps(&mut app, 90);
        assert_eq!(app.world().resource::<Kinds>().0.len(), 1, "once per silence");
        app.world_mut().write_message(report(3, 6.0, 590.0));
        steps(&mut app, 2);
        assert_eq!(app.world().resource::<Kinds>().0, ["collar_silent", "collar_heard_again"]);
    }

    #[test]
    fn hysteresis_gives_one_event_per_crossing_and_logs_it() {
        let dir = std::env::temp_dir().join(format!("ehc-ground-base-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let log_path = dir.join("alerts.jsonl");
        let _ = std::fs::remove_file(&log_path);
        let mut app = App::new();
        app.add_plugins((MinimalPlugins, EhcCorePlugin::simulated(30.0, 1)))
            .insert_resource(farm_500m())
            .add_plugins(GroundBasePlugin(GroundBaseConfig {
                entry_margin_m: 0.0,
                exit_margin_m: 20.0,
                herds: vec![HerdTags { name: "A".into(), tags: vec![3] }],
                collar_silent_after_s: 30.0,
            }));
        app.world_mut().resource_mut::<GroundBase>().open_alert_log(&log_path).unwrap();
        // Noisy walk in across the fence, dithering around it, then out past the exit margin.
        let path = [
            520.0, 505.0, 498.0, 503.0, 497.0, 502.0, 490.0, 400.0, 490.0, 510.0, 515.0, 519.0, 521.0, 530.0,
            499.0,
        ];
        #[derive(Resource, Default)]
        struct Seen(Vec<IntrusionKind>, usize);
        app.init_resource::<Seen>();
        app.add_systems(
            FixedUpdate,
            (|mut i: MessageReader<IntrusionEvent>,
              mut d: MessageReader<DispatchRequest>,
              mut s: ResMut<Seen>| {
                s.0.extend(i.read().map(|e| e.kind));
                s.1 += d.read().count();
            })
            .in_set(EhcPhase::Control),
        );
        app.update();
        for (i, east) in path.iter().enumerate() {
            app.world_mut().write_message(report(3, i as f64, *east));
            app.update();
        }
        let seen = app.world().resource::<Seen>();
        assert_eq!(seen.0, vec![IntrusionKind::Entered, IntrusionKind::Left, IntrusionKind::Entered]);
        assert_eq!(seen.1, 2, "a dispatch per entry");
        let base = app.world().resource::<GroundBase>();
        assert_eq!(base.events[0].herd.as_deref(), Some("A"));
        assert!(base.events[0].position_m.x == 498.0);
        let log = std::fs::read_to_string(&log_path).unwrap();
        let lines: Vec<serde_json::Value> = log.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        assert_eq!(lines.len(), 3);
        assert_eq!(lines[1]["event"], "left");
        assert_eq!(lines[1]["east_m"], 521.0);

        let csv = dir.join("tags.csv");
        write_movebank_csv(&csv, &base.track).unwrap();
        let text = std::fs::read_to_string(&csv).unwrap();
        assert_eq!(text.lines().next(), Some(MOVEBANK_HEADER));
        assert_eq!(text.lines().count(), 1 + path.len());
        assert!(
            text.lines()
                .nth(1)
                .unwrap()
                .starts_with("2025-12-06 05:46:40.000,7.9000000,80.7052000,tag-3,1.20,8")
        );
        let geo = dir.join("tags.geojson");
        write_geojson(&geo, &base.track).unwrap();
        let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&geo).unwrap()).unwrap();
        assert_eq!(doc["features"][0]["geometry"]["coordinates"].as_array().unwrap().len(), path.len());
        assert_eq!(doc["features"][0]["geometry"]["coordinates"][0][1], 7.9);
    }
}
