//! Hard keypoint detection and descriptor sampling on a dense feature map
//! (spec §2.2–§2.5), and the soft detection score of training (spec §2.1).
//!
//! [`detect`] runs on the network's test output `D` (C×h×w after ReLU, 56×56
//! cells for a 224×224 input):
//!
//! 1. **Detection** (§2.2) at cell `(i, j)` in channel `c` iff `D_c(i,j)` is
//!    the channel maximum at that cell (ties count), the maximum of channel `c`
//!    over its 3×3 neighbourhood (out-of-map cells ignored, so border cells are
//!    eligible), and the Hessian of channel `c` passes the edge test
//!    (out-of-map samples 0; `det > 0` and `tr²/det ≤ (r+1)²/r`, [`EDGE_RATIO`]).
//!    When several tied channels are detections at one cell, the **lowest
//!    channel index** among them is the cell's detection channel: one cell
//!    yields at most one keypoint (the reference code emits one per channel).
//! 2. **Sub-pixel refinement** (§2.3): one Newton step on the detection
//!    channel; the keypoint is dropped unless both components are below
//!    [`MAX_SUBPIXEL_STEP`] in magnitude.
//! 3. **Descriptor** (§2.4): all channels sampled bilinearly at the refined
//!    position from its floor/ceil corners, dropped when a corner lies outside
//!    the map, then L2-normalized ([`DESCRIPTOR_NORM_EPS`]).
//! 4. **Score**: the map value at the integer detection cell, `D_c(i,j)` —
//!    which is the channel maximum there, so it does not depend on the tie
//!    rule. The [`DetectParams::max_keypoints`] highest scores are kept,
//!    ties going to the lower row-major cell index `i·w + j`.
//! 5. **Pixels** (§2.5): [`MapGeometry`] then [`input_to_original`].
//!
//! **Frames.** Feature-map positions are `(x, y)` = (column, row) in *cells*,
//! `(0, 0)` at the centre of the top-left cell — the crate pixel convention
//! applied to the cell grid. [`MapGeometry`] maps cells to pixels of the image
//! fed to the network, `p_in = stride·p_cell + offset`, in the crate pixel
//! convention (`(0, 0)` = centre of the top-left pixel): D2-Net's
//! `p ← 2p + 0.5` per stride-2 step is the centre of the 2×2 input pixels a
//! cell pools. [`input_to_original`] undoes the resize of the original image
//! to the network input, aligning pixel-grid corners:
//! `x_orig = (x_in + 0.5)·W/w − 0.5`. (The reference code scales without the
//! half-pixel terms, `x_orig = x_in·W/w`; the two differ by `0.5·(W/w − 1)`
//! original pixels, 8.4 px for 4000 px resized to 224.)
//!
//! **Numerics.** Finite differences, edge ratios and steps are computed in
//! `f64` from the `f32` map (the reference computes in `f32`, so a cell whose
//! edge ratio or step sits within `f32` rounding of its threshold may be
//! decided differently); results are bit-identical across platforms.
//!
//! **Cost.** O(C·h·w) time: one pass for the channel maxima, one pass per
//! channel comparing with them (3×3 checks only where a channel attains the
//! maximum), then O(C) per surviving keypoint. Scratch memory is O(h·w).

use crate::error::{Error, Result};

/// Hessian edge-test ratio `r` (dimensionless, spec §2.2, Appendix B): a
/// detection needs `tr²/det ≤ (r+1)²/r`, i.e. ≤ 7.2 for `r = 5`.
pub const EDGE_RATIO: f64 = 5.0;

/// Largest accepted magnitude, exclusive, of each sub-pixel step component,
/// in feature-map cells (spec §2.3): `|Δi| < 0.5` and `|Δj| < 0.5`, else the
/// keypoint is dropped, not clamped.
pub const MAX_SUBPIXEL_STEP: f64 = 0.5;

/// Default cap on keypoints per image (top-N by score). The reference code
/// keeps every detection (`nfeatures = −1`, spec §2.2; `max_keypoints = 0`
/// here); a 56×56 map has at most 3136 cells and typically yields a few
/// hundred to about a thousand (spec §2.7).
pub const DEFAULT_MAX_KEYPOINTS: usize = 1024;

/// `ε` of the descriptor L2 normalization `v / max(‖v‖, ε)` (spec §2.4,
/// PyTorch `F.normalize`), in descriptor units.
pub const DESCRIPTOR_NORM_EPS: f64 = 1e-12;

/// Feature-map stride of the test network, input pixels per cell (spec §1.3, §2.5).
pub const TEST_STRIDE: f64 = 4.0;

/// Input-pixel position of cell `(0, 0)` at test time, in pixels (spec §2.5:
/// `p_pix = 4·p_fmap + 1.5`, two D2-Net `p ← 2p + 0.5` steps).
pub const TEST_OFFSET: f64 = 1.5;

/// Feature-map stride of the training network, input pixels per cell (spec §2.5, §3.3).
pub const TRAINING_STRIDE: f64 = 8.0;

/// Input-pixel position of cell `(0, 0)` in training, in pixels (spec §2.5:
/// `p_pix = 8·p_fmap + 3.5`).
pub const TRAINING_OFFSET: f64 = 3.5;

/// A borrowed dense feature map as produced by the network: `channels ×
/// height × width` `f32`s, row-major in (channel, row, column), after ReLU
/// for [`detect`] (spec §1.3; the detection rules are defined for any finite
/// values, but are specified for `D ≥ 0`). [`soft_detection_score`] applies
/// its own ReLU and accepts the raw output too.
#[derive(Clone, Copy, Debug)]
pub struct DenseMap<'a> {
    data: &'a [f32],
    channels: usize,
    height: usize,
    width: usize,
}

