//! The tile scheduler: which tile the detector looks at next (the paper's attention and aging).
//!
//! Each detection run processes the tile(s) of highest priority
//!
//! ```text
//! p_i = α · a_i + g_i
//! a_i = n_i / max_j n_j     (0 when nothing is tracked)
//! ```
//!
//! where `n_i` is the number of tracked objects whose box centre lies in tile `i` (an object in an
//! overlap counts for every tile holding it), `a_i ∈ [0, 1]` is the tile's *attention*, `g_i` its
//! *age* — detection runs since it was last processed — and `α` ([`SchedulerConfig::attention_weight`])
//! how many runs of waiting one unit of attention is worth. Ties go to the tile ranked first in a
//! permutation drawn once from the scheduler's seed, so the order is deterministic for a seed.
//!
//! # Choosing α
//! Attention changes how often tiles are visited only where neighbours in the visiting order
//! differ by more than `1/α` in attention: with `α ≤ 1` the schedule locks into round robin (every
//! tile waits exactly `K` runs, the order sorted by attention), because a tile must beat the one
//! whose turn it is by a full run of age. In steady state a tile is visited about every
//! `T − α·a_i` runs, with `T` set by `Σ 1/(T − α·a_i) = 1`. The default `α = 4` makes the busiest
//! of six tiles come round about twice as often as an empty one (every ~3.5 runs against ~7.5
//! with one busy, one half-busy and four empty tiles) while keeping the starvation bound at 1 s.
//!
//! # No tile starves
//! With one tile per run and `K` tiles, every tile is processed at least once in every
//! `⌊α⌋ + K` consecutive runs. Proof: let tile `i` be processed at run `r₀`. At a later run `r`
//! another tile `j` wins only if `α·a_j + (r − last_j) ≥ α·a_i + (r − r₀) ≥ r − r₀`, i.e. only if
//! `last_j ≤ r₀ + α`. So after run `r₀ + ⌊α⌋` each of the `K − 1` other tiles can win at most once
//! more before `i` does (winning sets `last_j > r₀ + α`); at most `⌊α⌋ + K − 1` runs go to other
//! tiles and `i` runs by `r₀ + ⌊α⌋ + K`. Ages start equal, as if every tile had been processed at
//! run 0, so the bound holds from the first run. With the defaults (`K = 6`, `α = 4`, one run every
//! `N = 3` frames) a tile waits at most 10 runs = 30 frames = 1 s at 30 fps;
//! [`TileScheduler::max_gap_runs`] returns the bound and the tests check it under adversarial
//! attention. With `k` tiles per run, a run that skips `i` uses `k` of the at most `K − 1` such
//! last wins after run `r₀ + ⌊α⌋`, so the gap is at most `⌊α⌋ + ⌊(K − 1) / k⌋ + 1` runs.
//!
//! # Zoom tiles
//! [`TileScheduler::next_with_zoom`] ranks [`crate::zoom`] tiles beside the search tiles, with
//! priority `β + g_z` (`β` = `[detector.zoom] attention_weight`, `g_z` runs since any target of
//! the zoom tile was last zoomed on; ties go to the zoom tile). The argument above carries over
//! with `max(α, β)` for `α`: a zoom tile beats search tile `i` at run `r` only if its oldest target
//! was last zoomed (or appeared) by `r₀ + max(α, β) + 1`, and zooming resets it, so with `Z`
//! zoom targets present a search tile waits at most `⌊max(α, β)⌋ + K + Z` runs (one tile per run).
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::tiles::TileGrid;
use ehc_core::messages::PixelBox;

/// `[detector.scheduler]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SchedulerConfig {
    /// α: detection runs of waiting that one unit of attention (the busiest tile) is worth.
    pub attention_weight: f32,
    /// Tiles processed per detection run (the paper: one).
    pub tiles_per_run: u32,
}

impl Default for SchedulerConfig {
    fn default() -> Self {
        Self { attention_weight: 4.0, tiles_per_run: 1 }
    }
}

/// Chooses tiles by attention and age (see the module docs for the formula and its bound).
#[derive(Debug, Clone)]
pub struct TileScheduler {
    attention_weight: f32,
    tiles_per_run: usize,
    /// Runs since each tile was last processed.
    age_runs: Vec<u32>,
    /// Tie-break rank of each tile (lower wins), from the seed.
    rank: Vec<u32>,
    /// Reused by [`Self::next`].
    order: Vec<usize>,
    chosen: Vec<usize>,
}

