//! Zoom tiles: square crops of the frame centred where an object is expected, sized so that it
//! spans enough network pixels to be found.
//!
//! The search tiles ([`crate::tiles`]) shrink a 512×412 region to 300×300: an elephant 100–150
//! frame pixels tall at the herding geometry is 60–90 network pixels there, where the network
//! finds few. A zoom tile is placed on each *target* — a confirmed track's box, or a
//! [`FocusHint`] (e.g. the collar's fix projected into the image) grown by twice its uncertainty
//! — with side
//!
//! ```text
//! L = clamp(max(√(w·h) · 300 / target_size_px,  max(w, h) / fill),  min_side_px,  min(max_side_px, W, H))
//! ```
//!
//! so the target spans `target_size_px` network pixels unless it would then not fit whole
//! (`fill` of the side at most), never upsampling beyond `300 / min_side_px` and never smaller
//! than the search tiles' scale. The tile is centred on the target and shifted inside the frame.
//! Targets are grouped greedily (by key order): a target joins a group when the square around
//! the group's union box is no larger than any member's *largest acceptable side*
//! `√(w·h) · 300 / min_size_px`, so every member of a shared tile still spans at least
//! `min_size_px`. At most `max_tiles` groups are kept, confirmed tracks first.
//!
//! A zoom tile's detections that touch one of its edges inside the frame are dropped: the tile
//! exists to see its targets whole, and what it cuts is seen by the search tiles.
//!
//! Which tiles run is still the scheduler's choice ([`crate::scheduler`]): a zoom tile's priority
//! is `zoom.attention_weight` plus its age — runs since any of its targets was last zoomed on.
use std::collections::HashMap;

use ehc_core::messages::{FocusHint, PixelBox};
use ehc_core::{Validate, Validator};
use serde::{Deserialize, Serialize};

use crate::model::INPUT_SIDE;
use crate::tiles::TileRect;

/// `[detector.zoom]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ZoomConfig {
    /// Place zoom tiles at all.
    pub enabled: bool,
    /// Network pixels (`√area`) a target should span in its zoom tile.
    pub target_size_px: f32,
    /// No target of a shared zoom tile spans fewer network pixels than this.
    pub min_size_px: f32,
    /// Largest share of the tile's side the target's longer side may take.
    pub fill: f32,
    /// Smallest zoom tile side, frame pixels (limits upsampling to `300 / min_side_px`).
    pub min_side_px: u32,
    /// Largest zoom tile side, frame pixels.
    pub max_side_px: u32,
    /// Zoom tiles kept per run at most.
    pub max_tiles: usize,
    /// Runs of waiting a zoom tile's target is worth (the search tiles' attention weight's peer).
    pub attention_weight: f32,
    /// Hints older than this (seconds, by frame stamp) are dropped.
    pub hint_max_age_s: f32,
    /// Size assumed for a hint that gives none, frame pixels.
    pub hint_default_size_px: f32,
    /// Zoom on tentative (unconfirmed) tracks too.
    pub unconfirmed_tracks: bool,
}

impl Default for ZoomConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            target_size_px: 150.0,
            min_size_px: 100.0,
            fill: 0.8,
            min_side_px: 160,
            max_side_px: 412,
            max_tiles: 6,
            attention_weight: 12.0,
            hint_max_age_s: 2.0,
            hint_default_size_px: 120.0,
            unconfirmed_tracks: true,
        }
    }
}

impl Validate for ZoomConfig {
    fn validate(&self, v: &mut Validator) {
        v.range("target_size_px", self.target_size_px.into(), 8.0, INPUT_SIDE as f64);
        v.range("min_size_px", self.min_size_px.into(), 1.0, self.target_size_px.into());
        v.range("fill", self.fill.into(), 0.1, 1.0);
        v.range("min_side_px", self.min_side_px.into(), 16.0, 100_000.0);
        v.range("max_side_px", self.max_side_px.into(), self.min_side_px.into(), 100_000.0);
        v.range("max_tiles", self.max_tiles as f64, 0.0, 64.0);
        v.range("attention_weight", self.attention_weight.into(), 0.0, 1000.0);
        v.above("hint_max_age_s", self.hint_max_age_s.into(), 0.0);
        v.above("hint_default_size_px", self.hint_default_size_px.into(), 0.0);
    }
}

