//! Tile geometry: the frame covered by `cols × rows` equal, overlapping tiles.
//!
//! Tile width `w` and height `h` follow from the frame size `W × H` and the overlap fraction `o`
//! (of a tile's side) so that the tiles exactly span the frame:
//! `W = cols·w − (cols − 1)·o·w`, i.e. `w = W / (cols − (cols − 1)·o)` (likewise `h`), rounded up
//! to whole pixels; tile `i`'s left edge is `round(i·(W − w)/(cols − 1))`, so the first tile starts
//! at 0 and the last ends at `W`. With the paper's layout (3 × 2 tiles, 25% overlap) on a
//! 1280×720 frame every tile is 512×412 px:
//!
//! | tile | x | y | w × h |
//! |---|---|---|---|
//! | 0 | 0   | 0   | 512 × 412 |
//! | 1 | 384 | 0   | 512 × 412 |
//! | 2 | 768 | 0   | 512 × 412 |
//! | 3 | 0   | 308 | 512 × 412 |
//! | 4 | 384 | 308 | 512 × 412 |
//! | 5 | 768 | 308 | 512 × 412 |
//!
//! Neighbouring tiles share 128 px horizontally and 104 px vertically, so an object up to that
//! size always lies whole inside at least one tile. Each tile is resized (not cropped) to the
//! network's 300×300 input: a 512×412 tile is scaled by 0.586 horizontally and 0.728 vertically,
//! 1.7× and 1.4× the resolution of a full-frame pass (0.234 × 0.417).
use ehc_core::messages::PixelBox;

/// A tile: a rectangle of the frame in whole pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct TileRect {
    /// Left edge, pixels.
    pub x: u32,
    /// Top edge, pixels.
    pub y: u32,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
}

impl TileRect {
    /// The whole frame as one tile.
    pub fn full(width: u32, height: u32) -> Self {
        Self { x: 0, y: 0, width, height }
    }

    /// Right edge (exclusive), pixels.
    pub fn x_end(&self) -> u32 {
        self.x + self.width
    }

    /// Bottom edge (exclusive), pixels.
    pub fn y_end(&self) -> u32 {
        self.y + self.height
    }

    /// The tile as a [`PixelBox`].
    pub fn as_box(&self) -> PixelBox {
        PixelBox {
            x_min: self.x as f32,
            y_min: self.y as f32,
            x_max: self.x_end() as f32,
            y_max: self.y_end() as f32,
        }
    }

    /// Whether the point (pixels) lies inside.
    pub fn contains(&self, px: f32, py: f32) -> bool {
        px >= self.x as f32 && px < self.x_end() as f32 && py >= self.y as f32 && py < self.y_end() as f32
    }

    /// Maps a box in normalised tile coordinates (0..1) to frame pixels.
    pub fn to_frame(&self, x_min: f32, y_min: f32, x_max: f32, y_max: f32) -> PixelBox {
        let (w, h) = (self.width as f32, self.height as f32);
        PixelBox {
            x_min: self.x as f32 + x_min.clamp(0.0, 1.0) * w,
            y_min: self.y as f32 + y_min.clamp(0.0, 1.0) * h,
            x_max: self.x as f32 + x_max.clamp(0.0, 1.0) * w,
            y_max: self.y as f32 + y_max.clamp(0.0, 1.0) * h,
        }
    }

    /// Which of this tile's edges `b` touches (within `tolerance_px`) *and* that lie inside the
    /// frame (an edge on the frame border cuts nothing): such a box is probably a part of an
    /// object cut by the tile.
    pub fn cut_edges(
        &self,
        b: &PixelBox,
        frame_width: u32,
        frame_height: u32,
        tolerance_px: f32,
    ) -> CutEdges {
        let left = self.x > 0 && b.x_min <= self.x as f32 + tolerance_px;
        let top = self.y > 0 && b.y_min <= self.y as f32 + tolerance_px;
        let right = self.x_end() < frame_width && b.x_max >= self.x_end() as f32 - tolerance_px;
        let bottom = self.y_end() < frame_height && b.y_max >= self.y_end() as f32 - tolerance_px;
        CutEdges { left, top, right, bottom }
    }
}

