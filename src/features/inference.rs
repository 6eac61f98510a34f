//! Neural-network inference with tract: ONNX models loaded from bytes into
//! one optimized plan per input size, and the image preprocessing the models
//! were trained with.
//!
//! # Preprocessing contract (mirror it exactly when training or exporting)
//!
//! [`preprocess`] turns an RGB photo of `W0 × H0` pixels into the network's
//! `1 × 3 × H × W` float input in four steps, each axis independently:
//!
//! 1. **Box factor** `k = ceil(W0 / (2·W))` if `W0 > 2·W`, else `k = 1`
//!    ([`ResizePlan::box_factor`]; likewise `ky` from `H0` and `H`).
//! 2. **Crop and box-average**: keep the top-left `k·floor(W0/k)` columns
//!    (and `ky·floor(H0/ky)` rows), dropping fewer than `k` columns at the
//!    right (rows at the bottom), and average each `ky × kx` block of `u8`
//!    values (exact integer sum, one `f32` division). The intermediate image
//!    is `W1 = floor(W0/k)` (≤ 2·W) by `H1` pixels.
//! 3. **Bilinear** resize of the intermediate to `W × H` with half-pixel
//!    centres (`align_corners = False`), no antialiasing: output column `j`
//!    samples `u = (j + 0.5)·W1/W − 0.5`, clamped below at 0; with
//!    `i0 = floor(u)`, `i1 = min(i0 + 1, W1 − 1)`, `λ = u − i0` it is
//!    `(1 − λ)·I[i0] + λ·I[i1]`, clamped at the right edge too. Rows first
//!    horizontally, then vertically, values still on the 0–255 scale.
//! 4. **Normalize** each channel in **RGB order** (spec §1.1, §9 row 8):
//!    `x = (v / 255 − mean) / std`, laid out CHW.
//!
//! The photo is resized **non-uniformly** to `W × H` (the Swin network takes a
//! square 224 × 224 input, spec §1.1): aspect ratio is not kept, and network
//! pixels map back to photo pixels per axis with [`ResizePlan::to_source`].
//!
//! The same thing in PyTorch (equal to about 1e-5 in normalized units; the
//! order of the affine normalization and the linear resize only changes
//! rounding):
//!
//! ```text
//! x = torch.from_numpy(rgb_u8).permute(2, 0, 1)[None].float()     # 1×3×H0×W0, RGB
//! x = x[..., : ky * (H0 // ky), : kx * (W0 // kx)]
//! x = F.avg_pool2d(x, kernel_size=(ky, kx))                        # box, step 2
//! x = F.interpolate(x, size=(H, W), mode="bilinear",
//!                   align_corners=False, antialias=False)          # step 3
//! x = (x / 255 - mean[:, None, None]) / std[:, None, None]         # step 4
//! ```
//!
//! OpenCV equivalent: `cv2.resize(crop, (W1, H1), interpolation=cv2.INTER_AREA)`
//! (exact block means for integer factors) then
//! `cv2.resize(f32, (W, H), interpolation=cv2.INTER_LINEAR)` on `float32`
//! data. `tests/oracle/test_inference.py` checks both, and holds a NumPy
//! reference implementation.
//!
//! # Networks
//!
//! [`Network::from_onnx_bytes`] fixes the input to a concrete
//! `1 × 3 × H × W` `f32` fact, lets tract optimize the whole graph for that
//! shape once, and keeps the runnable plan; [`Network::run`] reuses it for
//! every image. Model bytes are untrusted: a corrupt or truncated file is
//! [`ErrorKind::BadInput`](crate::ErrorKind::BadInput), an operator tract
//! lacks is [`ErrorKind::Unsupported`](crate::ErrorKind::Unsupported), and a
//! panic inside tract is caught (natively; a `wasm32` build aborts instead)
//! and reported as [`ErrorKind::Internal`](crate::ErrorKind::Internal).

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::Arc;

use image::RgbImage;
use tract_onnx::prelude::*;
use tract_onnx::tract_hir::infer::Factoid;
use tract_onnx::tract_hir::ops::unimpl::UnimplementedOp;

use crate::error::{Error, Result};

/// Per-channel mean of the spec's 'torch' normalization, RGB order, on the
/// `[0, 1]` scale (spec §1.1: TerraTrack `mavic_npu` statistics).
pub const SPEC_MEAN_RGB: [f32; 3] = [0.559, 0.573, 0.555];

/// Per-channel standard deviation of the spec's 'torch' normalization, RGB
/// order, on the `[0, 1]` scale (spec §1.1).
pub const SPEC_STD_RGB: [f32; 3] = [0.185, 0.172, 0.176];

/// Divisor that maps 8-bit values to `[0, 1]` before normalization (spec §1.1).
pub const PIXEL_SCALE: f32 = 255.0;

/// Network input side of the Swin-Descriptors model, in pixels (spec §1.1:
/// 224 × 224, fixed by the position embedding and the window masks).
pub const SWIN_INPUT_SIDE_PX: u32 = 224;

/// Largest network input accepted, in pixels (width × height): 2048², far
/// above the spec's 224² and its optional 448² extension (spec §9 row 1);
/// the `f32` input tensor is then at most 48 MiB.
pub const MAX_NETWORK_INPUT_PIXELS: u64 = 2048 * 2048;

/// Largest ONNX model accepted, in bytes (512 MiB). The shipped models are a
/// few to tens of MB; the browser must hold the bytes and the plan at once.
pub const MAX_MODEL_BYTES: u64 = 512 * 1024 * 1024;

/// Largest source-to-network ratio left to the bilinear step alone: above
/// it, [`preprocess`] first box-averages by an integer factor so the bilinear
/// step never shrinks by more than this (avoids aliasing from sampling a
/// 4000-px photo at 224 points per row).
pub const MAX_BILINEAR_SHRINK: u32 = 2;

