//! Rewrites a region bundle through a candidate compact coding, so that the
//! coding's effect on localization is measured (`skyloc eval` on the output)
//! before it becomes part of the format. Used by `scripts/compact-study.sh`.
//!
//! ```text
//! recode_bundle IN.skyb OUT.skyb [--descriptors CODING] [--global f16] [--map-quality Q]
//! ```
//!
//! Descriptor codings, each encoded then decoded here and stored back as the
//! format's `i8` (that last rounding, ≤ 0.5/127 a value, is the baseline's own):
//! - `i8`: unchanged, the format's coding (`round(127·d)`), D bytes a keypoint;
//! - `q4`: 16 levels between the row's minimum and maximum, D/2 + 4 bytes
//!   (two f16 bounds);
//! - `pcaK`: the bundle's principal axes (fitted on its own descriptors), K
//!   coefficients as i8 with one scale per axis, K bytes;
//! - `pqM`: product quantization, M sub-vectors of D/M values, 256 k-means
//!   centroids each (fitted on the bundle's descriptors), M bytes.
//!
//! `--global f16` stores the global descriptors in half precision (a coding
//! the format has); `--map-quality Q` re-encodes each map JPEG at quality Q
//! (from the stored JPEG, so it overstates the loss of encoding the tile once)
//! and reports its PSNR against the stored image.
//!
//! Prints one JSON object: the coded bytes a keypoint, the per-bundle
//! parameter bytes, the bytes a tile would take in a bundle of that coding, and
//! the descriptors' mean cosine to the originals.

use nalgebra::{DMatrix, SymmetricEigen};
use skyloc::region::bundle::v2::RECORD_BYTES;
use skyloc::region::bundle::{
    Bundle, BundleLimits, BundleWriter, GlobalCoding, TileFeatures, TileInput,
};
use skyloc::rng::SplitMix64;
use std::path::Path;

/// Bytes a keypoint's position and score take (two f32 and one f32).
const POSITION_SCORE_BYTES: usize = 12;
/// Centroids a product-quantization sub-vector is coded to (one byte).
const PQ_CENTROIDS: usize = 256;
/// Lloyd iterations of the product-quantization k-means.
const PQ_ITERATIONS: usize = 15;
/// Descriptors sampled to fit PCA and the k-means (all of them when fewer).
const FIT_SAMPLE: usize = 65_536;
/// Seed of the sample and of the k-means initialization.
const SEED: u64 = 0x5eed_c0de;

type Res<T> = Result<T, Box<dyn std::error::Error>>;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Coding {
    I8,
    Q4,
    Pca(usize),
    Pq(usize),
}

impl Coding {
    fn parse(s: &str) -> Res<Coding> {
        let number = |p: &str| -> Res<usize> { Ok(s[p.len()..].parse()?) };
        match s {
            "i8" => Ok(Coding::I8),
            "q4" => Ok(Coding::Q4),
            _ if s.starts_with("pca") => Ok(Coding::Pca(number("pca")?)),
            _ if s.starts_with("pq") => Ok(Coding::Pq(number("pq")?)),
            _ => Err(format!("unknown coding {s}: i8, q4, pcaK or pqM").into()),
        }
    }

    fn bytes_per_keypoint(self, d: usize) -> usize {
        match self {
            Coding::I8 => d,
            Coding::Q4 => d.div_ceil(2) + 4,
            Coding::Pca(k) => k,
            Coding::Pq(m) => m,
        }
    }
}

/// A fitted coder: encodes then decodes one descriptor.
enum Coder {
    Identity,
    Q4,
    Pca { mean: Vec<f32>, axes: Vec<Vec<f32>>, scales: Vec<f32> },
    Pq { sub: usize, codebooks: Vec<Vec<Vec<f32>>> },
}