/// What a zoom target is, for its age.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ZoomKey {
    /// A track, by id.
    Track(u64),
    /// A focus hint, by its source id.
    Hint(u64),
}

/// A tracked box as the detector's attention sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackedBox {
    /// The track's id.
    pub id: u64,
    /// Its newest box, frame pixels.
    pub bbox: PixelBox,
    /// Whether the association has confirmed it.
    pub confirmed: bool,
}

/// One place to zoom on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ZoomTarget {
    /// Who it is.
    pub key: ZoomKey,
    /// Where it is expected, frame pixels.
    pub bbox: PixelBox,
}

/// A zoom tile and the targets it was placed for.
#[derive(Debug, Clone, PartialEq)]
pub struct ZoomTile {
    /// The crop, frame pixels (square unless the frame is smaller).
    pub rect: TileRect,
    /// Its targets.
    pub keys: Vec<ZoomKey>,
}

impl ZoomConfig {
    /// The side a lone target of `bbox` asks for (see the module docs), before the frame limit.
    pub fn side_for(&self, bbox: &PixelBox) -> f32 {
        let size = (bbox.width() * bbox.height()).sqrt();
        let for_size = size * INPUT_SIDE as f32 / self.target_size_px;
        let to_fit = bbox.width().max(bbox.height()) / self.fill;
        for_size.max(to_fit).clamp(self.min_side_px as f32, self.max_side_px as f32)
    }

    /// The largest side at which `bbox` still spans `min_size_px`.
    fn largest_side_for(&self, bbox: &PixelBox) -> f32 {
        let size = (bbox.width() * bbox.height()).sqrt();
        (size * INPUT_SIDE as f32 / self.min_size_px).min(self.max_side_px as f32)
    }

    /// The targets of this run: confirmed tracks (and unconfirmed ones if configured), then the
    /// hints of `hints_stamp_s` not older than `hint_max_age_s` at `frame_stamp_s`.
    pub fn targets(
        &self,
        tracked: &[TrackedBox],
        hints: &[FocusHint],
        hints_stamp_s: f64,
        frame_stamp_s: f64,
    ) -> Vec<ZoomTarget> {
        if !self.enabled {
            return Vec::new();
        }
        let mut targets: Vec<ZoomTarget> = tracked
            .iter()
            .filter(|t| {
                (t.confirmed || self.unconfirmed_tracks) && finite_box(&t.bbox) && t.bbox.area() > 0.0
            })
            .map(|t| ZoomTarget { key: ZoomKey::Track(t.id), bbox: t.bbox })
            .collect();
        if frame_stamp_s - hints_stamp_s <= self.hint_max_age_s as f64 {
            for h in hints {
                if !(h.center_px.x.is_finite() && h.center_px.y.is_finite()) {
                    continue;
                }
                let size = if h.expected_size_px > 0.0 && h.expected_size_px.is_finite() {
                    h.expected_size_px
                } else {
                    self.hint_default_size_px
                };
                let sigma = if h.uncertainty_px.is_finite() { h.uncertainty_px.max(0.0) } else { 0.0 };
                let half = 0.5 * size + 2.0 * sigma;
                let c = h.center_px;
                targets.push(ZoomTarget {
                    key: ZoomKey::Hint(h.source_id),
                    bbox: PixelBox {
                        x_min: c.x - half,
                        y_min: c.y - half,
                        x_max: c.x + half,
                        y_max: c.y + half,
                    },
                });
            }
        }
        targets
    }