impl<'a> DenseMap<'a> {
    /// Wraps `data` as a `channels × height × width` map.
    ///
    /// Errors ([`Error::BadInput`]): a zero dimension, a shape whose product
    /// overflows `usize`, `data.len()` different from the product, or a value
    /// that is not finite.
    pub fn new(data: &'a [f32], channels: usize, height: usize, width: usize) -> Result<Self> {
        let shape = format!("{channels}×{height}×{width}");
        if channels == 0 || height == 0 || width == 0 {
            return Err(Error::bad_input("dense map", format!("shape {shape} is empty")));
        }
        let len = channels
            .checked_mul(height)
            .and_then(|n| n.checked_mul(width))
            .ok_or_else(|| Error::bad_input("dense map", format!("shape {shape} is too large")))?;
        if data.len() != len {
            return Err(Error::bad_input(
                "dense map",
                format!("{} values do not fill shape {shape} ({len} values)", data.len()),
            ));
        }
        if let Some(k) = data.iter().position(|v| !v.is_finite()) {
            let cells = height * width;
            return Err(Error::bad_input(
                "dense map",
                format!(
                    "value at channel {}, row {}, column {} is not finite",
                    k / cells,
                    (k % cells) / width,
                    k % width
                ),
            ));
        }
        Ok(Self { data, channels, height, width })
    }

    /// Number of channels C (the descriptor dimension).
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// Number of rows h.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Number of columns w.
    pub fn width(&self) -> usize {
        self.width
    }

    /// All values, row-major in (channel, row, column).
    pub fn as_slice(&self) -> &'a [f32] {
        self.data
    }

    /// Channel `c` as `h·w` values, row-major; empty when `c >= channels()`.
    pub fn plane(&self, c: usize) -> &'a [f32] {
        let cells = self.height * self.width;
        let start = c.saturating_mul(cells);
        self.data.get(start..start.saturating_add(cells)).unwrap_or(&[])
    }

    /// The value of channel `c` at `(row, col)`; `None` outside the map.
    pub fn get(&self, c: usize, row: usize, col: usize) -> Option<f32> {
        if row >= self.height || col >= self.width {
            return None;
        }
        self.plane(c).get(row * self.width + col).copied()
    }
}

/// The affine map from feature-map cells to pixels of the network input:
/// `x_in = stride·x_cell + offset`, `y_in = stride·y_cell + offset`, both in
/// the crate pixel convention (`(0, 0)` = centre of the top-left pixel; cells
/// likewise). Default: the test network, [`TEST_STRIDE`] and [`TEST_OFFSET`].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MapGeometry {
    /// Input pixels per cell; finite and positive.
    pub stride: f64,
    /// Input-pixel position of cell `(0, 0)`, in pixels; finite.
    pub offset: f64,
}

impl MapGeometry {
    /// The test network: stride 4, offset 1.5 (spec §2.5).
    pub const TEST: Self = Self { stride: TEST_STRIDE, offset: TEST_OFFSET };

    /// The training network: stride 8, offset 3.5 (spec §2.5, §3.3).
    pub const TRAINING: Self = Self { stride: TRAINING_STRIDE, offset: TRAINING_OFFSET };

    /// [`Error::BadInput`] unless the stride is finite and positive and the
    /// offset finite.
    pub fn validate(&self) -> Result<()> {
        if !(self.stride.is_finite() && self.stride > 0.0) {
            return Err(Error::bad_input(
                "map geometry",
                format!("stride {} is not a positive number", self.stride),
            ));
        }
        if !self.offset.is_finite() {
            return Err(Error::bad_input(
                "map geometry",
                format!("offset {} is not finite", self.offset),
            ));
        }
        Ok(())
    }

    /// Cell position `(x, y)` → network-input pixel `(x, y)`.
    pub fn to_input(&self, cell: [f64; 2]) -> [f64; 2] {
        [self.stride * cell[0] + self.offset, self.stride * cell[1] + self.offset]
    }

    /// Network-input pixel `(x, y)` → cell position `(x, y)`; the inverse of
    /// [`MapGeometry::to_input`].
    pub fn to_cell(&self, pixel: [f64; 2]) -> [f64; 2] {
        [(pixel[0] - self.offset) / self.stride, (pixel[1] - self.offset) / self.stride]
    }
}

impl Default for MapGeometry {
    fn default() -> Self {
        Self::TEST
    }
}

/// Network-input pixel `p` → pixel of the original image, for an original
/// image of `original_size` = (W, H) resized to `input_size` = (w, h):
/// `x_orig = (x_in + 0.5)·W/w − 0.5`, `y_orig = (y_in + 0.5)·H/h − 0.5`
/// (crate pixel convention; the outer corners of both grids coincide).
/// A zero size is treated as 1.
pub fn input_to_original(
    p: [f64; 2],
    input_size: (u32, u32),
    original_size: (u32, u32),
) -> [f64; 2] {
    let sx = f64::from(original_size.0.max(1)) / f64::from(input_size.0.max(1));
    let sy = f64::from(original_size.1.max(1)) / f64::from(input_size.1.max(1));
    [(p[0] + 0.5) * sx - 0.5, (p[1] + 0.5) * sy - 0.5]
}

/// Original-image pixel `p` → network-input pixel; the inverse of
/// [`input_to_original`] with the same sizes.
pub fn original_to_input(
    p: [f64; 2],
    input_size: (u32, u32),
    original_size: (u32, u32),
) -> [f64; 2] {
    input_to_original(p, original_size, input_size)
}

/// Settings of [`detect`].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct DetectParams {
    /// Keep at most this many keypoints, the highest scores (ties to the lower
    /// row-major cell index); 0 keeps every detection (the reference code).
    pub max_keypoints: usize,
    /// Hessian edge-test ratio `r` (dimensionless, finite, > 0).
    pub edge_ratio: f64,
    /// Feature-map cells → network-input pixels.
    pub geometry: MapGeometry,
}

impl Default for DetectParams {
    fn default() -> Self {
        Self {
            max_keypoints: DEFAULT_MAX_KEYPOINTS,
            edge_ratio: EDGE_RATIO,
            geometry: MapGeometry::default(),
        }
    }
}