impl TileScheduler {
    /// A scheduler for `tile_count` tiles, tie-breaks drawn from `seed`.
    pub fn new(tile_count: usize, config: &SchedulerConfig, seed: u64) -> Self {
        let mut permutation: Vec<u32> = (0..tile_count as u32).collect();
        permutation.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
        let mut rank = vec![0; tile_count];
        for (position, &tile) in permutation.iter().enumerate() {
            rank[tile as usize] = position as u32;
        }
        Self {
            attention_weight: config.attention_weight.max(0.0),
            tiles_per_run: (config.tiles_per_run as usize).clamp(1, tile_count.max(1)),
            age_runs: vec![0; tile_count],
            rank,
            order: (0..tile_count).collect(),
            chosen: Vec::with_capacity(tile_count),
        }
    }

    /// Number of tiles scheduled.
    pub fn tile_count(&self) -> usize {
        self.age_runs.len()
    }

    /// The starvation bound: every tile is processed within this many consecutive runs.
    pub fn max_gap_runs(&self) -> u32 {
        let others = self.tile_count().saturating_sub(1) as u32;
        self.attention_weight.floor() as u32 + others / self.tiles_per_run as u32 + 1
    }

    /// Runs since each tile was last processed (0 for a tile processed in the last run).
    pub fn ages(&self) -> &[u32] {
        &self.age_runs
    }

    /// One detection run: ages every tile, picks the `tiles_per_run` of highest priority given
    /// each tile's `attention` (in `[0, 1]`, one per tile; other values are clamped, NaN counts
    /// as 0), resets their age and returns their indices, best first.
    pub fn next(&mut self, attention: &[f32]) -> &[usize] {
        for age in &mut self.age_runs {
            *age = age.saturating_add(1);
        }
        let priority = |i: usize| -> f32 {
            let a = attention.get(i).copied().unwrap_or(0.0);
            let a = if a.is_nan() { 0.0 } else { a.clamp(0.0, 1.0) };
            self.attention_weight * a + self.age_runs[i] as f32
        };
        let rank = &self.rank;
        self.order.sort_by(|&a, &b| priority(b).total_cmp(&priority(a)).then(rank[a].cmp(&rank[b])));
        self.chosen.clear();
        self.chosen.extend_from_slice(&self.order[..self.tiles_per_run]);
        for &i in &self.chosen {
            self.age_runs[i] = 0;
        }
        &self.chosen
    }
}

/// A tile chosen for a run by [`TileScheduler::next_with_zoom`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScheduledTile {
    /// Search tile `i` of the grid.
    Search(usize),
    /// Zoom tile `j` of the candidates given.
    Zoom(usize),
}

impl TileScheduler {
    /// One detection run over the search tiles and `zoom_priority.len()` zoom tiles (priority
    /// `β + g_z` each, computed by the caller): ages every search tile, picks the
    /// `tiles_per_run` of highest priority among all, resets the chosen search tiles' ages and
    /// returns the choice, best first (see the module docs).
    pub fn next_with_zoom(&mut self, attention: &[f32], zoom_priority: &[f32]) -> Vec<ScheduledTile> {
        for age in &mut self.age_runs {
            *age = age.saturating_add(1);
        }
        let k = self.age_runs.len();
        let search = |i: usize| -> f32 {
            let a = attention.get(i).copied().unwrap_or(0.0);
            let a = if a.is_nan() { 0.0 } else { a.clamp(0.0, 1.0) };
            self.attention_weight * a + self.age_runs[i] as f32
        };
        // (priority, tie rank: zoom tiles first, then the search tiles' seeded order)
        let mut all: Vec<(f32, u32, ScheduledTile)> = (0..k)
            .map(|i| (search(i), self.rank[i] + zoom_priority.len() as u32, ScheduledTile::Search(i)))
            .chain(
                zoom_priority
                    .iter()
                    .enumerate()
                    .map(|(j, &p)| (if p.is_nan() { 0.0 } else { p }, j as u32, ScheduledTile::Zoom(j))),
            )
            .collect();
        all.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        let chosen: Vec<ScheduledTile> = all.into_iter().take(self.tiles_per_run).map(|c| c.2).collect();
        for c in &chosen {
            if let ScheduledTile::Search(i) = c {
                self.age_runs[*i] = 0;
            }
        }
        chosen
    }
}