/// Which interior tile edges a box touches (see [`TileRect::cut_edges`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CutEdges {
    /// Touches the tile's left edge.
    pub left: bool,
    /// Touches the tile's top edge.
    pub top: bool,
    /// Touches the tile's right edge.
    pub right: bool,
    /// Touches the tile's bottom edge.
    pub bottom: bool,
}

impl CutEdges {
    /// Whether any edge cuts the box.
    pub fn any(&self) -> bool {
        self.left || self.top || self.right || self.bottom
    }
}

/// Why a tile layout cannot be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TileGridError {
    /// Zero columns or rows.
    #[error("a tile grid needs at least one column and one row (got {cols} × {rows})")]
    Empty {
        /// Columns asked for.
        cols: u32,
        /// Rows asked for.
        rows: u32,
    },
    /// Overlap outside `[0, 0.9]`.
    #[error("tile overlap {0} is outside 0..0.9")]
    Overlap(f32),
    /// The frame is smaller than the grid.
    #[error("a {width}×{height} frame is too small for {cols} × {rows} tiles")]
    FrameTooSmall {
        /// Frame width.
        width: u32,
        /// Frame height.
        height: u32,
        /// Columns.
        cols: u32,
        /// Rows.
        rows: u32,
    },
}

/// The tiles of one frame size, in row-major order (left to right, top to bottom).
#[derive(Debug, Clone, PartialEq)]
pub struct TileGrid {
    frame_width: u32,
    frame_height: u32,
    cols: u32,
    rows: u32,
    tiles: Vec<TileRect>,
}

impl TileGrid {
    /// The layout of `cols × rows` tiles overlapping by `overlap` (fraction of a tile's side) on a
    /// `frame_width × frame_height` frame (see the module docs for the formula).
    pub fn new(
        frame_width: u32,
        frame_height: u32,
        cols: u32,
        rows: u32,
        overlap: f32,
    ) -> Result<Self, TileGridError> {
        if cols == 0 || rows == 0 {
            return Err(TileGridError::Empty { cols, rows });
        }
        if !(0.0..=0.9).contains(&overlap) {
            return Err(TileGridError::Overlap(overlap));
        }
        if frame_width < cols * 2 || frame_height < rows * 2 {
            return Err(TileGridError::FrameTooSmall {
                width: frame_width,
                height: frame_height,
                cols,
                rows,
            });
        }
        let xs = spans(frame_width, cols, overlap);
        let ys = spans(frame_height, rows, overlap);
        let mut tiles = Vec::with_capacity((cols * rows) as usize);
        for &(y, height) in &ys {
            for &(x, width) in &xs {
                tiles.push(TileRect { x, y, width, height });
            }
        }
        Ok(Self { frame_width, frame_height, cols, rows, tiles })
    }

    /// The tiles, row-major.
    pub fn tiles(&self) -> &[TileRect] {
        &self.tiles
    }

    /// Number of tiles.
    pub fn len(&self) -> usize {
        self.tiles.len()
    }

    /// Whether there are no tiles (never, for a grid that was made).
    pub fn is_empty(&self) -> bool {
        self.tiles.is_empty()
    }

    /// Frame size the grid was made for.
    pub fn frame_size(&self) -> (u32, u32) {
        (self.frame_width, self.frame_height)
    }

    /// Columns and rows.
    pub fn shape(&self) -> (u32, u32) {
        (self.cols, self.rows)
    }

    /// Indices of the tiles that contain the point (pixels); an overlap point is in several.
    pub fn tiles_containing(&self, px: f32, py: f32) -> impl Iterator<Item = usize> + '_ {
        self.tiles.iter().enumerate().filter(move |(_, t)| t.contains(px, py)).map(|(i, _)| i)
    }
}