/// Input normalization `x = (v / 255 − mean) / std`, per channel in RGB
/// order, `mean` and `std` on the `[0, 1]` scale.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Normalization {
    /// Mean of R, G, B on the `[0, 1]` scale.
    pub mean: [f32; 3],
    /// Standard deviation of R, G, B on the `[0, 1]` scale; all must be > 0.
    pub std: [f32; 3],
}

impl Default for Normalization {
    /// The spec's values (§1.1): [`SPEC_MEAN_RGB`], [`SPEC_STD_RGB`].
    fn default() -> Self {
        Normalization { mean: SPEC_MEAN_RGB, std: SPEC_STD_RGB }
    }
}

impl Normalization {
    fn check(&self) -> Result<()> {
        for (c, (&m, &s)) in self.mean.iter().zip(self.std.iter()).enumerate() {
            if !m.is_finite() || !s.is_finite() || s <= 0.0 {
                return Err(Error::bad_input(
                    format!("normalization channel {c}"),
                    format!("mean {m} and std {s} must be finite with std > 0"),
                ));
            }
        }
        Ok(())
    }
}

/// The geometry of [`preprocess`]: how a `source` image of `W0 × H0` pixels
/// becomes a `network` input of `W × H` pixels, and how pixel coordinates
/// map between the two (per axis; the crate's pixel convention, `(0, 0)` at
/// the centre of the top-left pixel).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct ResizePlan {
    /// Source image size `(W0, H0)` in pixels.
    pub source: (u32, u32),
    /// Network input size `(W, H)` in pixels.
    pub network: (u32, u32),
    /// Integer box-averaging factors `(kx, ky)` (1 = none).
    pub box_factor: (u32, u32),
}

impl ResizePlan {
    /// The plan for a `source` image `(W0, H0)` and a `network` input
    /// `(W, H)`. Errors if any side is 0 or the network input exceeds
    /// [`MAX_NETWORK_INPUT_PIXELS`].
    pub fn new(source: (u32, u32), network: (u32, u32)) -> Result<ResizePlan> {
        check_network_size(network)?;
        if source.0 == 0 || source.1 == 0 {
            return Err(Error::bad_input(
                "image",
                format!("{} × {} pixels is empty", source.0, source.1),
            ));
        }
        Ok(ResizePlan {
            source,
            network,
            box_factor: (box_factor(source.0, network.0), box_factor(source.1, network.1)),
        })
    }

    /// Size `(W1, H1)` of the box-averaged intermediate image.
    pub fn intermediate_size(&self) -> (u32, u32) {
        (self.source.0 / self.box_factor.0, self.source.1 / self.box_factor.1)
    }

    /// Size of the top-left part of the source that is used, `(kx·W1, ky·H1)`;
    /// the remaining right columns and bottom rows (fewer than `kx`, `ky`) are
    /// ignored.
    pub fn used_source_size(&self) -> (u32, u32) {
        let (w1, h1) = self.intermediate_size();
        (w1 * self.box_factor.0, h1 * self.box_factor.1)
    }

    /// Source pixels per network pixel along x and y: `used_source_size / network`.
    pub fn scale(&self) -> (f64, f64) {
        let (uw, uh) = self.used_source_size();
        (f64::from(uw) / f64::from(self.network.0), f64::from(uh) / f64::from(self.network.1))
    }

    /// Maps a network-input pixel coordinate to source pixels:
    /// `x_src = (x + 0.5)·sx − 0.5` per axis ([`ResizePlan::scale`]).
    pub fn to_source(&self, x: f64, y: f64) -> (f64, f64) {
        let (sx, sy) = self.scale();
        ((x + 0.5) * sx - 0.5, (y + 0.5) * sy - 0.5)
    }

    /// Inverse of [`ResizePlan::to_source`].
    pub fn to_network(&self, x: f64, y: f64) -> (f64, f64) {
        let (sx, sy) = self.scale();
        ((x + 0.5) / sx - 0.5, (y + 0.5) / sy - 0.5)
    }
}

fn check_network_size((w, h): (u32, u32)) -> Result<()> {
    if w == 0 || h == 0 {
        return Err(Error::bad_input("network input size", format!("{w} × {h} pixels is empty")));
    }
    let pixels = u64::from(w) * u64::from(h);
    if pixels > MAX_NETWORK_INPUT_PIXELS {
        return Err(Error::limit("network input pixels", MAX_NETWORK_INPUT_PIXELS, pixels));
    }
    Ok(())
}

fn box_factor(source: u32, network: u32) -> u32 {
    let limit = u64::from(network) * u64::from(MAX_BILINEAR_SHRINK);
    let source = u64::from(source);
    if source > limit {
        u32::try_from(source.div_ceil(limit)).unwrap_or(u32::MAX)
    } else {
        1
    }
}

/// Resizes and normalizes `image` into the network input: `3·H·W` values,
/// CHW, channels R, G, B, for `input_size = (W, H)`, following the module's
/// preprocessing contract ([`ResizePlan::new`] gives the same geometry).
///
/// Errors for an empty image or input size, an input size above
/// [`MAX_NETWORK_INPUT_PIXELS`], or a non-finite or non-positive `norm`.
pub fn preprocess(
    image: &RgbImage,
    input_size: (u32, u32),
    norm: &Normalization,
) -> Result<Vec<f32>> {
    norm.check()?;
    let plan = ResizePlan::new(image.dimensions(), input_size)?;
    let boxed = box_average(image, &plan);
    let (w1, h1) = plan.intermediate_size();
    let (w, h) = plan.network;
    let rows = resize_rows(&boxed, w1 as usize, &taps(w1, w));
    let hwc = resize_columns(&rows, w as usize, &taps(h1, h));
    Ok(normalize_to_chw(&hwc, w as usize * h as usize, norm))
}