    /// The zoom tiles for `targets` on a `width × height` frame (see the module docs).
    pub fn tiles(&self, targets: &[ZoomTarget], width: u32, height: u32) -> Vec<ZoomTile> {
        let frame_side = width.min(height) as f32;
        struct Group {
            union: PixelBox,
            largest: f32,
            side: f32,
            keys: Vec<ZoomKey>,
        }
        let mut groups: Vec<Group> = Vec::new();
        let mut ordered: Vec<&ZoomTarget> = targets.iter().collect();
        ordered.sort_by_key(|t| t.key);
        for t in ordered {
            let side = self.side_for(&t.bbox);
            let largest = self.largest_side_for(&t.bbox).max(side);
            let joined = groups.iter_mut().find_map(|g| {
                let union = union(&g.union, &t.bbox);
                let needed = self.side_for(&union).max(union.width().max(union.height()) / self.fill);
                let limit = g.largest.min(largest);
                (needed <= limit).then_some((g, union, needed, limit))
            });
            match joined {
                Some((g, union, needed, limit)) => {
                    g.union = union;
                    g.largest = limit;
                    g.side = needed.max(g.side).min(limit);
                    g.keys.push(t.key);
                }
                None => groups.push(Group { union: t.bbox, largest, side, keys: vec![t.key] }),
            }
        }
        groups.truncate(self.max_tiles);
        groups
            .into_iter()
            .map(|g| {
                let side = g.side.min(frame_side).round().max(1.0) as u32;
                let c = g.union.center();
                let x = (c.x - 0.5 * side as f32).round().clamp(0.0, (width - side.min(width)) as f32) as u32;
                let y =
                    (c.y - 0.5 * side as f32).round().clamp(0.0, (height - side.min(height)) as f32) as u32;
                ZoomTile {
                    rect: TileRect { x, y, width: side.min(width), height: side.min(height) },
                    keys: g.keys,
                }
            })
            .collect()
    }
}

fn finite_box(b: &PixelBox) -> bool {
    [b.x_min, b.y_min, b.x_max, b.y_max].iter().all(|v| v.is_finite())
}

fn union(a: &PixelBox, b: &PixelBox) -> PixelBox {
    PixelBox {
        x_min: a.x_min.min(b.x_min),
        y_min: a.y_min.min(b.y_min),
        x_max: a.x_max.max(b.x_max),
        y_max: a.y_max.max(b.y_max),
    }
}

/// Runs since each zoom target was last zoomed on.
#[derive(Debug, Clone, Default)]
pub struct ZoomAges {
    ages: HashMap<ZoomKey, u32>,
}

impl ZoomAges {
    /// Starts a run over `tiles`: targets no longer present are forgotten, present ones age by
    /// one run (a new one starts at 0). Returns each tile's age: its oldest target's.
    pub fn advance(&mut self, tiles: &[ZoomTile]) -> Vec<u32> {
        let present: std::collections::HashSet<ZoomKey> =
            tiles.iter().flat_map(|t| t.keys.iter().copied()).collect();
        self.ages.retain(|k, _| present.contains(k));
        for k in &present {
            let age = self.ages.entry(*k).or_insert(0);
            *age = age.saturating_add(1);
        }
        tiles.iter().map(|t| t.keys.iter().map(|k| self.ages[k]).max().unwrap_or(0)).collect()
    }

    /// `tile` was processed: its targets' ages restart.
    pub fn processed(&mut self, tile: &ZoomTile) {
        for k in &tile.keys {
            self.ages.insert(*k, 0);
        }
    }
}

/// Whether `b` touches an edge of the zoom tile `rect` that lies inside the frame.
pub fn cut_by_zoom_tile(rect: &TileRect, b: &PixelBox, width: u32, height: u32, tolerance_px: f32) -> bool {
    rect.cut_edges(b, width, height, tolerance_px).any()
}

#[cfg(test)]
mod tests {
    use super::*;
    use bevy::math::Vec2;

    fn b(x: f32, y: f32, w: f32, h: f32) -> PixelBox {
        PixelBox { x_min: x, y_min: y, x_max: x + w, y_max: y + h }
    }

    fn size_in(tile: &TileRect, bbox: &PixelBox) -> f32 {
        let s = INPUT_SIDE as f32;
        (bbox.width() * s / tile.width as f32 * bbox.height() * s / tile.height as f32).sqrt()
    }

    #[test]
    fn a_herding_elephant_spans_the_target_size_and_fits() {
        let z = ZoomConfig::default();
        let elephant = b(600.0, 300.0, 140.0, 110.0);
        let targets = [ZoomTarget { key: ZoomKey::Track(1), bbox: elephant }];
        let tiles = z.tiles(&targets, 1280, 720);
        assert_eq!(tiles.len(), 1);
        let t = tiles[0].rect;
        assert_eq!(t.width, t.height);
        let s = size_in(&t, &elephant);
        assert!((s - 150.0).abs() < 3.0, "{s}");
        assert!(t.x as f32 <= elephant.x_min && t.x_end() as f32 >= elephant.x_max);
        assert!(t.y as f32 <= elephant.y_min && t.y_end() as f32 >= elephant.y_max);
    }