impl DetectParams {
    /// [`Error::BadInput`] unless the edge ratio is finite and positive and
    /// the geometry valid.
    pub fn validate(&self) -> Result<()> {
        if !(self.edge_ratio.is_finite() && self.edge_ratio > 0.0) {
            return Err(Error::bad_input(
                "detect params",
                format!("edge ratio {} is not a positive number", self.edge_ratio),
            ));
        }
        self.geometry.validate()
    }
}

/// Keypoints of one image with their descriptors.
///
/// Ordered by descending score, ties by ascending row-major detection cell.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Keypoints {
    /// Positions `(x, y)` in pixels of the **original** image (crate pixel convention).
    pub positions: Vec<[f64; 2]>,
    /// Map value at each keypoint's integer detection cell (network units, ≥ 0 after ReLU).
    pub scores: Vec<f32>,
    /// One L2-normalized row of `dim` values per keypoint, row-major.
    pub descriptors: Vec<f32>,
    /// Descriptor dimension, the map's channel count.
    pub dim: usize,
}

impl Keypoints {
    /// Number of keypoints.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// True when there are no keypoints.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Descriptor of keypoint `k`; `None` when `k >= len()`.
    pub fn descriptor(&self, k: usize) -> Option<&[f32]> {
        let start = k.checked_mul(self.dim)?;
        self.descriptors.get(start..start.checked_add(self.dim)?)
    }
}

/// Detects keypoints on `map` and samples their descriptors (spec §2.2–§2.5,
/// see the module docs), returning positions in pixels of the original image
/// of `original_size` = (W, H) that was resized to the network input of
/// `input_size` = (w, h).
///
/// Errors ([`Error::BadInput`]): invalid `params`, or a zero in either size.
/// An image with no detection gives empty [`Keypoints`] with `dim` set.
pub fn detect(
    map: &DenseMap,
    params: &DetectParams,
    input_size: (u32, u32),
    original_size: (u32, u32),
) -> Result<Keypoints> {
    params.validate()?;
    for (what, (w, h)) in [("network input", input_size), ("original image", original_size)] {
        if w == 0 || h == 0 {
            return Err(Error::bad_input("detect", format!("{what} size {w}×{h} is empty")));
        }
    }
    let mut kps = detect_cells(map, params);
    for p in &mut kps.positions {
        *p = input_to_original(params.geometry.to_input(*p), input_size, original_size);
    }
    Ok(kps)
}

/// Steps 1–4 of the module docs, positions left in feature-map cells `(x, y)`.
fn detect_cells(map: &DenseMap, params: &DetectParams) -> Keypoints {
    let (h, w) = (map.height, map.width);
    let channel_max = channel_maxima(map);
    let channel = detection_channels(map, &channel_max, params.edge_ratio);

    let mut found: Vec<Candidate> = Vec::new();
    for (index, c) in channel.iter().enumerate() {
        let Some(c) = *c else { continue };
        let (i, j) = (index / w, index % w);
        let d = Derivatives::at(map.plane(c), h, w, i, j);
        let Some((step_i, step_j)) = subpixel_step(&d) else { continue };
        let (y, x) = (i as f64 + step_i, j as f64 + step_j);
        if bilinear_corners(y, x, h, w).is_none() {
            continue;
        }
        let score = channel_max.get(index).copied().unwrap_or(0.0);
        found.push(Candidate { index, score, cell: [x, y] });
    }
    found.sort_by(|a, b| b.score.total_cmp(&a.score).then(a.index.cmp(&b.index)));
    if params.max_keypoints > 0 {
        found.truncate(params.max_keypoints);
    }

    let dim = map.channels;
    let mut out = Keypoints {
        positions: Vec::with_capacity(found.len()),
        scores: Vec::with_capacity(found.len()),
        descriptors: Vec::with_capacity(found.len().saturating_mul(dim)),
        dim,
    };
    let mut scratch = vec![0.0f64; dim];
    for k in &found {
        if let Some(corners) = bilinear_corners(k.cell[1], k.cell[0], h, w) {
            sample_descriptor(map, &corners, &mut scratch, &mut out.descriptors);
            out.positions.push(k.cell);
            out.scores.push(k.score);
        }
    }
    out
}

/// A keypoint that survived refinement and the corner test.
#[derive(Clone, Copy, Debug)]
struct Candidate {
    /// Row-major index `i·w + j` of the detection cell.
    index: usize,
    score: f32,
    /// Refined position `(x, y)` in cells.
    cell: [f64; 2],
}

/// `max_c D_c(i,j)` for every cell, row-major.
fn channel_maxima(map: &DenseMap) -> Vec<f32> {
    let mut max = map.plane(0).to_vec();
    for c in 1..map.channels {
        for (m, &v) in max.iter_mut().zip(map.plane(c)) {
            if v > *m {
                *m = v;
            }
        }
    }
    max
}

/// The detection channel of every cell (§2.2, lowest index among tied
/// channels that pass all three tests), row-major; `None` for no detection.
fn detection_channels(map: &DenseMap, channel_max: &[f32], edge_ratio: f64) -> Vec<Option<usize>> {
    let (h, w) = (map.height, map.width);
    let mut channel = vec![None; h * w];
    for c in 0..map.channels {
        let plane = map.plane(c);
        for (index, ((slot, &v), &m)) in channel.iter_mut().zip(plane).zip(channel_max).enumerate()
        {
            if slot.is_some() || v != m {
                continue;
            }
            let (i, j) = (index / w, index % w);
            if is_local_max(plane, h, w, i, j, v)
                && passes_edge_test(&Derivatives::at(plane, h, w, i, j), edge_ratio)
            {
                *slot = Some(c);
            }
        }
    }
    channel
}

/// The cell `(i + di, j + dj)` of an `h × w` grid, `None` outside it.
fn neighbour(h: usize, w: usize, i: usize, j: usize, di: isize, dj: isize) -> Option<usize> {
    let ni = i.checked_add_signed(di).filter(|&n| n < h)?;
    let nj = j.checked_add_signed(dj).filter(|&n| n < w)?;
    Some(ni * w + nj)
}