/// Start and length of `n` spans covering `0..extent` with overlap fraction `overlap`.
fn spans(extent: u32, n: u32, overlap: f32) -> Vec<(u32, u32)> {
    if n == 1 {
        return vec![(0, extent)];
    }
    let denominator = n as f64 - (n as f64 - 1.0) * overlap as f64;
    let length = ((extent as f64 / denominator).ceil() as u32).min(extent);
    let free = (extent - length) as f64;
    (0..n).map(|i| (((i as f64) * free / (n as f64 - 1.0)).round() as u32, length)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_layout_on_720p_matches_the_documented_table() {
        let grid = TileGrid::new(1280, 720, 3, 2, 0.25).unwrap();
        let got: Vec<(u32, u32, u32, u32)> =
            grid.tiles().iter().map(|t| (t.x, t.y, t.width, t.height)).collect();
        assert_eq!(
            got,
            [
                (0, 0, 512, 412),
                (384, 0, 512, 412),
                (768, 0, 512, 412),
                (0, 308, 512, 412),
                (384, 308, 512, 412),
                (768, 308, 512, 412)
            ]
        );
    }

    #[test]
    fn every_pixel_is_covered_and_no_tile_leaves_the_frame() {
        for &(w, h, cols, rows, overlap) in &[
            (1280u32, 720u32, 3u32, 2u32, 0.25f32),
            (768, 576, 3, 2, 0.25),
            (1920, 1080, 4, 3, 0.1),
            (301, 17, 2, 1, 0.5),
            (640, 480, 1, 1, 0.0),
        ] {
            let grid = TileGrid::new(w, h, cols, rows, overlap).unwrap();
            let mut covered = vec![0u8; (w * h) as usize];
            for t in grid.tiles() {
                assert!(t.x_end() <= w && t.y_end() <= h, "{t:?} leaves {w}x{h}");
                for y in t.y..t.y_end() {
                    for x in t.x..t.x_end() {
                        covered[(y * w + x) as usize] = 1;
                    }
                }
            }
            let uncovered = covered.iter().filter(|&&c| c == 0).count();
            assert_eq!(uncovered, 0, "{uncovered} pixels of {w}x{h} ({cols}x{rows}, {overlap}) uncovered");
            // Neighbours overlap by at least the asked fraction (rounding only adds).
            if cols > 1 {
                let (a, b) = (grid.tiles()[0], grid.tiles()[1]);
                assert!((a.x_end() - b.x) as f32 >= overlap * a.width as f32 - 1.0);
            }
        }
    }

    #[test]
    fn bad_layouts_are_refused_with_a_reason() {
        assert_eq!(TileGrid::new(1280, 720, 0, 2, 0.25), Err(TileGridError::Empty { cols: 0, rows: 2 }));
        assert_eq!(TileGrid::new(1280, 720, 3, 2, 0.95), Err(TileGridError::Overlap(0.95)));
        assert!(matches!(TileGrid::new(4, 720, 3, 2, 0.25), Err(TileGridError::FrameTooSmall { .. })));
    }

    #[test]
    fn mapping_back_and_cut_edges() {
        let grid = TileGrid::new(1280, 720, 3, 2, 0.25).unwrap();
        let t = grid.tiles()[4];
        let b = t.to_frame(0.0, 0.5, 0.25, 1.0);
        assert_eq!(b, PixelBox { x_min: 384.0, y_min: 514.0, x_max: 512.0, y_max: 720.0 });
        // Left is an interior edge; the bottom edge is the frame's, which cuts nothing.
        let cut = t.cut_edges(&b, 1280, 720, 2.0);
        assert_eq!(cut, CutEdges { left: true, top: false, right: false, bottom: false });
        assert_eq!(grid.tiles_containing(400.0, 320.0).collect::<Vec<_>>(), [0, 1, 3, 4]);
    }
}