    #[test]
    fn small_and_large_targets_respect_the_side_limits_and_the_frame() {
        let z = ZoomConfig::default();
        // A tiny one is not upsampled beyond 300 / min_side.
        let tiny =
            z.tiles(&[ZoomTarget { key: ZoomKey::Track(1), bbox: b(10.0, 10.0, 20.0, 20.0) }], 1280, 720);
        assert_eq!(tiny[0].rect.width, z.min_side_px);
        assert_eq!((tiny[0].rect.x, tiny[0].rect.y), (0, 0), "shifted inside the frame");
        // A huge one is capped, and stays inside the frame.
        let huge = z.tiles(
            &[ZoomTarget { key: ZoomKey::Track(1), bbox: b(1000.0, 500.0, 600.0, 600.0) }],
            1280,
            720,
        );
        let r = huge[0].rect;
        assert_eq!(r.width, z.max_side_px);
        assert!(r.x_end() <= 1280 && r.y_end() <= 720);
    }

    #[test]
    fn neighbours_share_a_tile_only_while_each_stays_large_enough() {
        let z = ZoomConfig::default();
        let close = [
            ZoomTarget { key: ZoomKey::Track(1), bbox: b(500.0, 300.0, 120.0, 100.0) },
            ZoomTarget { key: ZoomKey::Track(2), bbox: b(560.0, 320.0, 120.0, 100.0) },
        ];
        let tiles = z.tiles(&close, 1280, 720);
        assert_eq!(tiles.len(), 1, "{tiles:?}");
        for t in &close {
            assert!(size_in(&tiles[0].rect, &t.bbox) >= z.min_size_px - 1.0);
        }
        let apart = [
            ZoomTarget { key: ZoomKey::Track(1), bbox: b(100.0, 300.0, 120.0, 100.0) },
            ZoomTarget { key: ZoomKey::Track(2), bbox: b(700.0, 320.0, 120.0, 100.0) },
        ];
        assert_eq!(z.tiles(&apart, 1280, 720).len(), 2);
    }

    #[test]
    fn hints_grow_with_their_uncertainty_and_expire() {
        let z = ZoomConfig::default();
        let hint = |sigma: f32| FocusHint {
            center_px: Vec2::new(640.0, 360.0),
            expected_size_px: 100.0,
            uncertainty_px: sigma,
            source_id: 7,
        };
        let sharp = z.targets(&[], &[hint(0.0)], 10.0, 10.5);
        let vague = z.targets(&[], &[hint(40.0)], 10.0, 10.5);
        assert!(vague[0].bbox.width() > sharp[0].bbox.width() + 150.0);
        assert!(z.targets(&[], &[hint(0.0)], 10.0, 13.0).is_empty(), "older than hint_max_age_s");
        let unconfirmed = TrackedBox { id: 1, bbox: b(0.0, 0.0, 50.0, 50.0), confirmed: false };
        let confirmed_only = ZoomConfig { unconfirmed_tracks: false, ..ZoomConfig::default() };
        assert!(confirmed_only.targets(&[unconfirmed], &[], 0.0, 100.0).is_empty());
        assert_eq!(z.targets(&[unconfirmed], &[], 0.0, 100.0).len(), 1);
    }

    #[test]
    fn ages_count_runs_since_a_target_was_zoomed() {
        let mut ages = ZoomAges::default();
        let t1 = ZoomTile {
            rect: TileRect { x: 0, y: 0, width: 200, height: 200 },
            keys: vec![ZoomKey::Track(1)],
        };
        let t2 = ZoomTile {
            rect: TileRect { x: 300, y: 0, width: 200, height: 200 },
            keys: vec![ZoomKey::Track(2)],
        };
        assert_eq!(ages.advance(&[t1.clone(), t2.clone()]), [1, 1]);
        ages.processed(&t1);
        assert_eq!(ages.advance(&[t1.clone(), t2.clone()]), [1, 2]);
        // A target that left is forgotten and starts afresh.
        assert_eq!(ages.advance(std::slice::from_ref(&t2)), [3]);
        assert_eq!(ages.advance(&[t1, t2]), [1, 4]);
    }
}