/// True when no in-map 3×3 neighbour of `(i, j)` in `plane` exceeds `v`.
fn is_local_max(plane: &[f32], h: usize, w: usize, i: usize, j: usize, v: f32) -> bool {
    const OFFSETS: [(isize, isize); 8] =
        [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)];
    OFFSETS.iter().all(|&(di, dj)| {
        neighbour(h, w, i, j, di, dj).and_then(|n| plane.get(n)).is_none_or(|&u| u <= v)
    })
}

/// Finite differences of one channel at one cell, out-of-map samples 0
/// (spec §2.2, §2.3); `i` is the row axis, `j` the column axis.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Derivatives {
    di: f64,
    dj: f64,
    dii: f64,
    djj: f64,
    dij: f64,
}

impl Derivatives {
    fn at(plane: &[f32], h: usize, w: usize, i: usize, j: usize) -> Self {
        let s = |di: isize, dj: isize| -> f64 {
            neighbour(h, w, i, j, di, dj).and_then(|n| plane.get(n)).map_or(0.0, |&v| f64::from(v))
        };
        let centre = s(0, 0);
        let (up, down, left, right) = (s(-1, 0), s(1, 0), s(0, -1), s(0, 1));
        Self {
            di: 0.5 * (down - up),
            dj: 0.5 * (right - left),
            dii: up - 2.0 * centre + down,
            djj: left - 2.0 * centre + right,
            dij: 0.25 * (s(-1, -1) - s(-1, 1) - s(1, -1) + s(1, 1)),
        }
    }

    fn det(&self) -> f64 {
        self.dii * self.djj - self.dij * self.dij
    }
}

/// The Hessian edge test of §2.2: `det > 0` and `tr²/det ≤ (r+1)²/r`.
fn passes_edge_test(d: &Derivatives, edge_ratio: f64) -> bool {
    let det = d.det();
    let tr = d.dii + d.djj;
    let threshold = (edge_ratio + 1.0) * (edge_ratio + 1.0) / edge_ratio;
    det > 0.0 && tr * tr / det <= threshold
}

/// The Newton step `(Δi, Δj)` of §2.3, `None` unless both components are
/// finite and below [`MAX_SUBPIXEL_STEP`] in magnitude.
fn subpixel_step(d: &Derivatives) -> Option<(f64, f64)> {
    let det = d.det();
    let step_i = -(d.djj * d.di - d.dij * d.dj) / det;
    let step_j = -(-d.dij * d.di + d.dii * d.dj) / det;
    (step_i.abs() < MAX_SUBPIXEL_STEP && step_j.abs() < MAX_SUBPIXEL_STEP)
        .then_some((step_i, step_j))
}

/// The four cells and weights of a bilinear sample at row `y`, column `x`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Corners {
    top_left: usize,
    top_right: usize,
    bottom_left: usize,
    bottom_right: usize,
    /// `y − ⌊y⌋`.
    fy: f64,
    /// `x − ⌊x⌋`.
    fx: f64,
}

/// The floor/ceil corners of `(y, x)` in an `h × w` grid (§2.4), `None` when
/// one lies outside `[0, h−1] × [0, w−1]` or a coordinate is not finite.
fn bilinear_corners(y: f64, x: f64, h: usize, w: usize) -> Option<Corners> {
    let (y0, y1, x0, x1) = (y.floor(), y.ceil(), x.floor(), x.ceil());
    let inside = y0 >= 0.0 && x0 >= 0.0 && y1 <= (h - 1) as f64 && x1 <= (w - 1) as f64;
    if !inside {
        return None;
    }
    let (i0, i1, j0, j1) = (y0 as usize, y1 as usize, x0 as usize, x1 as usize);
    Some(Corners {
        top_left: i0 * w + j0,
        top_right: i0 * w + j1,
        bottom_left: i1 * w + j0,
        bottom_right: i1 * w + j1,
        fy: y - y0,
        fx: x - x0,
    })
}

/// Appends the L2-normalized bilinear sample of every channel at `corners`
/// to `out`; `scratch` holds one `f64` per channel.
fn sample_descriptor(map: &DenseMap, corners: &Corners, scratch: &mut [f64], out: &mut Vec<f32>) {
    let (fy, fx) = (corners.fy, corners.fx);
    let weights = [(1.0 - fy) * (1.0 - fx), (1.0 - fy) * fx, fy * (1.0 - fx), fy * fx];
    let cells = [corners.top_left, corners.top_right, corners.bottom_left, corners.bottom_right];
    let mut norm2 = 0.0;
    for (c, s) in scratch.iter_mut().enumerate() {
        let plane = map.plane(c);
        let mut v = 0.0;
        for (&wt, &cell) in weights.iter().zip(&cells) {
            v += wt * plane.get(cell).map_or(0.0, |&u| f64::from(u));
        }
        *s = v;
        norm2 += v * v;
    }
    let norm = norm2.sqrt().max(DESCRIPTOR_NORM_EPS);
    out.extend(scratch.iter().map(|&v| (v / norm) as f32));
}