/// Box-averages `image` into the plan's intermediate image, HWC `f32` on the
/// 0–255 scale.
fn box_average(image: &RgbImage, plan: &ResizePlan) -> Vec<f32> {
    let (w1, h1) = plan.intermediate_size();
    box_average_by(image, plan.box_factor, (w1, h1))
}

/// `image` averaged over `kx × ky` blocks into `w1 × h1` pixels (the top-left
/// `kx·w1 × ky·h1` part is used; callers keep those within the image), HWC
/// `f32` on the 0–255 scale.
pub(crate) fn box_average_by(
    image: &RgbImage,
    (kx, ky): (u32, u32),
    (w1, h1): (u32, u32),
) -> Vec<f32> {
    let (kx, ky, w1, h1) = (kx.max(1) as usize, ky.max(1) as usize, w1 as usize, h1 as usize);
    let row_len = image.width() as usize * 3;
    let count = (kx * ky) as f32;
    let mut out = Vec::with_capacity(w1 * h1 * 3);
    let mut sums = vec![0u32; w1 * 3];
    for block_rows in image.as_raw().chunks_exact(row_len * ky).take(h1) {
        sums.iter_mut().for_each(|s| *s = 0);
        for row in block_rows.chunks_exact(row_len) {
            for (sum, block) in sums.chunks_exact_mut(3).zip(row.chunks_exact(3 * kx)) {
                for px in block.chunks_exact(3) {
                    for (s, &v) in sum.iter_mut().zip(px) {
                        *s += u32::from(v);
                    }
                }
            }
        }
        out.extend(sums.iter().map(|&s| s as f32 / count));
    }
    out
}

/// One output sample of a 1-D bilinear resize: `w0·I[i0] + w1·I[i1]`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Tap {
    i0: usize,
    i1: usize,
    w0: f32,
    w1: f32,
}

/// Half-pixel bilinear taps for resizing `input` samples to `output` samples
/// (PyTorch `align_corners=False`, no antialiasing). `input ≥ 1`.
fn taps(input: u32, output: u32) -> Vec<Tap> {
    let last = input.saturating_sub(1) as usize;
    let scale = f64::from(input) / f64::from(output);
    (0..output)
        .map(|j| {
            let u = ((f64::from(j) + 0.5) * scale - 0.5).max(0.0);
            let i0 = (u.floor() as usize).min(last);
            let i1 = (i0 + 1).min(last);
            let lambda = if i1 == i0 { 0.0 } else { (u - i0 as f64) as f32 };
            Tap { i0, i1, w0: 1.0 - lambda, w1: lambda }
        })
        .collect()
}

/// Resizes every row of an HWC image of `width` pixels per row to `taps.len()` pixels.
fn resize_rows(hwc: &[f32], width: usize, taps: &[Tap]) -> Vec<f32> {
    let mut out = Vec::with_capacity(hwc.len() / width.max(1) * taps.len());
    for row in hwc.chunks_exact(width * 3) {
        for t in taps {
            let a = row.get(3 * t.i0..3 * t.i0 + 3).unwrap_or(&[0.0; 3]);
            let b = row.get(3 * t.i1..3 * t.i1 + 3).unwrap_or(&[0.0; 3]);
            out.extend(a.iter().zip(b).map(|(&a, &b)| t.w0 * a + t.w1 * b));
        }
    }
    out
}

/// Resizes the columns of an HWC image of `width` pixels per row to `taps.len()` rows.
fn resize_columns(hwc: &[f32], width: usize, taps: &[Tap]) -> Vec<f32> {
    let row_len = width * 3;
    let mut out = Vec::with_capacity(row_len * taps.len());
    for t in taps {
        let a = hwc.get(t.i0 * row_len..(t.i0 + 1) * row_len).unwrap_or(&[]);
        let b = hwc.get(t.i1 * row_len..(t.i1 + 1) * row_len).unwrap_or(&[]);
        out.extend(a.iter().zip(b).map(|(&a, &b)| t.w0 * a + t.w1 * b));
    }
    out
}

/// HWC (0–255) → normalized CHW.
pub(crate) fn normalize_to_chw(hwc: &[f32], pixels: usize, norm: &Normalization) -> Vec<f32> {
    let mut out = Vec::with_capacity(3 * pixels);
    for c in 0..3 {
        let (mean, std) = (norm.mean[c], norm.std[c]);
        out.extend(hwc.iter().skip(c).step_by(3).map(|&v| (v / PIXEL_SCALE - mean) / std));
    }
    out
}

/// Names and shapes of a loaded network's input and outputs.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct ModelInfo {
    /// Name of the single input (e.g. `"image"`).
    pub input_name: String,
    /// The concrete input shape `[1, 3, H, W]` the plan was optimized for.
    pub input_shape: [usize; 4],
    /// The outputs, in the model's order.
    pub outputs: Vec<OutputInfo>,
}

impl ModelInfo {
    /// The output called `name`, if any.
    pub fn output(&self, name: &str) -> Option<&OutputInfo> {
        self.outputs.iter().find(|o| o.name == name)
    }
}

/// Name and concrete shape of one network output.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct OutputInfo {
    /// The ONNX output name (e.g. `"dense"`, `"global"`).
    pub name: String,
    /// Concrete shape, outermost axis first (e.g. `[1, D, H/4, W/4]`).
    pub shape: Vec<usize>,
}

/// One output tensor of [`Network::run`], converted to `f32`, C order.
#[derive(Clone, Debug, PartialEq)]
pub struct Output {
    /// The ONNX output name.
    pub name: String,
    /// Shape, outermost axis first.
    pub shape: Vec<usize>,
    /// `shape.iter().product()` values, last axis fastest.
    pub data: Vec<f32>,
}

