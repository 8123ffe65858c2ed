//! Merging detections across overlapping tiles: class-aware non-maximum suppression, with boxes
//! cut by a tile edge joined to their other part.
//!
//! Detections are taken best score first. A detection is dropped when a kept one of the same
//! class overlaps it with IoU ≥ `nms_iou` (standard NMS; an object inside an overlap is seen
//! whole by two tiles). Otherwise, when it or a kept box is *cut* (touches an interior edge of
//! its tile, see [`TileRect::cut_edges`]) and they come from different, overlapping tiles, both
//! are clipped to the region the two tiles share: if the clipped parts agree (IoU ≥
//! `cut_merge_iou`), it is one object seen in parts and the kept box becomes the union of the
//! two, with the higher score. Comparing only inside the shared region is what tells one large
//! elephant cut by a tile edge (its two parts coincide there) from two elephants side by side
//! (their parts there differ). A kept box remembers every part it was made of, so an object
//! across four tiles joins up whatever order its parts come in. Different classes never interact.
use ehc_core::messages::{Detection, PixelBox};

use crate::tiles::{CutEdges, TileRect};

/// A detection with where it came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TileDetection {
    /// The detection, in frame pixels.
    pub detection: Detection,
    /// The tile it was found in (`None` for a full-frame pass).
    pub tile: Option<usize>,
    /// Interior tile edges it touches.
    pub cut: CutEdges,
}

/// The two thresholds of the merge.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MergeParams {
    /// IoU at or above which the weaker of two same-class boxes is suppressed.
    pub nms_iou: f32,
    /// IoU, inside the region two tiles share, at or above which a cut box joins its other part.
    pub cut_merge_iou: f32,
}

fn intersection(a: &PixelBox, b: &PixelBox) -> PixelBox {
    PixelBox {
        x_min: a.x_min.max(b.x_min),
        y_min: a.y_min.max(b.y_min),
        x_max: a.x_max.min(b.x_max),
        y_max: a.y_max.min(b.y_max),
    }
}

fn union(a: &PixelBox, b: &PixelBox) -> PixelBox {
    PixelBox {
        x_min: a.x_min.min(b.x_min),
        y_min: a.y_min.min(b.y_min),
        x_max: a.x_max.max(b.x_max),
        y_max: a.y_max.max(b.y_max),
    }
}

/// A kept detection and the parts it was joined from.
struct Kept {
    detection: TileDetection,
    parts: Vec<(usize, PixelBox, bool)>,
}

/// Whether a cut part `(tile_a, box_a)` and `(tile_b, box_b)` are one object (see the module docs).
fn same_object(tiles: &[TileRect], a: (usize, &PixelBox), b: (usize, &PixelBox), min_iou: f32) -> bool {
    if a.0 == b.0 {
        return false;
    }
    let (Some(ta), Some(tb)) = (tiles.get(a.0), tiles.get(b.0)) else { return false };
    let shared = intersection(&ta.as_box(), &tb.as_box());
    if shared.area() <= 0.0 {
        return false;
    }
    let (ca, cb) = (intersection(a.1, &shared), intersection(b.1, &shared));
    ca.area() > 0.0 && cb.area() > 0.0 && ca.iou(&cb) >= min_iou
}