/// Each tile's attention `a_i = n_i / max_j n_j` from the tracked boxes (see the module docs),
/// written into `out` (resized to the grid's tile count).
pub fn attention_from_boxes<'a>(
    grid: &TileGrid,
    boxes: impl IntoIterator<Item = &'a PixelBox>,
    out: &mut Vec<f32>,
) {
    out.clear();
    out.resize(grid.len(), 0.0);
    for b in boxes {
        let c = b.center();
        if !c.x.is_finite() || !c.y.is_finite() {
            continue;
        }
        for i in grid.tiles_containing(c.x, c.y) {
            out[i] += 1.0;
        }
    }
    let max = out.iter().copied().fold(0.0f32, f32::max);
    if max > 0.0 {
        for a in out.iter_mut() {
            *a /= max;
        }
    }
}

#[cfg(test)]
mod tests {
    use rand::Rng;

    use super::*;

    fn config(attention_weight: f32, tiles_per_run: u32) -> SchedulerConfig {
        SchedulerConfig { attention_weight, tiles_per_run }
    }

    /// Runs `runs` rounds with attention from `attention(run)` and returns the largest gap (in
    /// runs) between two visits of each tile, counting from run 0.
    fn max_gaps(
        s: &mut TileScheduler,
        runs: u32,
        mut attention: impl FnMut(u32, &[u32]) -> Vec<f32>,
    ) -> Vec<u32> {
        let k = s.tile_count();
        let mut last = vec![0u32; k];
        let mut gap = vec![0u32; k];
        for run in 1..=runs {
            let a = attention(run, s.ages());
            for &i in s.next(&a) {
                gap[i] = gap[i].max(run - last[i]);
                last[i] = run;
            }
        }
        for i in 0..k {
            gap[i] = gap[i].max(runs + 1 - last[i]);
        }
        gap
    }

    #[test]
    fn no_tile_starves_under_adversarial_attention() {
        for &(alpha, per_run) in &[(2.0f32, 1u32), (0.0, 1), (5.5, 1), (2.0, 2), (12.0, 3)] {
            for seed in 0..4u64 {
                let mut s = TileScheduler::new(6, &config(alpha, per_run), seed);
                let bound = s.max_gap_runs();
                // The adversary gives full attention to every tile except the oldest one.
                let gaps = max_gaps(&mut s, 3000, |_, ages| {
                    let oldest = (0..6).max_by_key(|&i| ages[i]).unwrap();
                    (0..6).map(|i| if i == oldest { 0.0 } else { 1.0 }).collect()
                });
                assert!(
                    gaps.iter().all(|&g| g <= bound),
                    "α {alpha}, {per_run}/run, seed {seed}: gaps {gaps:?} > {bound}"
                );
                // Random attention too.
                let mut s = TileScheduler::new(6, &config(alpha, per_run), seed);
                let mut rng = ChaCha8Rng::seed_from_u64(seed + 100);
                let gaps = max_gaps(&mut s, 3000, |_, _| (0..6).map(|_| rng.random::<f32>()).collect());
                assert!(gaps.iter().all(|&g| g <= bound), "random: gaps {gaps:?} > {bound}");
            }
        }
        // The bound is reached, so it is the tight one for this adversary: α = 2, K = 6 → 8.
        let mut s = TileScheduler::new(6, &config(2.0, 1), 0);
        assert_eq!(s.max_gap_runs(), 8);
        let gaps = max_gaps(&mut s, 600, |_, ages| {
            let oldest = (0..6).max_by_key(|&i| ages[i]).unwrap();
            (0..6).map(|i| if i == oldest { 0.0 } else { 1.0 }).collect()
        });
        assert!(gaps.iter().any(|&g| g >= 7), "{gaps:?}");
    }

    #[test]
    fn busy_tiles_are_visited_more_often() {
        let mut s = TileScheduler::new(6, &SchedulerConfig::default(), 7);
        let mut visits = [0u32; 6];
        let attention = [0.0, 1.0, 0.0, 0.0, 0.5, 0.0];
        for _ in 0..600 {
            for &i in s.next(&attention) {
                visits[i] += 1;
            }
        }
        let idle = [visits[0], visits[2], visits[3], visits[5]];
        assert!(visits[1] > visits[4] && visits[4] > *idle.iter().max().unwrap(), "{visits:?}");
        assert!(idle.iter().all(|&v| v >= 600 / s.max_gap_runs()), "{visits:?}");
        // Without attention the tiles are visited round-robin.
        let mut s = TileScheduler::new(6, &SchedulerConfig::default(), 7);
        let mut visits = [0u32; 6];
        for _ in 0..600 {
            visits[s.next(&[0.0; 6])[0]] += 1;
        }
        assert_eq!(visits, [100; 6]);
    }