/// The soft detection score `s(i,j)` of training (spec §2.1, D2-Net), one
/// value per cell, row-major; the values are non-negative and sum to 1.
///
/// `A = max(F, 0)` is applied here, so `map` may be the raw network output.
/// With `m` the largest value of `A`: `E_c = exp(A_c/m)`, `α_c = E_c / Σ_{3×3} E_c`
/// (out-of-map neighbours count as `exp(0) = 1`), `β_c = A_c / max_t A_t`,
/// `γ = max_c α_c·β_c`, `s = γ / Σγ`. Guards for the reference's 0/0 cases
/// (§2.1, §9 row 6): `A/m := 0` when `m = 0`, `β := 0` at a cell whose
/// channels are all 0, and a uniform `1/(h·w)` when `Σγ = 0` (which happens
/// only for an all-zero `A`). Computed in `f64`, returned as `f32`.
pub fn soft_detection_score(map: &DenseMap) -> Vec<f32> {
    let (h, w) = (map.height, map.width);
    let cells = h * w;
    let relu = |v: f32| f64::from(v.max(0.0));
    let m = map.data.iter().fold(0.0f64, |m, &v| m.max(relu(v)));
    let mut channel_max = vec![0.0f64; cells];
    for c in 0..map.channels {
        for (mx, &v) in channel_max.iter_mut().zip(map.plane(c)) {
            *mx = mx.max(relu(v));
        }
    }

    let pw = w + 2;
    let mut padded = vec![1.0f64; (h + 2) * pw];
    let mut gamma = vec![0.0f64; cells];
    for c in 0..map.channels {
        let plane = map.plane(c);
        for (dst, src) in padded.chunks_exact_mut(pw).skip(1).zip(plane.chunks_exact(w)) {
            for (e, &v) in dst.iter_mut().skip(1).zip(src) {
                *e = if m > 0.0 { libm::exp(relu(v) / m) } else { 1.0 };
            }
        }
        let rows = padded.chunks_exact(pw);
        let triples = rows.clone().zip(rows.clone().skip(1)).zip(rows.skip(2));
        let out_rows =
            gamma.chunks_exact_mut(w).zip(plane.chunks_exact(w)).zip(channel_max.chunks_exact(w));
        for (((r0, r1), r2), ((g_row, a_row), mx_row)) in triples.zip(out_rows) {
            let windows = r0.windows(3).zip(r1.windows(3)).zip(r2.windows(3));
            for (((w0, w1), w2), ((g, &a), &mx)) in
                windows.zip(g_row.iter_mut().zip(a_row).zip(mx_row))
            {
                let sum: f64 = w0.iter().chain(w1).chain(w2).sum();
                let e = w1.get(1).copied().unwrap_or(1.0);
                let beta = if mx > 0.0 { relu(a) / mx } else { 0.0 };
                *g = g.max(e / sum * beta);
            }
        }
    }
    let total: f64 = gamma.iter().sum();
    if total > 0.0 {
        gamma.iter().map(|&g| (g / total) as f32).collect()
    } else {
        vec![(1.0 / cells as f64) as f32; cells]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `C×h×w` map with channel `c` at `(i, j)` = `f(c, i, j)`.
    fn build(c: usize, h: usize, w: usize, f: impl Fn(usize, usize, usize) -> f64) -> Vec<f32> {
        let mut v = Vec::with_capacity(c * h * w);
        for ch in 0..c {
            for i in 0..h {
                for j in 0..w {
                    v.push(f(ch, i, j) as f32);
                }
            }
        }
        v
    }

    fn gauss(x: f64, y: f64, x0: f64, y0: f64, sx: f64, sy: f64) -> f64 {
        libm::exp(-0.5 * ((x - x0) * (x - x0) / (sx * sx) + (y - y0) * (y - y0) / (sy * sy)))
    }

    fn uncapped() -> DetectParams {
        DetectParams { max_keypoints: 0, ..DetectParams::default() }
    }

    /// Keypoints in cells (identity geometry, equal sizes).
    fn cells(data: &[f32], c: usize, h: usize, w: usize, params: &DetectParams) -> Keypoints {
        let map = DenseMap::new(data, c, h, w).unwrap();
        detect_cells(&map, params)
    }

    /// Naive bilinear sample of every channel at `(x, y)`, normalized.
    fn naive_descriptor(data: &[f32], c: usize, h: usize, w: usize, x: f64, y: f64) -> Vec<f64> {
        let (i0, j0) = (y.floor() as usize, x.floor() as usize);
        let (i1, j1) = (y.ceil() as usize, x.ceil() as usize);
        let (fy, fx) = (y - i0 as f64, x - j0 as f64);
        let at = |ch: usize, i: usize, j: usize| f64::from(data[ch * h * w + i * w + j]);
        let v: Vec<f64> = (0..c)
            .map(|ch| {
                at(ch, i0, j0) * (1.0 - fy) * (1.0 - fx)
                    + at(ch, i0, j1) * (1.0 - fy) * fx
                    + at(ch, i1, j0) * fy * (1.0 - fx)
                    + at(ch, i1, j1) * fy * fx
            })
            .collect();
        let n = v.iter().map(|a| a * a).sum::<f64>().sqrt();
        v.iter().map(|a| a / n).collect()
    }

    /// A separable 3×3 peak `a·[½,1,½]⊗[½,1,½]` centred at `(i, j)`; its
    /// Newton step is exactly 0.
    fn add_peak(data: &mut [f32], w: usize, i: usize, j: usize, a: f32) {
        let k = [0.5f32, 1.0, 0.5];
        for (di, ki) in k.iter().enumerate() {
            for (dj, kj) in k.iter().enumerate() {
                data[(i + di - 1) * w + (j + dj - 1)] = a * ki * kj;
            }
        }
    }

    #[test]
    fn gaussian_blob_gives_one_subpixel_keypoint_and_its_bilinear_descriptor() {
        let (c, h, w) = (3, 16, 16);
        let (x0, y0) = (7.3, 8.6);
        let data = build(c, h, w, |ch, i, j| {
            let g = gauss(j as f64, i as f64, x0, y0, 2.0, 2.0);
            match ch {
                0 => g,
                1 => 0.3 * g * (1.0 + 0.05 * j as f64),
                _ => 0.2 * g * (1.0 + 0.04 * i as f64),
            }
        });
        let kps = cells(&data, c, h, w, &uncapped());
        assert_eq!(kps.len(), 1, "{kps:?}");
        let p = kps.positions[0];
        assert!((p[0] - x0).abs() < 0.05 && (p[1] - y0).abs() < 0.05, "{p:?}");
        assert_eq!(kps.scores[0], data[9 * w + 7]);
        assert_eq!(kps.dim, 3);
        let expected = naive_descriptor(&data, c, h, w, p[0], p[1]);
        let got = kps.descriptor(0).unwrap();
        for (g, e) in got.iter().zip(&expected) {
            assert!((f64::from(*g) - e).abs() < 1e-6, "{got:?} vs {expected:?}");
        }
        let norm: f32 = got.iter().map(|v| v * v).sum();
        assert!((norm - 1.0).abs() < 1e-6);
    }

    #[test]
    fn elongated_blob_fails_the_edge_test_and_a_mild_one_passes() {
        let (h, w) = (17, 33);
        let ridge = build(1, h, w, |_, i, j| gauss(j as f64, i as f64, 16.0, 8.0, 6.0, 1.0));
        assert!(cells(&ridge, 1, h, w, &uncapped()).is_empty());
        let mild = build(1, h, w, |_, i, j| gauss(j as f64, i as f64, 16.0, 8.0, 2.0, 1.6));
        assert_eq!(cells(&mild, 1, h, w, &uncapped()).len(), 1);
        // A ridge constant along x: det = 0 on the crest away from the ends
        // (zero padding turns the two end cells into peaks, with steps of
        // exactly half a cell, dropped).
        let crest = build(1, h, w, |_, i, _| gauss(0.0, i as f64, 0.0, 8.0, 1.0, 1.0));
        let map = DenseMap::new(&crest, 1, h, w).unwrap();
        let maxima = channel_maxima(&map);
        let det = detection_channels(&map, &maxima, EDGE_RATIO);
        let fired: Vec<usize> = (0..h * w).filter(|&k| det[k].is_some()).collect();
        assert_eq!(fired, vec![8 * w, 8 * w + w - 1]);
        assert!(detect_cells(&map, &uncapped()).is_empty());
    }

    #[test]
    fn edge_test_threshold_is_inclusive() {
        let d = |dii: f64, djj: f64, dij: f64| Derivatives { di: 0.0, dj: 0.0, dii, djj, dij };
        // tr²/det = 36/5 = 7.2 exactly: accepted.
        assert!(passes_edge_test(&d(-1.0, -5.0, 0.0), EDGE_RATIO));
        assert!(!passes_edge_test(&d(-1.0, -5.01, 0.0), EDGE_RATIO));
        // Saddle and flat Hessians.
        assert!(!passes_edge_test(&d(-1.0, 1.0, 0.0), EDGE_RATIO));
        assert!(!passes_edge_test(&d(0.0, 0.0, 0.0), EDGE_RATIO));
        assert!(!passes_edge_test(&d(-1.0, -1.0, 1.0), EDGE_RATIO));
    }

    #[test]
    fn constant_map_fires_only_at_corners_and_their_steps_are_too_long() {
        // Zero padding makes each corner a peak with step 2/3 (dropped).
        let (c, h, w) = (2, 6, 7);
        let data = vec![0.75f32; c * h * w];
        let map = DenseMap::new(&data, c, h, w).unwrap();
        let maxima = channel_maxima(&map);
        let det = detection_channels(&map, &maxima, EDGE_RATIO);
        let fired: Vec<(usize, usize)> =
            det.iter().enumerate().filter_map(|(k, ch)| ch.map(|ch| (k, ch))).collect();
        assert_eq!(fired, vec![(0, 0), (w - 1, 0), ((h - 1) * w, 0), (h * w - 1, 0)]);
        let d = Derivatives::at(map.plane(0), h, w, 0, 0);
        let det2 = d.det();
        let step_i = -(d.djj * d.di - d.dij * d.dj) / det2;
        assert!((step_i - 2.0 / 3.0).abs() < 1e-12);
        assert!(detect_cells(&map, &uncapped()).is_empty());
    }

    #[test]
    fn tied_channels_yield_one_keypoint_from_the_lowest_detecting_channel() {
        let (h, w) = (7, 7);
        let blob = |i: usize, j: usize| gauss(j as f64, i as f64, 3.2, 2.9, 1.5, 1.5);
        // Two identical channels: one keypoint, descriptor (1, 1)/√2.
        let twin = build(2, h, w, |_, i, j| blob(i, j));
        let kps = cells(&twin, 2, h, w, &uncapped());
        assert_eq!(kps.len(), 1);
        let s = std::f32::consts::FRAC_1_SQRT_2;
        let d = kps.descriptor(0).unwrap();
        assert!((d[0] - s).abs() < 1e-6 && (d[1] - s).abs() < 1e-6);

        // Channel 0 ties channel 1 at the peak (3, 3) but has a larger
        // neighbour there, so channel 1 is the detection channel.
        let mut data = build(2, h, w, |ch, i, j| if ch == 1 { blob(i, j) } else { 0.0 });
        let peak = data[h * w + 3 * w + 3];
        data[3 * w + 3] = peak;
        data[3 * w + 4] = 2.0 * peak;
        let map = DenseMap::new(&data, 2, h, w).unwrap();
        let maxima = channel_maxima(&map);
        let det = detection_channels(&map, &maxima, EDGE_RATIO);
        assert_eq!(det[3 * w + 3], Some(1));
        let kps = detect_cells(&map, &uncapped());
        let at_peak =
            kps.positions.iter().position(|p| (p[0] - 3.2).abs() < 0.1 && (p[1] - 2.9).abs() < 0.1);
        assert!(at_peak.is_some(), "{kps:?}");
    }

    #[test]
    fn border_cells_are_eligible() {
        let (h, w) = (11, 9);
        let data = build(1, h, w, |_, i, j| gauss(j as f64, i as f64, 0.0, 5.0, 0.7, 0.7));
        let kps = cells(&data, 1, h, w, &uncapped());
        assert_eq!(kps.len(), 1);
        let p = kps.positions[0];
        // Zero padding pulls the step inward (spec: no margin, no clamping).
        assert!(p[0] >= 0.0 && p[0] < 0.5, "{p:?}");
        assert!((p[1] - 5.0).abs() < 1e-9, "{p:?}");
        // A 1×1 map: a single cell is a peak with step 0.
        let kps = cells(&[2.5], 1, 1, 1, &uncapped());
        assert_eq!(kps.positions, vec![[0.0, 0.0]]);
        assert_eq!(kps.descriptors, vec![1.0]);
        // Single-row and single-column maps do not panic.
        assert_eq!(cells(&[0.0, 1.0, 0.0], 1, 1, 3, &uncapped()).positions, vec![[1.0, 0.0]]);
        assert_eq!(cells(&[0.0, 1.0, 0.0], 1, 3, 1, &uncapped()).positions, vec![[0.0, 1.0]]);
    }

    #[test]
    fn step_of_exactly_half_a_cell_is_dropped() {
        // Separable g(i)·h(j) with a two-cell plateau in j: steps ±0.5 exactly.
        let g = [0.125, 0.25, 0.5, 1.0, 0.5, 0.25, 0.125];
        let plateau = [0.125, 0.25, 0.5, 1.0, 1.0, 0.5, 0.25, 0.125];
        let (h, w) = (g.len(), plateau.len());
        let data = build(1, h, w, |_, i, j| g[i] * plateau[j]);
        let map = DenseMap::new(&data, 1, h, w).unwrap();
        let d = Derivatives::at(map.plane(0), h, w, 3, 3);
        let step_j = -(-d.dij * d.di + d.dii * d.dj) / d.det();
        assert_eq!(step_j, 0.5);
        assert_eq!(subpixel_step(&d), None);
        assert!(detect_cells(&map, &uncapped()).is_empty());
        // Lower the right cell to 0.75: step 1/6, kept.
        let mut lower = plateau;
        lower[4] = 0.75;
        let data = build(1, h, w, |_, i, j| g[i] * lower[j]);
        let kps = cells(&data, 1, h, w, &uncapped());
        assert_eq!(kps.len(), 1);
        let p = kps.positions[0];
        assert!((p[0] - (3.0 + 1.0 / 6.0)).abs() < 1e-12 && (p[1] - 3.0).abs() < 1e-12, "{p:?}");
    }

    #[test]
    fn bilinear_corners_must_lie_inside_the_map() {
        assert!(bilinear_corners(0.0, 0.0, 4, 5).is_some());
        assert!(bilinear_corners(3.0, 4.0, 4, 5).is_some());
        assert!(bilinear_corners(-0.01, 1.0, 4, 5).is_none());
        assert!(bilinear_corners(1.0, -0.01, 4, 5).is_none());
        assert!(bilinear_corners(2.5, 4.01, 4, 5).is_none());
        assert!(bilinear_corners(3.01, 1.0, 4, 5).is_none());
        assert!(bilinear_corners(f64::NAN, 1.0, 4, 5).is_none());
        let c = bilinear_corners(1.25, 2.5, 4, 5).unwrap();
        assert_eq!((c.top_left, c.top_right, c.bottom_left, c.bottom_right), (7, 8, 12, 13));
        assert_eq!((c.fy, c.fx), (0.25, 0.5));
    }

    #[test]
    fn top_n_keeps_the_highest_scores_with_row_major_ties() {
        let (h, w) = (20, 20);
        let mut data = vec![0.0f32; h * w];
        for &(i, j, a) in &[(4, 4, 3.0), (4, 10, 5.0), (10, 4, 5.0), (10, 10, 2.0), (16, 16, 5.0)] {
            add_peak(&mut data, w, i, j, a);
        }
        let all = cells(&data, 1, h, w, &uncapped());
        assert_eq!(all.scores, vec![5.0, 5.0, 5.0, 3.0, 2.0]);
        assert_eq!(
            all.positions,
            vec![[10.0, 4.0], [4.0, 10.0], [16.0, 16.0], [4.0, 4.0], [10.0, 10.0]]
        );
        let top2 = cells(&data, 1, h, w, &DetectParams { max_keypoints: 2, ..uncapped() });
        assert_eq!(top2.positions, all.positions[..2].to_vec());
        assert_eq!(top2.descriptors.len(), 2);
        let again = cells(&data, 1, h, w, &DetectParams { max_keypoints: 2, ..uncapped() });
        assert_eq!(top2, again);
    }

    #[test]
    fn coordinates_map_to_original_pixels() {
        // A peak at cell (x, y) = (20, 10) of a 56×56 map: input pixel
        // (81.5, 41.5) of 224×224, original (82·4000/224 − ½, 42·2250/224 − ½).
        let (h, w) = (56, 56);
        let mut data = vec![0.0f32; h * w];
        add_peak(&mut data, w, 10, 20, 1.0);
        let map = DenseMap::new(&data, 1, h, w).unwrap();
        let kps = detect(&map, &DetectParams::default(), (224, 224), (4000, 2250)).unwrap();
        assert_eq!(kps.len(), 1);
        let p = kps.positions[0];
        assert!((p[0] - (82.0 * 4000.0 / 224.0 - 0.5)).abs() < 1e-9, "{p:?}");
        assert!((p[1] - (42.0 * 2250.0 / 224.0 - 0.5)).abs() < 1e-9, "{p:?}");
        assert!((p[0] - 1_463.785_714_285_714).abs() < 1e-6 && (p[1] - 421.375).abs() < 1e-9);

        // Round trips and corner alignment.
        let geo = MapGeometry::TEST;
        let q = [13.37, 42.5];
        let back = geo.to_cell(geo.to_input(q));
        assert!((back[0] - q[0]).abs() < 1e-12 && (back[1] - q[1]).abs() < 1e-12);
        let o = input_to_original(q, (224, 224), (4000, 2250));
        let r = original_to_input(o, (224, 224), (4000, 2250));
        assert!((r[0] - q[0]).abs() < 1e-9 && (r[1] - q[1]).abs() < 1e-9);
        assert_eq!(input_to_original([-0.5, -0.5], (224, 224), (4000, 2250)), [-0.5, -0.5]);
        let corner = input_to_original([223.5, 223.5], (224, 224), (4000, 2250));
        assert!((corner[0] - 3999.5).abs() < 1e-9 && (corner[1] - 2249.5).abs() < 1e-9);
        assert_eq!(MapGeometry::TRAINING.to_input([0.0, 1.0]), [3.5, 11.5]);
    }

    /// Straight from the §2.1 definitions, no padding buffer.
    fn naive_soft(data: &[f32], c: usize, h: usize, w: usize) -> Vec<f64> {
        let a = |ch: usize, i: isize, j: isize| -> Option<f64> {
            if i < 0 || j < 0 || i >= h as isize || j >= w as isize {
                return None;
            }
            Some(f64::from(data[ch * h * w + i as usize * w + j as usize]).max(0.0))
        };
        let m = data.iter().fold(0.0f64, |m, &v| m.max(f64::from(v)));
        let mut gamma = vec![0.0; h * w];
        for i in 0..h as isize {
            for j in 0..w as isize {
                let cm = (0..c).map(|ch| a(ch, i, j).unwrap()).fold(0.0, f64::max);
                for ch in 0..c {
                    let e = |ii, jj| a(ch, ii, jj).map_or(1.0, |v| (v / m).exp());
                    let mut s = 0.0;
                    for di in -1..=1 {
                        for dj in -1..=1 {
                            s += e(i + di, j + dj);
                        }
                    }
                    let alpha = e(i, j) / s;
                    let beta = if cm > 0.0 { a(ch, i, j).unwrap() / cm } else { 0.0 };
                    let k = i as usize * w + j as usize;
                    gamma[k] = f64::max(gamma[k], alpha * beta);
                }
            }
        }
        let t: f64 = gamma.iter().sum();
        gamma.iter().map(|g| g / t).collect()
    }

    #[test]
    fn soft_score_sums_to_one_and_matches_the_definition() {
        let mut rng = crate::rng::SplitMix64::new(7);
        let (c, h, w) = (5, 6, 9);
        let data: Vec<f32> = (0..c * h * w).map(|_| (rng.next_f64() * 2.0 - 0.8) as f32).collect();
        let map = DenseMap::new(&data, c, h, w).unwrap();
        let s = soft_detection_score(&map);
        assert_eq!(s.len(), h * w);
        let total: f64 = s.iter().map(|&v| f64::from(v)).sum();
        assert!((total - 1.0).abs() < 1e-6);
        let naive = naive_soft(&data, c, h, w);
        for (a, b) in s.iter().zip(&naive) {
            assert!((f64::from(*a) - b).abs() < 1e-7, "{a} vs {b}");
        }
        // ReLU is applied inside: clamping negatives first changes nothing.
        let relu: Vec<f32> = data.iter().map(|v| v.max(0.0)).collect();
        assert_eq!(s, soft_detection_score(&DenseMap::new(&relu, c, h, w).unwrap()));
        // All-zero (after ReLU) map: uniform, no NaN.
        let zeros = vec![-1.0f32; c * h * w];
        let s = soft_detection_score(&DenseMap::new(&zeros, c, h, w).unwrap());
        assert!(s.iter().all(|&v| v == (1.0 / (h * w) as f64) as f32));
        // A cell with all channels 0 next to positive cells: finite, zero score.
        let mut sparse = vec![0.0f32; c * h * w];
        sparse[3] = 1.0;
        let s = soft_detection_score(&DenseMap::new(&sparse, c, h, w).unwrap());
        assert!(s.iter().all(|v| v.is_finite()));
        assert_eq!(s[3], 1.0);
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        let data = vec![0.0f32; 24];
        assert!(DenseMap::new(&data, 2, 3, 4).is_ok());
        assert!(DenseMap::new(&data, 2, 3, 5).is_err());
        assert!(DenseMap::new(&data, 0, 3, 4).is_err());
        assert!(DenseMap::new(&[], 1, 0, 1).is_err());
        assert!(DenseMap::new(&data, usize::MAX, usize::MAX, 2).is_err());
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let mut d = data.clone();
            d[17] = bad;
            let e = DenseMap::new(&d, 2, 3, 4).unwrap_err();
            assert!(e.to_string().contains("channel 1, row 1, column 1"), "{e}");
        }
        let map = DenseMap::new(&data, 2, 3, 4).unwrap();
        assert_eq!(map.get(1, 2, 3), Some(0.0));
        assert_eq!(map.get(2, 0, 0), None);
        assert_eq!(map.get(0, 3, 0), None);
        assert!(map.plane(5).is_empty());
        let ok = DetectParams::default();
        assert!(detect(&map, &ok, (0, 224), (10, 10)).is_err());
        assert!(detect(&map, &ok, (224, 224), (10, 0)).is_err());
        for r in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(detect(&map, &DetectParams { edge_ratio: r, ..ok }, (4, 4), (4, 4)).is_err());
        }
        for (stride, offset) in [(0.0, 1.5), (-4.0, 1.5), (f64::NAN, 1.5), (4.0, f64::INFINITY)] {
            let p = DetectParams { geometry: MapGeometry { stride, offset }, ..ok };
            assert!(detect(&map, &p, (4, 4), (4, 4)).is_err());
        }
        let kps = detect(&map, &ok, (16, 12), (16, 12)).unwrap();
        assert!(kps.is_empty() && kps.dim == 2);
        assert_eq!(kps.descriptor(0), None);
    }

    #[test]
    fn random_maps_give_consistent_keypoints() {
        let mut rng = crate::rng::SplitMix64::new(11);
        let (c, h, w) = (8, 13, 17);
        let data: Vec<f32> =
            (0..c * h * w).map(|_| (rng.next_f64() - 0.3).max(0.0) as f32).collect();
        let kps = cells(&data, c, h, w, &uncapped());
        assert!(!kps.is_empty());
        assert_eq!(kps.descriptors.len(), kps.len() * c);
        for k in 0..kps.len() {
            let p = kps.positions[k];
            assert!(p[0] >= 0.0 && p[0] <= (w - 1) as f64 && p[1] >= 0.0 && p[1] <= (h - 1) as f64);
            let expected = naive_descriptor(&data, c, h, w, p[0], p[1]);
            for (g, e) in kps.descriptor(k).unwrap().iter().zip(&expected) {
                assert!((f64::from(*g) - e).abs() < 1e-6);
            }
            if k > 0 {
                assert!(kps.scores[k] <= kps.scores[k - 1]);
            }
        }
    }
}