impl Coder {
    fn fit(coding: Coding, sample: &[Vec<f32>], d: usize) -> Res<Coder> {
        Ok(match coding {
            Coding::I8 => Coder::Identity,
            Coding::Q4 => Coder::Q4,
            Coding::Pca(k) if k == 0 || k > d => return Err(format!("pca{k}: 1 to {d}").into()),
            Coding::Pca(k) => fit_pca(sample, d, k),
            Coding::Pq(m) if m == 0 || !d.is_multiple_of(m) => {
                return Err(format!("pq{m}: M must divide {d}").into())
            }
            Coding::Pq(m) => fit_pq(sample, d / m),
        })
    }

    /// Per-bundle parameter bytes (f32 values).
    fn parameter_bytes(&self) -> usize {
        match self {
            Coder::Identity | Coder::Q4 => 0,
            Coder::Pca { mean, axes, scales } => {
                4 * (mean.len() + axes.iter().map(Vec::len).sum::<usize>() + scales.len())
            }
            Coder::Pq { codebooks, .. } => {
                4 * codebooks.iter().flatten().map(Vec::len).sum::<usize>()
            }
        }
    }

    fn round_trip(&self, v: &[f32]) -> Vec<f32> {
        let out = match self {
            Coder::Identity => v.to_vec(),
            Coder::Q4 => q4(v),
            Coder::Pca { mean, axes, scales } => pca_round_trip(v, mean, axes, scales),
            Coder::Pq { sub, codebooks } => v
                .chunks(*sub)
                .zip(codebooks)
                .flat_map(|(part, book)| book[nearest(part, book)].clone())
                .collect(),
        };
        unit(out)
    }
}

fn unit(mut v: Vec<f32>) -> Vec<f32> {
    let n = v.iter().map(|x| x * x).sum::<f32>().sqrt();
    if n > 0.0 {
        v.iter_mut().for_each(|x| *x /= n);
    } else {
        v[0] = 1.0;
    }
    v
}

fn f16(x: f32) -> f32 {
    half::f16::from_f32(x).to_f32()
}

fn q4(v: &[f32]) -> Vec<f32> {
    let lo = f16(v.iter().copied().fold(f32::INFINITY, f32::min));
    let hi = f16(v.iter().copied().fold(f32::NEG_INFINITY, f32::max));
    let step = (hi - lo) / 15.0;
    if step <= 0.0 {
        return vec![lo; v.len()];
    }
    v.iter().map(|&x| lo + ((x - lo) / step).round().clamp(0.0, 15.0) * step).collect()
}

fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn fit_pca(sample: &[Vec<f32>], d: usize, k: usize) -> Coder {
    let n = sample.len() as f64;
    let mut mean = vec![0f64; d];
    for v in sample {
        mean.iter_mut().zip(v).for_each(|(m, &x)| *m += f64::from(x) / n);
    }
    let mut cov = DMatrix::<f64>::zeros(d, d);
    for v in sample {
        let c: Vec<f64> = v.iter().zip(&mean).map(|(&x, m)| f64::from(x) - m).collect();
        for i in 0..d {
            for j in i..d {
                cov[(i, j)] += c[i] * c[j] / n;
            }
        }
    }
    cov.fill_lower_triangle_with_upper_triangle();
    let eig = SymmetricEigen::new(cov);
    let mut order: Vec<usize> = (0..d).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let mean: Vec<f32> = mean.iter().map(|&m| m as f32).collect();
    let axes: Vec<Vec<f32>> = order[..k]
        .iter()
        .map(|&c| eig.eigenvectors.column(c).iter().map(|&x| x as f32).collect())
        .collect();
    let scales = axes
        .iter()
        .map(|a| {
            let max = sample
                .iter()
                .map(|v| {
                    let c: Vec<f32> = v.iter().zip(&mean).map(|(x, m)| x - m).collect();
                    dot(&c, a).abs()
                })
                .fold(0f32, f32::max);
            (max / 127.0).max(f32::MIN_POSITIVE)
        })
        .collect();
    Coder::Pca { mean, axes, scales }
}