/// The output called `name` among `outputs`, or a bad-input error naming
/// the outputs that exist (a model without the output a stage needs).
pub fn find_output<'a>(outputs: &'a [Output], name: &str) -> Result<&'a Output> {
    outputs.iter().find(|o| o.name == name).ok_or_else(|| {
        let names: Vec<&str> = outputs.iter().map(|o| o.name.as_str()).collect();
        Error::bad_input("network outputs", format!("no output {name:?}; the model has {names:?}"))
    })
}

/// An ONNX model optimized by tract for one concrete input size: one plan,
/// reused (and cheap to clone) for every image.
#[derive(Clone)]
pub struct Network {
    plan: Arc<TypedRunnableModel>,
    info: ModelInfo,
}

impl std::fmt::Debug for Network {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Network").field("info", &self.info).finish_non_exhaustive()
    }
}

impl Network {
    /// Loads an ONNX model from its bytes and optimizes it for one `f32`
    /// input of shape `[1, 3, H, W]`, `input_size = (W, H)` in pixels.
    ///
    /// The model must have exactly one input whose declared shape, where
    /// concrete, agrees with `[1, 3, H, W]` (symbolic dimensions are
    /// fixed here), and only concretely shaped outputs. Weights must be
    /// inside the file (ONNX external data is not read).
    ///
    /// Errors: [`Error::BadInput`] for bytes that are not a readable ONNX
    /// model or an input shape or size the model cannot take,
    /// [`Error::Unsupported`] for operators tract does not implement or a
    /// graph it cannot type or optimize, [`Error::LimitExceeded`] above
    /// [`MAX_MODEL_BYTES`] or [`MAX_NETWORK_INPUT_PIXELS`].
    pub fn from_onnx_bytes(bytes: &[u8], input_size: (u32, u32)) -> Result<Network> {
        check_network_size(input_size)?;
        let len = bytes.len() as u64;
        if len > MAX_MODEL_BYTES {
            return Err(Error::limit("ONNX model bytes", MAX_MODEL_BYTES, len));
        }
        guarded("loading ONNX model", || load_onnx(bytes, input_size))
    }

    /// Names and shapes of the input and outputs.
    pub fn info(&self) -> &ModelInfo {
        &self.info
    }

    /// The input size `(W, H)` in pixels the plan was optimized for.
    pub fn input_size(&self) -> (u32, u32) {
        let [_, _, h, w] = self.info.input_shape;
        (w as u32, h as u32)
    }

    /// Runs the plan on one NCHW `f32` input of `3·H·W` values (as made by
    /// [`preprocess`]) and returns every output in the model's order.
    ///
    /// Errors: [`Error::BadInput`] for an input of the wrong length;
    /// [`Error::Internal`] if tract fails or panics while running.
    pub fn run(&self, input: &[f32]) -> Result<Vec<Output>> {
        let shape = self.checked_input_shape(input)?;
        guarded("running network", || {
            let tensor = Tensor::from_shape(&shape, input)
                .map_err(|e| Error::internal("network input tensor", format!("{e:#}")))?;
            let results = self
                .plan
                .run(tvec!(tensor.into_tvalue()))
                .map_err(|e| Error::internal("running network", format!("{e:#}")))?;
            self.info
                .outputs
                .iter()
                .zip(results.iter())
                .map(|(info, value)| to_output(&info.name, value))
                .collect()
        })
    }

    /// The input shape, after checking that `input` has its `3·H·W` values.
    fn checked_input_shape(&self, input: &[f32]) -> Result<[usize; 4]> {
        let shape = self.info.input_shape;
        let expected: usize = shape.iter().product();
        if input.len() != expected {
            return Err(Error::bad_input(
                "network input",
                format!("{} values, the model takes {expected} ({shape:?})", input.len()),
            ));
        }
        Ok(shape)
    }
}

fn to_output(name: &str, value: &TValue) -> Result<Output> {
    let fail =
        |e: TractError| Error::internal(format!("network output {name:?}"), format!("{e:#}"));
    let tensor = value.cast_to::<f32>().map_err(fail)?;
    let view = tensor.to_plain_array_view::<f32>().map_err(fail)?;
    Ok(Output {
        name: name.to_owned(),
        shape: tensor.shape().to_vec(),
        data: view.iter().copied().collect(),
    })
}

/// The time one kind of operator took in [`Network::profile`].
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct OpTime {
    /// tract's name of the operator (after its optimization: `OptMatMul`,
    /// `Softmax`, an element-wise op's own name, …).
    pub op: String,
    /// Nodes of the plan with this operator.
    pub nodes: usize,
    /// Milliseconds per pass, summed over those nodes, averaged over the runs.
    pub ms: f64,
}

impl Network {
    /// Runs the plan `runs` times (at least once) on `input`, timing each
    /// node by `now_ms` (any clock in milliseconds: the host's in a
    /// browser), and returns the time per kind of operator, the slowest
    /// first (ties by name). The clock reads add a little to every node;
    /// [`Network::run`] is the figure for a pass.
    ///
    /// # Errors
    /// Those of [`Network::run`].
    pub fn profile(
        &self,
        input: &[f32],
        runs: usize,
        now_ms: &dyn Fn() -> f64,
    ) -> Result<Vec<OpTime>> {
        let shape = self.checked_input_shape(input)?;
        let runs = runs.max(1);
        // Per operator: nodes evaluated (each node once a pass) and milliseconds.
        let mut per_op: std::collections::BTreeMap<String, (usize, f64)> = Default::default();
        guarded("profiling network", || {
            let fail = |e: TractError| Error::internal("profiling network", format!("{e:#}"));
            let mut state = TypedSimpleState::new(&self.plan).map_err(fail)?;
            for _ in 0..runs {
                let tensor = Tensor::from_shape(&shape, input).map_err(fail)?;
                state
                    .run_plan_with_eval(
                        tvec!(tensor.into_tvalue()),
                        |ctx, op_state, node, inputs| {
                            let t = now_ms();
                            let out =
                                tract_onnx::tract_core::plan::eval(ctx, op_state, node, inputs);
                            let entry = per_op.entry(node.op().name().to_string()).or_default();
                            entry.0 += 1;
                            entry.1 += now_ms() - t;
                            out
                        },
                    )
                    .map_err(fail)?;
            }
            Ok(())
        })?;
        let mut out: Vec<OpTime> = per_op
            .into_iter()
            .map(|(op, (evals, ms))| OpTime { op, nodes: evals / runs, ms: ms / runs as f64 })
            .collect();
        out.sort_by(|a, b| b.ms.total_cmp(&a.ms).then_with(|| a.op.cmp(&b.op)));
        Ok(out)
    }
}