/// Merges `candidates` in place (see the module docs); `tiles` are the rectangles their `tile`
/// indices refer to. The result is ordered by descending score. Boxes with a non-finite
/// coordinate or score, or no area, are dropped.
pub fn merge_detections(candidates: &mut Vec<TileDetection>, tiles: &[TileRect], params: MergeParams) {
    candidates.retain(|c| {
        let b = &c.detection.bbox;
        [b.x_min, b.y_min, b.x_max, b.y_max, c.detection.score].iter().all(|v| v.is_finite())
            && b.area() > 0.0
    });
    candidates.sort_by(|a, b| b.detection.score.total_cmp(&a.detection.score));
    let mut kept: Vec<Kept> = Vec::with_capacity(candidates.len());
    'candidates: for c in candidates.drain(..) {
        for k in kept.iter_mut() {
            if k.detection.detection.class_id != c.detection.class_id {
                continue;
            }
            if k.detection.detection.bbox.iou(&c.detection.bbox) >= params.nms_iou {
                continue 'candidates;
            }
            let Some(c_tile) = c.tile else { continue };
            let joins = k.parts.iter().any(|&(p_tile, ref p_box, p_cut)| {
                (p_cut || c.cut.any())
                    && same_object(tiles, (p_tile, p_box), (c_tile, &c.detection.bbox), params.cut_merge_iou)
            });
            if joins {
                k.detection.detection.bbox = union(&k.detection.detection.bbox, &c.detection.bbox);
                k.parts.push((c_tile, c.detection.bbox, c.cut.any()));
                continue 'candidates;
            }
        }
        let parts = c.tile.map(|t| vec![(t, c.detection.bbox, c.cut.any())]).unwrap_or_default();
        kept.push(Kept { detection: c, parts });
    }
    candidates.extend(kept.into_iter().map(|k| k.detection));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tiles::TileGrid;

    const PARAMS: MergeParams = MergeParams { nms_iou: 0.5, cut_merge_iou: 0.5 };

    fn det(x_min: f32, y_min: f32, x_max: f32, y_max: f32, class_id: u16, score: f32) -> Detection {
        Detection { bbox: PixelBox { x_min, y_min, x_max, y_max }, class_id, score }
    }

    fn in_tile(grid: &TileGrid, tile: usize, d: Detection) -> TileDetection {
        let t = grid.tiles()[tile];
        let clipped = PixelBox {
            x_min: d.bbox.x_min.max(t.x as f32),
            y_min: d.bbox.y_min.max(t.y as f32),
            x_max: d.bbox.x_max.min(t.x_end() as f32),
            y_max: d.bbox.y_max.min(t.y_end() as f32),
        };
        let (w, h) = grid.frame_size();
        TileDetection {
            detection: Detection { bbox: clipped, ..d },
            tile: Some(tile),
            cut: t.cut_edges(&clipped, w, h, 2.0),
        }
    }

    #[test]
    fn a_box_straddling_two_tiles_merges_into_one() {
        let grid = TileGrid::new(1280, 720, 3, 2, 0.25).unwrap();
        // A 300 px wide elephant across the tile 0 / tile 1 boundary: each tile sees a part.
        let truth = det(350.0, 100.0, 650.0, 250.0, 21, 0.8);
        let mut c = vec![in_tile(&grid, 0, truth), in_tile(&grid, 1, Detection { score: 0.7, ..truth })];
        assert!(c[0].cut.right && c[1].cut.left);
        assert!(c[0].detection.bbox.iou(&c[1].detection.bbox) < 0.5, "NMS alone would keep both");
        merge_detections(&mut c, grid.tiles(), PARAMS);
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].detection.bbox, truth.bbox);
        assert_eq!(c[0].detection.score, 0.8);
        // Across four tiles (a corner of the overlaps).
        let truth = det(300.0, 250.0, 600.0, 500.0, 21, 0.9);
        let mut c: Vec<_> = [0, 1, 3, 4].iter().map(|&t| in_tile(&grid, t, truth)).collect();
        merge_detections(&mut c, grid.tiles(), PARAMS);
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].detection.bbox, truth.bbox);
    }

    #[test]
    fn nms_is_class_aware_and_keeps_neighbours_apart() {
        let mut c = vec![
            TileDetection {
                detection: det(0.0, 0.0, 100.0, 100.0, 0, 0.9),
                tile: None,
                cut: CutEdges::default(),
            },
            TileDetection {
                detection: det(5.0, 5.0, 105.0, 105.0, 0, 0.6),
                tile: None,
                cut: CutEdges::default(),
            },
            TileDetection {
                detection: det(5.0, 5.0, 105.0, 105.0, 2, 0.7),
                tile: None,
                cut: CutEdges::default(),
            },
            TileDetection {
                detection: det(100.0, 0.0, 200.0, 100.0, 0, 0.8),
                tile: None,
                cut: CutEdges::default(),
            },
            TileDetection {
                detection: det(f32::NAN, 0.0, 1.0, 1.0, 0, 0.99),
                tile: None,
                cut: CutEdges::default(),
            },
        ];
        merge_detections(&mut c, &[], PARAMS);
        let scores: Vec<f32> = c.iter().map(|t| t.detection.score).collect();
        assert_eq!(scores, [0.9, 0.8, 0.7]);
    }

    #[test]
    fn two_elephants_side_by_side_across_a_boundary_stay_two() {
        let grid = TileGrid::new(1280, 720, 3, 2, 0.25).unwrap();
        let a = det(300.0, 100.0, 500.0, 250.0, 21, 0.8);
        let b = det(505.0, 100.0, 700.0, 250.0, 21, 0.8);
        let mut c =
            vec![in_tile(&grid, 0, a), in_tile(&grid, 1, a), in_tile(&grid, 1, b), in_tile(&grid, 0, b)];
        merge_detections(&mut c, grid.tiles(), PARAMS);
        assert_eq!(c.len(), 2, "{c:?}");
    }
}