fn pca_round_trip(v: &[f32], mean: &[f32], axes: &[Vec<f32>], scales: &[f32]) -> Vec<f32> {
    let c: Vec<f32> = v.iter().zip(mean).map(|(x, m)| x - m).collect();
    let mut out = mean.to_vec();
    for (a, &s) in axes.iter().zip(scales) {
        let q = (dot(&c, a) / s).round().clamp(-127.0, 127.0) * s;
        out.iter_mut().zip(a).for_each(|(o, &x)| *o += q * x);
    }
    out
}

fn sq_dist(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

fn nearest(v: &[f32], book: &[Vec<f32>]) -> usize {
    let mut best = (f32::INFINITY, 0);
    for (i, c) in book.iter().enumerate() {
        let e = sq_dist(v, c);
        if e < best.0 {
            best = (e, i);
        }
    }
    best.1
}

fn fit_pq(sample: &[Vec<f32>], sub: usize) -> Coder {
    let d = sample[0].len();
    let codebooks = (0..d / sub)
        .map(|s| {
            let parts: Vec<&[f32]> = sample.iter().map(|v| &v[s * sub..(s + 1) * sub]).collect();
            kmeans(&parts, SEED ^ s as u64)
        })
        .collect();
    Coder::Pq { sub, codebooks }
}

/// Lloyd's k-means, initialized on distinct sampled points; an emptied
/// centroid keeps its place.
fn kmeans(points: &[&[f32]], seed: u64) -> Vec<Vec<f32>> {
    let k = PQ_CENTROIDS.min(points.len());
    let mut rng = SplitMix64::new(seed);
    let mut pick = vec![0usize; k];
    rng.distinct_indices(points.len(), &mut pick);
    let mut centroids: Vec<Vec<f32>> = pick.iter().map(|&i| points[i].to_vec()).collect();
    for _ in 0..PQ_ITERATIONS {
        let mut sums = vec![vec![0f64; points[0].len()]; k];
        let mut counts = vec![0usize; k];
        for p in points {
            let c = nearest(p, &centroids);
            counts[c] += 1;
            sums[c].iter_mut().zip(p.iter()).for_each(|(s, &x)| *s += f64::from(x));
        }
        for ((c, s), &n) in centroids.iter_mut().zip(&sums).zip(&counts) {
            if n > 0 {
                c.iter_mut().zip(s).for_each(|(c, &s)| *c = (s / n as f64) as f32);
            }
        }
    }
    centroids
}

struct Args {
    input: String,
    output: String,
    coding: Coding,
    coding_name: String,
    global: GlobalCoding,
    map_quality: Option<u8>,
}

fn parse_args() -> Res<Args> {
    let usage =
        "usage: recode_bundle IN OUT [--descriptors CODING] [--global f16] [--map-quality Q]";
    let mut it = std::env::args().skip(1);
    let (Some(input), Some(output)) = (it.next(), it.next()) else {
        return Err(usage.into());
    };
    let mut args = Args {
        input,
        output,
        coding: Coding::I8,
        coding_name: "i8".into(),
        global: GlobalCoding::F32,
        map_quality: None,
    };
    while let Some(flag) = it.next() {
        let value = it.next().ok_or(usage)?;
        match flag.as_str() {
            "--descriptors" => {
                args.coding = Coding::parse(&value)?;
                args.coding_name = value;
            }
            "--global" => {
                args.global = match value.as_str() {
                    "f32" => GlobalCoding::F32,
                    "f16" => GlobalCoding::F16,
                    _ => return Err("--global: f32 or f16".into()),
                }
            }
            "--map-quality" => args.map_quality = Some(value.parse()?),
            _ => return Err(usage.into()),
        }
    }
    Ok(args)
}

fn rows(f: &TileFeatures, d: usize) -> impl Iterator<Item = &[f32]> {
    f.descriptors.chunks_exact(d)
}

fn sample_descriptors(features: &[std::sync::Arc<TileFeatures>], d: usize) -> Vec<Vec<f32>> {
    let all: Vec<&[f32]> = features.iter().flat_map(|f| rows(f, d)).collect();
    if all.len() <= FIT_SAMPLE {
        return all.iter().map(|r| r.to_vec()).collect();
    }
    let mut pick = vec![0usize; FIT_SAMPLE];
    SplitMix64::new(SEED).distinct_indices(all.len(), &mut pick);
    pick.iter().map(|&i| all[i].to_vec()).collect()
}

/// The JPEG re-encoded at `quality`, and its squared error summed over
/// the stored image's values (with their count).
fn recode_jpeg(bytes: &[u8], quality: u8) -> Res<(Vec<u8>, f64, usize)> {
    let img = image::load_from_memory(bytes)?.to_rgb8();
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, quality).encode_image(&img)?;
    let back = image::load_from_memory(&out)?.to_rgb8();
    let sse = img
        .as_raw()
        .iter()
        .zip(back.as_raw())
        .map(|(&a, &b)| (f64::from(a) - f64::from(b)).powi(2))
        .sum();
    Ok((out, sse, img.as_raw().len()))
}