/// Runs `f`, turning a panic inside tract into [`Error::Internal`].
fn guarded<T>(what: &str, f: impl FnOnce() -> Result<T>) -> Result<T> {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or_else(|payload| {
        let message = payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown panic".to_owned());
        Err(Error::internal(what, format!("tract panicked: {message}")))
    })
}

fn load_onnx(bytes: &[u8], (w, h): (u32, u32)) -> Result<Network> {
    let model = parse_onnx(bytes)?;
    let shape = [1usize, 3, h as usize, w as usize];
    let input_name = single_input(&model, &shape)?;
    let output_names = output_names(&model)?;
    let (plan, outputs) = plan_for(model, shape, output_names)?;
    Ok(Network { plan, info: ModelInfo { input_name, input_shape: shape, outputs } })
}

/// The ONNX graph of `bytes`, refused when tract does not implement one of its operators.
fn parse_onnx(bytes: &[u8]) -> Result<InferenceModel> {
    let onnx = tract_onnx::onnx();
    let proto = onnx.proto_model_for_read(&mut &bytes[..]).map_err(|e| {
        Error::bad_input("ONNX model", format!("not a readable ONNX protobuf: {e:#}"))
    })?;
    let model = onnx
        .model_for_proto_model(&proto)
        .map_err(|e| Error::bad_input("ONNX model", format!("not a valid ONNX graph: {e:#}")))?;
    drop(proto);

    let unknown: Vec<String> = model
        .nodes()
        .iter()
        .filter(|n| n.op_is::<UnimplementedOp>())
        .map(|n| format!("{} (node {:?})", n.op().name(), n.name))
        .collect();
    if !unknown.is_empty() {
        return Err(Error::unsupported(
            "ONNX model",
            format!("operators tract does not implement: {}", unknown.join(", ")),
        ));
    }
    Ok(model)
}

/// The name of the model's one image input, checked against `shape`.
fn single_input(model: &InferenceModel, shape: &[usize; 4]) -> Result<String> {
    let inputs = model
        .input_outlets()
        .map_err(|e| Error::bad_input("ONNX model inputs", format!("{e:#}")))?;
    let [input] = inputs else {
        return Err(Error::unsupported(
            "ONNX model inputs",
            format!("{} inputs; skyloc runs models with exactly one image input", inputs.len()),
        ));
    };
    let input_name = model.node(input.node).name.clone();
    check_input_fact(
        model
            .outlet_fact(*input)
            .map_err(|e| Error::bad_input("ONNX model input", format!("{e:#}")))?,
        &input_name,
        shape,
    )?;
    Ok(input_name)
}

/// The model's output names (labels, else node names); at least one.
fn output_names(model: &InferenceModel) -> Result<Vec<String>> {
    let output_names: Vec<String> = model
        .output_outlets()
        .map_err(|e| Error::bad_input("ONNX model outputs", format!("{e:#}")))?
        .iter()
        .map(|o| {
            model
                .outlet_label(*o)
                .map(str::to_owned)
                .unwrap_or_else(|| model.node(o.node).name.clone())
        })
        .collect();
    if output_names.is_empty() {
        return Err(Error::bad_input("ONNX model outputs", "the model has no outputs"));
    }
    Ok(output_names)
}

/// The optimized, runnable plan for one concrete input `shape`, and its outputs' shapes.
fn plan_for(
    model: InferenceModel,
    shape: [usize; 4],
    output_names: Vec<String>,
) -> Result<(Arc<TypedRunnableModel>, Vec<OutputInfo>)> {
    let cannot = |stage: &str, e: TractError| {
        Error::unsupported(
            "ONNX model",
            format!("tract cannot {stage} the graph for input {shape:?}: {e:#}"),
        )
    };
    let typed = model
        .with_input_fact(0, f32::fact(shape).into())
        .map_err(|e| cannot("set the input of", e))?
        .into_optimized()
        .map_err(|e| cannot("type and optimize", e))?;
    let mut outputs = Vec::with_capacity(output_names.len());
    for (ix, name) in output_names.into_iter().enumerate() {
        let fact = typed.output_fact(ix).map_err(|e| cannot("read the outputs of", e))?;
        let shape = fact.shape.as_concrete().map(<[usize]>::to_vec).ok_or_else(|| {
            Error::unsupported(
                format!("ONNX model output {name:?}"),
                format!("shape {:?} is not concrete for a concrete input", fact.shape),
            )
        })?;
        outputs.push(OutputInfo { name, shape });
    }
    let plan = typed.into_runnable().map_err(|e| cannot("plan", e))?;
    Ok((plan, outputs))
}