    #[test]
    fn order_is_deterministic_for_a_seed_and_differs_between_seeds() {
        let run = |seed| {
            let mut s = TileScheduler::new(6, &SchedulerConfig::default(), seed);
            (0..24).map(|r| s.next(&[0.0, 0.0, (r % 3) as f32 / 2.0, 0.0, 0.0, 0.0])[0]).collect::<Vec<_>>()
        };
        assert_eq!(run(42), run(42));
        let distinct: std::collections::HashSet<Vec<usize>> = (0..8).map(run).collect();
        assert!(distinct.len() > 1, "tie-breaks ignore the seed");
    }

    #[test]
    fn zoom_tiles_take_turns_without_starving_the_search_tiles() {
        let (alpha, beta) = (4.0f32, 6.0f32);
        let mut s = TileScheduler::new(6, &config(alpha, 1), 3);
        let mut zoom_age = [0u32; 3];
        let mut last = [0u32; 6];
        let (mut gap, mut zoom_runs) = (0u32, 0u32);
        for run in 1..=3000u32 {
            for a in &mut zoom_age {
                *a += 1;
            }
            let pri: Vec<f32> = zoom_age.iter().map(|&a| beta + a as f32).collect();
            // Full attention on every search tile but the oldest: the adversary of the bound.
            let oldest = (0..6).max_by_key(|&i| s.ages()[i]).unwrap();
            let attention: Vec<f32> = (0..6).map(|i| if i == oldest { 0.0 } else { 1.0 }).collect();
            for c in s.next_with_zoom(&attention, &pri) {
                match c {
                    ScheduledTile::Search(i) => {
                        gap = gap.max(run - last[i]);
                        last[i] = run;
                    }
                    ScheduledTile::Zoom(j) => {
                        zoom_age[j] = 0;
                        zoom_runs += 1;
                    }
                }
            }
        }
        let bound = beta.max(alpha) as u32 + 6 + 3;
        assert!(gap <= bound, "a search tile waited {gap} runs > {bound}");
        // The zoom tiles get more than their round-robin share (3 of 9).
        assert!(zoom_runs > 3000 / 3, "{zoom_runs}");
        // Without zoom tiles the choice is `next`'s.
        let mut a = TileScheduler::new(6, &SchedulerConfig::default(), 5);
        let mut b = TileScheduler::new(6, &SchedulerConfig::default(), 5);
        for r in 0..50 {
            let att = [0.0, (r % 2) as f32, 0.0, 0.5, 0.0, 0.0];
            assert_eq!(b.next_with_zoom(&att, &[]), vec![ScheduledTile::Search(a.next(&att)[0])]);
        }
    }

    #[test]
    fn attention_counts_box_centres_per_tile_and_ignores_nan() {
        let grid = TileGrid::new(1280, 720, 3, 2, 0.25).unwrap();
        let boxes = [
            PixelBox { x_min: 100.0, y_min: 100.0, x_max: 140.0, y_max: 140.0 }, // tile 0 only
            PixelBox { x_min: 420.0, y_min: 100.0, x_max: 460.0, y_max: 140.0 }, // tiles 0 and 1
            PixelBox { x_min: 1200.0, y_min: 600.0, x_max: 1240.0, y_max: 640.0 }, // tile 5
            PixelBox { x_min: f32::NAN, y_min: 0.0, x_max: 1.0, y_max: 1.0 },
        ];
        let mut a = Vec::new();
        attention_from_boxes(&grid, boxes.iter(), &mut a);
        assert_eq!(a, [1.0, 0.5, 0.0, 0.0, 0.0, 0.5]);
        attention_from_boxes(&grid, [].iter(), &mut a);
        assert_eq!(a, [0.0; 6]);
        // NaN attention does not break the order.
        let mut s = TileScheduler::new(6, &SchedulerConfig::default(), 1);
        assert_eq!(s.next(&[f32::NAN; 6]).len(), 1);
    }
}