/// Peak signal-to-noise ratio of 8-bit values with mean squared error `mse`.
fn psnr_db(mse: f64) -> f64 {
    10.0 * (255f64.powi(2) / mse).log10()
}

fn main() -> Res<()> {
    let args = parse_args()?;
    let bundle = Bundle::open_path(Path::new(&args.input), &BundleLimits::default())?;
    let d = bundle.model().descriptor_dim;
    let features: Vec<_> =
        (0..bundle.len()).map(|i| bundle.features(i)).collect::<Result<_, _>>()?;
    let coder = Coder::fit(args.coding, &sample_descriptors(&features, d), d)?;

    let sink = std::io::BufWriter::new(std::fs::File::create(&args.output)?);
    let mut w =
        BundleWriter::new(sink, bundle.model(), bundle.tiling())?.global_coding(args.global);
    let (mut cos, mut keypoints, mut images) = (0f64, 0usize, 0usize);
    let (mut sse, mut values) = (0f64, 0usize);
    for (id, (entry, f)) in bundle.entries().iter().zip(&features).enumerate() {
        let mut descriptors = Vec::with_capacity(f.descriptors.len());
        for row in rows(f, d) {
            let coded = coder.round_trip(row);
            cos += f64::from(dot(row, &coded));
            descriptors.extend(coded);
        }
        keypoints += f.keypoints.len();
        let mut image = bundle.image(id)?;
        if let (Some(q), "image/jpeg") = (args.map_quality, entry.image_mime.as_str()) {
            let (out, e, n) = recode_jpeg(&image, q)?;
            (image, sse, values) = (out, sse + e, values + n);
        }
        images += image.len();
        w.add_tile(&TileInput {
            region: entry.region.clone(),
            georef: entry.georef.clone(),
            network_gsd_m: entry.network_gsd_m,
            global: bundle.global(id).ok_or("no global")?.to_vec(),
            keypoints: f.keypoints.clone(),
            scores: f.scores.clone(),
            descriptors,
            image,
            image_mime: entry.image_mime.clone(),
        })?;
    }
    w.finish()?;

    let tiles = bundle.len().max(1) as f64;
    let per_kp = args.coding.bytes_per_keypoint(d);
    let features_bytes = keypoints * (POSITION_SCORE_BYTES + per_kp);
    let index_bytes =
        bundle.len() * (RECORD_BYTES + bundle.model().global_dim * args.global.value_bytes());
    let report = serde_json::json!({
        "descriptors": args.coding_name,
        "global": args.global.name(),
        "map_quality": args.map_quality,
        "tiles": bundle.len(),
        "keypoints_per_tile": keypoints as f64 / tiles,
        "descriptor_bytes_per_keypoint": per_kp,
        "parameter_bytes": coder.parameter_bytes(),
        "features_bytes_per_tile": features_bytes as f64 / tiles,
        "image_bytes_per_tile": images as f64 / tiles,
        "index_bytes_per_tile": index_bytes as f64 / tiles,
        "mean_cosine": cos / keypoints.max(1) as f64,
        "map_psnr_db": (values > 0).then(|| psnr_db(sse / values as f64)),
    });
    println!("{report}");
    Ok(())
}