/// Checks the model's declared input fact against the requested `[1, 3, H, W]` f32 input.
fn check_input_fact(fact: &InferenceFact, name: &str, shape: &[usize; 4]) -> Result<()> {
    let what = || format!("ONNX model input {name:?}");
    if let Some(dt) = fact.datum_type.concretize() {
        if dt != f32::datum_type() {
            return Err(Error::unsupported(
                what(),
                format!("element type {dt:?}; skyloc feeds f32"),
            ));
        }
    }
    let declared: Vec<Option<i64>> =
        fact.shape.dims().map(|d| d.concretize().and_then(|d| d.as_i64())).collect();
    let rank_ok = if fact.shape.is_open() { declared.len() <= 4 } else { declared.len() == 4 };
    let dims_ok = declared
        .iter()
        .zip(shape.iter())
        .all(|(d, &want)| d.is_none_or(|d| usize::try_from(d).is_ok_and(|d| d == want)));
    if !rank_ok || !dims_ok {
        let show: Vec<String> =
            declared.iter().map(|d| d.map_or_else(|| "?".to_owned(), |d| d.to_string())).collect();
        return Err(Error::bad_input(
            what(),
            format!("declared shape [{}] does not accept {shape:?} (N, C, H, W)", show.join(", ")),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ErrorKind;

    const TINY: &[u8] = include_bytes!("../../tests/fixtures/tiny_conv_relu.onnx");
    const TINY_12X16: &[u8] = include_bytes!("../../tests/fixtures/tiny_conv_relu_12x16.onnx");
    const UNKNOWN_OP: &[u8] = include_bytes!("../../tests/fixtures/tiny_unknown_op.onnx");

    /// The fixture's weights (tests/fixtures/make_tiny_onnx.py).
    fn weight(o: usize, c: usize, ky: usize, kx: usize) -> f64 {
        (((o * 27 + c * 9 + ky * 3 + kx) % 7) as f64 - 3.0) / 4.0
    }

    fn bias(o: usize) -> f64 {
        (o as f64 - 4.0) / 8.0
    }

    /// Relu(Conv 3→8, 3×3, zero padding 1) computed directly, CHW.
    fn hand_conv_relu(input: &[f32], h: usize, w: usize) -> Vec<f64> {
        let mut out = vec![0.0; 8 * h * w];
        for o in 0..8 {
            for y in 0..h {
                for x in 0..w {
                    let mut acc = bias(o);
                    for c in 0..3 {
                        for ky in 0..3 {
                            for kx in 0..3 {
                                let (sy, sx) = (y as i64 + ky as i64 - 1, x as i64 + kx as i64 - 1);
                                if sy >= 0 && sx >= 0 && (sy as usize) < h && (sx as usize) < w {
                                    let v = input[(c * h + sy as usize) * w + sx as usize];
                                    acc += weight(o, c, ky, kx) * f64::from(v);
                                }
                            }
                        }
                    }
                    out[(o * h + y) * w + x] = acc.max(0.0);
                }
            }
        }
        out
    }

    fn test_input(h: usize, w: usize) -> Vec<f32> {
        (0..3 * h * w).map(|i| (((i * 37 + 11) % 23) as f32 - 11.0) / 8.0).collect()
    }

    #[test]
    fn tiny_model_matches_hand_computed_convolution() {
        let (w, h) = (7usize, 5usize);
        let net = Network::from_onnx_bytes(TINY, (w as u32, h as u32)).unwrap();
        let input = test_input(h, w);
        let outputs = net.run(&input).unwrap();
        let expected = hand_conv_relu(&input, h, w);

        let dense = find_output(&outputs, "dense").unwrap();
        assert_eq!(dense.shape, vec![1, 8, h, w]);
        let max_diff = dense
            .data
            .iter()
            .zip(&expected)
            .map(|(&a, &b)| (f64::from(a) - b).abs())
            .fold(0.0, f64::max);
        assert!(max_diff < 1e-5, "dense max |diff| = {max_diff}");
        assert!(expected.contains(&0.0) && expected.iter().any(|&v| v > 1.0), "Relu exercised");

        let global = find_output(&outputs, "global").unwrap();
        assert_eq!(global.shape, vec![1, 8, 1, 1]);
        for o in 0..8 {
            let mean = expected[o * h * w..(o + 1) * h * w].iter().sum::<f64>() / (h * w) as f64;
            assert!((f64::from(global.data[o]) - mean).abs() < 1e-5, "global[{o}]");
        }
    }

    #[test]
    fn profile_times_every_evaluated_node_once_per_run() {
        let (w, h) = (7usize, 5usize);
        let net = Network::from_onnx_bytes(TINY, (w as u32, h as u32)).unwrap();
        // A clock that ticks 1 ms per read: each timed node takes exactly 1 ms.
        let ticks = std::cell::Cell::new(0.0);
        let clock = || {
            ticks.set(ticks.get() + 1.0);
            ticks.get()
        };
        let ops = net.profile(&test_input(h, w), 3, &clock).unwrap();
        assert!(!ops.is_empty());
        for op in &ops {
            assert_eq!(op.ms, op.nodes as f64, "{op:?}");
        }
        let timed: usize = ops.iter().map(|o| o.nodes).sum();
        assert_eq!(ticks.get(), (2 * 3 * timed) as f64, "two reads per node and run");
        assert!(ops.windows(2).all(|p| p[0].ms >= p[1].ms), "slowest first");
        assert_eq!(net.profile(&[0.0; 3], 1, &clock).unwrap_err().kind(), ErrorKind::BadInput);
    }

    #[test]
    fn model_info_names_concrete_shapes() {
        let net = Network::from_onnx_bytes(TINY, (16, 12)).unwrap();
        let info = net.info();
        assert_eq!(info.input_name, "image");
        assert_eq!(info.input_shape, [1, 3, 12, 16]);
        assert_eq!(net.input_size(), (16, 12));
        let names: Vec<&str> = info.outputs.iter().map(|o| o.name.as_str()).collect();
        assert_eq!(names, ["dense", "global"]);
        assert_eq!(info.output("dense").unwrap().shape, vec![1, 8, 12, 16]);
        assert_eq!(info.output("global").unwrap().shape, vec![1, 8, 1, 1]);
        assert!(info.output("nope").is_none());
    }

    #[test]
    fn plan_is_reused_and_deterministic() {
        let net = Network::from_onnx_bytes(TINY, (9, 4)).unwrap();
        let a = net.run(&test_input(4, 9)).unwrap();
        let other: Vec<f32> = test_input(4, 9).iter().map(|v| -v).collect();
        let b = net.run(&other).unwrap();
        let c = net.clone().run(&test_input(4, 9)).unwrap();
        assert_eq!(a, c);
        assert_ne!(a, b);
    }

    #[test]
    fn fixed_shape_model_accepts_its_size_and_names_the_mismatch() {
        assert!(Network::from_onnx_bytes(TINY_12X16, (16, 12)).is_ok());
        let err = Network::from_onnx_bytes(TINY_12X16, (224, 224)).unwrap_err();
        assert_eq!(err.kind(), ErrorKind::BadInput, "{err}");
        let text = err.to_string();
        assert!(text.contains("[1, 3, 12, 16]") && text.contains("[1, 3, 224, 224]"), "{text}");
    }

    #[test]
    fn wrong_input_length_is_bad_input() {
        let net = Network::from_onnx_bytes(TINY, (4, 4)).unwrap();
        for len in [0, 47, 49, 3 * 16 * 2] {
            let err = net.run(&vec![0.0; len]).unwrap_err();
            assert_eq!(err.kind(), ErrorKind::BadInput, "{err}");
        }
    }

    #[test]
    fn unknown_operator_is_unsupported_and_named() {
        let err = Network::from_onnx_bytes(UNKNOWN_OP, (4, 4)).unwrap_err();
        assert_eq!(err.kind(), ErrorKind::Unsupported, "{err}");
        assert!(err.to_string().contains("SkylocNoSuchOp"), "{err}");
    }

    #[test]
    fn garbage_and_empty_bytes_are_bad_input() {
        for bytes in [&b""[..], b"not an onnx model at all", &[0xff; 64], &TINY[..TINY.len() / 2]] {
            let err = Network::from_onnx_bytes(bytes, (8, 8)).unwrap_err();
            assert_eq!(err.kind(), ErrorKind::BadInput, "{err}");
        }
    }

    #[test]
    fn every_truncation_and_byte_flip_errors_without_panicking() {
        let check = |bytes: &[u8], what: &str| {
            if let Err(e) = Network::from_onnx_bytes(bytes, (6, 5)) {
                assert_ne!(e.kind(), ErrorKind::Internal, "{what}: {e}");
            }
        };
        for len in 0..TINY.len() {
            check(&TINY[..len], &format!("truncated to {len}"));
        }
        for i in (0..TINY.len()).step_by(3) {
            let mut bytes = TINY.to_vec();
            bytes[i] ^= 0xa5;
            check(&bytes, &format!("byte {i} flipped"));
        }
    }

    #[test]
    fn bad_sizes_are_rejected_before_loading() {
        assert_eq!(Network::from_onnx_bytes(TINY, (0, 8)).unwrap_err().kind(), ErrorKind::BadInput);
        assert_eq!(
            Network::from_onnx_bytes(TINY, (4096, 4096)).unwrap_err().kind(),
            ErrorKind::Limits
        );
    }

    fn normalized(v: f32, c: usize) -> f32 {
        (v / PIXEL_SCALE - SPEC_MEAN_RGB[c]) / SPEC_STD_RGB[c]
    }

    fn channel(data: &[f32], (w, h): (u32, u32), c: usize) -> &[f32] {
        let n = (w * h) as usize;
        &data[c * n..(c + 1) * n]
    }

    #[test]
    fn default_normalization_is_the_spec() {
        let n = Normalization::default();
        assert_eq!(n.mean, [0.559, 0.573, 0.555]);
        assert_eq!(n.std, [0.185, 0.172, 0.176]);
    }

    #[test]
    fn constant_image_gives_constant_normalized_values() {
        let rgb = [100u8, 150, 200];
        for (src, dst) in [((37, 23), (16, 12)), ((4000, 3000), (224, 224)), ((5, 3), (224, 224))] {
            let img = RgbImage::from_pixel(src.0, src.1, image::Rgb(rgb));
            let x = preprocess(&img, dst, &Normalization::default()).unwrap();
            assert_eq!(x.len(), 3 * (dst.0 * dst.1) as usize);
            for (c, &v) in rgb.iter().enumerate() {
                let want = normalized(f32::from(v), c);
                let worst =
                    channel(&x, dst, c).iter().map(|v| (v - want).abs()).fold(0.0, f32::max);
                assert!(worst < 1e-5, "{src:?}→{dst:?} channel {c}: {worst}");
            }
        }
    }

    #[test]
    fn channels_are_rgb_in_chw_order() {
        let img = RgbImage::from_pixel(3, 2, image::Rgb([255, 0, 0]));
        let norm = Normalization { mean: [0.0; 3], std: [1.0; 3] };
        let x = preprocess(&img, (3, 2), &norm).unwrap();
        assert_eq!(x, [[1.0f32; 6], [0.0; 6], [0.0; 6]].concat());
    }

    #[test]
    fn upscaling_uses_half_pixel_bilinear_with_edge_clamping() {
        // One row [0, 100] to 4 samples: u = -0.25, 0.25, 0.75, 1.25 → 0, 25, 75, 100.
        let img = RgbImage::from_fn(2, 1, |x, _| image::Rgb([(100 * x) as u8; 3]));
        let norm = Normalization { mean: [0.0; 3], std: [1.0; 3] };
        let x = preprocess(&img, (4, 1), &norm).unwrap();
        let got: Vec<f32> = channel(&x, (4, 1), 0).iter().map(|v| v * 255.0).collect();
        for (g, want) in got.iter().zip([0.0, 25.0, 75.0, 100.0]) {
            assert!((g - want).abs() < 1e-4, "{got:?}");
        }
    }

    #[test]
    fn linear_gradient_is_reproduced_exactly_in_the_interior() {
        // I(x, y) = 2x + y on 100 × 60; to 40 × 24 (kx = ceil(100/80) = 2, ky = ceil(60/48) = 2).
        let img = RgbImage::from_fn(100, 60, |x, y| {
            image::Rgb([(2 * x + y) as u8, (x + 2 * y) as u8, 7])
        });
        let dst = (40, 24);
        let plan = ResizePlan::new((100, 60), dst).unwrap();
        assert_eq!(plan.box_factor, (2, 2));
        assert_eq!(plan.used_source_size(), (100, 60));
        let norm = Normalization { mean: [0.0; 3], std: [1.0; 3] };
        let x = preprocess(&img, dst, &norm).unwrap();
        let r = channel(&x, dst, 0);
        let g = channel(&x, dst, 1);
        for j in 1..dst.1 as usize - 1 {
            for i in 1..dst.0 as usize - 1 {
                let (sx, sy) = plan.to_source(i as f64, j as f64);
                let k = j * dst.0 as usize + i;
                assert!((f64::from(r[k]) * 255.0 - (2.0 * sx + sy)).abs() < 1e-3, "R at {i},{j}");
                assert!((f64::from(g[k]) * 255.0 - (sx + 2.0 * sy)).abs() < 1e-3, "G at {i},{j}");
            }
        }
    }

    #[test]
    fn integer_box_then_exact_half_is_the_block_mean() {
        // 8 × 8 → 2 × 2: box 2 (8 > 4) to 4 × 4, then bilinear ×½ averages pairs: 4 × 4 block means.
        let img =
            RgbImage::from_fn(8, 8, |x, y| image::Rgb([(x * 8 + y * 3) as u8, (x * y) as u8, 0]));
        let norm = Normalization { mean: [0.0; 3], std: [1.0; 3] };
        let x = preprocess(&img, (2, 2), &norm).unwrap();
        for c in 0..2 {
            for (k, got) in channel(&x, (2, 2), c).iter().enumerate() {
                let (bx, by) = (k as u32 % 2, k as u32 / 2);
                let mut sum = 0.0;
                for y in 4 * by..4 * by + 4 {
                    for xx in 4 * bx..4 * bx + 4 {
                        sum += f64::from(img.get_pixel(xx, y).0[c]);
                    }
                }
                assert!((f64::from(*got) * 255.0 - sum / 16.0).abs() < 1e-3, "c{c} block {k}");
            }
        }
    }

    #[test]
    fn resize_plan_for_a_drone_photo() {
        let plan = ResizePlan::new((4000, 3000), (224, 224)).unwrap();
        assert_eq!(plan.box_factor, (9, 7));
        assert_eq!(plan.intermediate_size(), (444, 428));
        assert_eq!(plan.used_source_size(), (3996, 2996));
        assert!(plan.intermediate_size().0 <= 2 * 224 && plan.intermediate_size().1 <= 2 * 224);
        assert_eq!(plan.to_source(-0.5, -0.5), (-0.5, -0.5));
        let (x, y) = plan.to_source(223.5, 223.5);
        assert!((x - 3995.5).abs() < 1e-9 && (y - 2995.5).abs() < 1e-9);
        let (u, v) = plan.to_network(1234.25, 987.5);
        let (x, y) = plan.to_source(u, v);
        assert!((x - 1234.25).abs() < 1e-9 && (y - 987.5).abs() < 1e-9);
        assert_eq!(ResizePlan::new((448, 100), (224, 224)).unwrap().box_factor, (1, 1));
        assert_eq!(ResizePlan::new((449, 100), (224, 224)).unwrap().box_factor, (2, 1));
    }

    #[test]
    fn empty_or_oversized_inputs_are_errors() {
        let norm = Normalization::default();
        let empty = RgbImage::new(0, 5);
        assert_eq!(preprocess(&empty, (4, 4), &norm).unwrap_err().kind(), ErrorKind::BadInput);
        let img = RgbImage::new(4, 4);
        assert_eq!(preprocess(&img, (0, 4), &norm).unwrap_err().kind(), ErrorKind::BadInput);
        assert_eq!(preprocess(&img, (4096, 4096), &norm).unwrap_err().kind(), ErrorKind::Limits);
        let bad = Normalization { mean: [0.5; 3], std: [0.2, 0.0, 0.2] };
        assert_eq!(preprocess(&img, (4, 4), &bad).unwrap_err().kind(), ErrorKind::BadInput);
        assert!(preprocess(&RgbImage::new(1, 1), (224, 224), &norm).is_ok());
    }

    #[test]
    fn taps_follow_torch_align_corners_false() {
        let t = taps(10, 4);
        // scale 2.5: u = 0.75, 3.25, 5.75, 8.25.
        let want = [(0, 1, 0.75), (3, 4, 0.25), (5, 6, 0.75), (8, 9, 0.25)];
        for (t, (i0, i1, l)) in t.iter().zip(want) {
            assert_eq!((t.i0, t.i1), (i0, i1));
            assert!((t.w1 - l).abs() < 1e-6 && (t.w0 + t.w1 - 1.0).abs() < 1e-6);
        }
        assert_eq!(taps(1, 3), vec![Tap { i0: 0, i1: 0, w0: 1.0, w1: 0.0 }; 3]);
    }
}
