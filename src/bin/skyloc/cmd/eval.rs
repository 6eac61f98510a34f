//! `skyloc eval`: query photos with ground truth localized; recall@N,
//! position errors and per-query rows.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;
use serde_json::json;
use skyloc::error::excerpt;
use skyloc::geo::georef::Crs;
use skyloc::geo::projection::{from_utm, to_utm, LatLon, LocalFrame, Utm, UtmZone};
use skyloc::imagery::photo::Limits;
use skyloc::pipeline::localize::{horizontal_distance_m, Localizer, LocateReport, LocateStatus};
use skyloc::pipeline::metrics::{
    error_stats, mahalanobis_2d, recall_at_n, ErrorStats, CHI2_2DOF_95, RECALL_N_VALUES,
    RECALL_RADII_M,
};
use skyloc::{Error, ErrorKind, Result, ResultExt};

use crate::args::PipelineArgs;
use crate::io::{
    read_photo, read_text, refuse_output_onto_inputs, write_atomically, Input, WallClock,
};

/// One ground-truth query row.
struct Query {
    name: String,
    truth: LatLon,
}

/// Reads `name,latitude,longitude[,...]` (header names `filename`/`name`,
/// `latitude`/`lat`, `longitude`/`lon`) or `name,easting,northing` with `zone`.
fn read_queries(csv: &Path, zone: Option<&str>) -> Result<Vec<Query>> {
    let text = read_text(csv, "query CSV")?;
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header: Vec<String> =
        lines.next().unwrap_or("").split(',').map(|h| h.trim().to_ascii_lowercase()).collect();
    let col = |names: &[&str]| header.iter().position(|h| names.contains(&h.as_str()));
    let name_c = col(&["filename", "name", "image", "file"])
        .ok_or_else(|| Error::bad_input(csv.display().to_string(), "no filename/name column"))?;
    let ll = (col(&["latitude", "lat"]), col(&["longitude", "lon"]));
    let en = (col(&["easting", "e"]), col(&["northing", "n"]));
    let zone = zone.map(parse_zone).transpose()?;
    let mut out = Vec::new();
    for (i, line) in lines.enumerate() {
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        let ctx = || format!("{} row {}", csv.display(), i + 2);
        let num = |c: usize| -> Result<f64> {
            f.get(c)
                .and_then(|v| v.parse::<f64>().ok())
                .ok_or_else(|| Error::bad_input(ctx(), format!("column {} is not a number", c + 1)))
        };
        let name =
            f.get(name_c).ok_or_else(|| Error::bad_input(ctx(), "missing name"))?.to_string();
        if !is_plain_relative(Path::new(&name)) {
            return Err(Error::bad_input(
                ctx(),
                format!(
                    "query name {} is not a plain relative path inside the images folder \
                     (no \"..\", not absolute)",
                    excerpt(&name)
                ),
            ));
        }
        let truth = match (ll, en, zone) {
            ((Some(a), Some(b)), _, _) => LatLon::new(num(a)?, num(b)?).with_context(ctx)?,
            (_, (Some(e), Some(n)), Some(z)) => {
                from_utm(&Utm { zone: z, easting_m: num(e)?, northing_m: num(n)? })
                    .with_context(ctx)?
            }
            (_, (Some(_), Some(_)), None) => {
                return Err(Error::bad_input(
                    csv.display().to_string(),
                    "easting/northing need --zone (e.g. 37N)",
                ))
            }
            _ => {
                return Err(Error::bad_input(
                    csv.display().to_string(),
                    "no latitude/longitude or easting/northing columns",
                ))
            }
        };
        out.push(Query { name, truth });
    }
    Ok(out)
}

/// Whether `p` is a non-empty relative path of plain names (`.` allowed,
/// no `..`, no root or drive prefix).
fn is_plain_relative(p: &Path) -> bool {
    use std::path::Component;
    p.components().any(|c| matches!(c, Component::Normal(_)))
        && p.components().all(|c| matches!(c, Component::Normal(_) | Component::CurDir))
}

/// The photo of query `name` inside `images` (canonical: `root`); `BadInput`
/// when it resolves outside it (a symbolic link out of the folder).
fn query_photo_path(images: &Path, root: &Path, name: &str) -> Result<PathBuf> {
    let path = images.join(name);
    match path.canonicalize() {
        Ok(real) if !real.starts_with(root) => Err(Error::bad_input(
            format!("query {}", excerpt(name)),
            format!("resolves outside the images folder {}", images.display()),
        )),
        // A missing file is reported when it is read.
        _ => Ok(path),
    }
}

/// A UTM zone like `37N` or `33s`.
fn parse_zone(z: &str) -> Result<UtmZone> {
    let (num, hemi) = z.split_at(z.len().saturating_sub(1));
    let n: u8 =
        num.parse().map_err(|_| Error::bad_input("--zone", format!("{z:?} is not like 37N")))?;
    match hemi {
        "N" | "n" => UtmZone::new(n, true),
        "S" | "s" => UtmZone::new(n, false),
        _ => Err(Error::bad_input("--zone", format!("{z:?} is not like 37N"))),
    }
}

/// A row's outcome: its report's status, or `error` for a query that
/// could not be read or located (its `reason` says why).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
enum RowStatus {
    Localized,
    NotLocalized,
    Error,
}

impl RowStatus {
    /// The serialized name.
    fn name(self) -> &'static str {
        match self {
            RowStatus::Localized => "localized",
            RowStatus::NotLocalized => "not_localized",
            RowStatus::Error => "error",
        }
    }
}

impl From<LocateStatus> for RowStatus {
    fn from(s: LocateStatus) -> Self {
        match s {
            LocateStatus::Localized => RowStatus::Localized,
            LocateStatus::NotLocalized => RowStatus::NotLocalized,
        }
    }
}

impl std::fmt::Display for RowStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.name())
    }
}

/// One query's result, a row of `skyloc eval`'s output.
#[derive(Serialize)]
struct EvalRow {
    name: String,
    status: RowStatus,
    lat: Option<f64>,
    lon: Option<f64>,
    error_m: Option<f64>,
    /// The error in standard deviations of the reported covariance
    /// ([`mahalanobis_2d`]); within √[`CHI2_2DOF_95`] it lies inside the 95 % ellipse.
    error_sigmas: Option<f64>,
    inliers: usize,
    top1_tile: Option<String>,
    top1_inliers: usize,
    global_top1_distance_m: Option<f64>,
    reason: Option<String>,
    total_ms: f64,
}

/// Localizes the queries of `queries_csv` (photos in `images`, default
/// `images/` beside the CSV, else its folder; easting/northing in `zone`)
/// and prints their rows, recall@N and error statistics; with `csv_out`,
/// writes the rows as CSV too. A query whose photo cannot be read or
/// located is a row of status `error` (a miss for recall and the error
/// statistics) and the others are still evaluated: `Ok(None)` when every
/// query was located, else the worst kind of their errors (internal over
/// any other), as `skyloc locate`.
///
/// # Errors
/// Bad options or queries, unreadable model or bundle, an output onto an
/// input.
pub fn run(
    queries_csv: &Path,
    images: Option<&Path>,
    zone: Option<&str>,
    args: &PipelineArgs,
    csv_out: Option<&Path>,
    json: bool,
) -> Result<Option<ErrorKind>> {
    let opts = args.options()?;
    let queries = read_queries(queries_csv, zone)?;
    let photo_paths = query_photo_paths(queries_csv, images, &queries)?;
    if let Some(out) = csv_out {
        let (bundle, model) = (args.bundle_path().ok(), args.model_path());
        let mut inputs = vec![Input::File(queries_csv), Input::File(&model)];
        inputs.extend(bundle.as_deref().map(Input::File));
        inputs.extend(args.intrinsics.as_deref().map(|i| Input::File(Path::new(i))));
        inputs.extend(photo_paths.iter().map(|p| Input::File(p)));
        refuse_output_onto_inputs("--csv", out, &inputs)?;
    }
    let loc = args.localizer()?;
    let tiles = TilePositions::of(&loc, &queries)?;
    let mut rows = Vec::new();
    let mut rankings = Rankings::default();
    let mut worst: Option<ErrorKind> = None;
    for (q, path) in queries.iter().zip(&photo_paths) {
        let started = Instant::now();
        let located = read_photo(path).and_then(|bytes| {
            loc.locate(&bytes, &Limits::default(), &opts, &mut WallClock::new())
                .with_context(|| path.display())
        });
        let truth = tiles.planar(q.truth)?;
        let row = match located {
            Ok(r) => {
                rankings.push(&r, truth);
                eval_row(q, &r, &tiles.centres)?
            }
            Err(e) => {
                if worst != Some(ErrorKind::Internal) {
                    worst = Some(e.kind());
                }
                rankings.push_failed(truth);
                error_row(q, &e, started.elapsed().as_secs_f64() * 1e3)
            }
        };
        if !json {
            match (row.status, &row.reason) {
                (RowStatus::Error, Some(why)) => eprintln!("{}: error: {why}", q.name),
                _ => eprintln!(
                    "{}: {} error {}",
                    q.name,
                    row.status.name(),
                    row.error_m.map_or("-".into(), |e| format!("{e:.2} m"))
                ),
            }
        }
        rows.push(row);
    }
    let summary = Summary::of(&rows, &rankings, &tiles.db)?;
    let options =
        serde_json::to_value(&opts).map_err(|e| Error::internal("options", e.to_string()))?;
    if let Some(out) = csv_out {
        write_csv(out, &rows)?;
    }
    if json {
        let Summary { recall, stats, coverage, .. } = &summary;
        println!(
            "{}",
            json!({"queries": rows, "recall_n": RECALL_N_VALUES, "recall": recall, "error": stats, "covariance": coverage, "options": options})
        );
        return Ok(worst);
    }
    print_text(&rows, &summary);
    Ok(worst)
}

/// The photo of each query: in `images`, else `images/` beside the CSV,
/// else the CSV's folder; never outside that folder.
fn query_photo_paths(
    queries_csv: &Path,
    images: Option<&Path>,
    queries: &[Query],
) -> Result<Vec<PathBuf>> {
    let base = csv_dir(queries_csv);
    let images = images.map(Path::to_path_buf).unwrap_or_else(|| {
        if base.join("images").is_dir() {
            base.join("images")
        } else {
            base.clone()
        }
    });
    let root = images.canonicalize().map_err(|e| Error::io(images.display().to_string(), &e))?;
    queries.iter().map(|q| query_photo_path(&images, &root, &q.name)).collect()
}

/// Where the bundle's tiles are, for recall: each tile's centre (`None` for
/// a local metric frame: never a positive), and its planar position in the
/// first query's UTM zone.
struct TilePositions {
    centres: Vec<Option<LatLon>>,
    zone: UtmZone,
    db: Vec<[f64; 2]>,
}

impl TilePositions {
    fn of(loc: &Localizer, queries: &[Query]) -> Result<TilePositions> {
        let centres: Vec<Option<LatLon>> = loc
            .bundle()
            .georefs()
            .iter()
            .map(|g| (g.transform.crs != Crs::LocalMetric).then(|| g.centre_latlon()).transpose())
            .collect::<Result<_>>()?;
        let first = queries.first().map(|q| q.truth);
        let zone = to_utm(first.ok_or_else(|| Error::bad_input("queries", "none"))?)?.zone;
        let mut t = TilePositions { centres, zone, db: Vec::new() };
        // Tiles of other regions cannot be expressed in the queries' UTM zone; they are
        // placed far away (never positives), which is what they are.
        t.db = t
            .centres
            .iter()
            .map(|c| c.and_then(|c| t.planar(c).ok()).unwrap_or([FAR_AWAY_M, FAR_AWAY_M]))
            .collect();
        Ok(t)
    }

    /// `[easting, northing]` of `p` in the queries' UTM zone, metres.
    fn planar(&self, p: LatLon) -> Result<[f64; 2]> {
        let u = skyloc::geo::projection::to_utm_in(p, self.zone)?;
        Ok([u.easting_m, u.northing_m])
    }
}

/// Each query's tile rankings (global, and reranked followed by the rest
/// of the global ones) and its planar true position.
#[derive(Default)]
struct Rankings {
    global: Vec<Vec<usize>>,
    reranked: Vec<Vec<usize>>,
    truth: Vec<[f64; 2]>,
}

impl Rankings {
    fn push(&mut self, r: &LocateReport, truth: [f64; 2]) {
        let mut rr: Vec<usize> = r.top5.iter().map(|c| c.tile_id).collect();
        rr.extend(
            r.global_top50
                .iter()
                .map(|h| h.tile_id)
                .filter(|t| !r.top5.iter().any(|c| c.tile_id == *t)),
        );
        self.global.push(r.global_top50.iter().map(|h| h.tile_id).collect::<Vec<_>>());
        self.reranked.push(rr);
        self.truth.push(truth);
    }

    /// A query that was not located: empty rankings (a miss at every N).
    fn push_failed(&mut self, truth: [f64; 2]) {
        self.global.push(Vec::new());
        self.reranked.push(Vec::new());
        self.truth.push(truth);
    }
}

/// The row of query `q` that failed with `e` after `total_ms`.
fn error_row(q: &Query, e: &Error, total_ms: f64) -> EvalRow {
    EvalRow {
        name: q.name.clone(),
        status: RowStatus::Error,
        lat: None,
        lon: None,
        error_m: None,
        error_sigmas: None,
        inliers: 0,
        top1_tile: None,
        top1_inliers: 0,
        global_top1_distance_m: None,
        reason: Some(e.to_string()),
        total_ms,
    }
}

/// The row of query `q` from its report `r`; `centres` as in [`TilePositions`].
fn eval_row(q: &Query, r: &LocateReport, centres: &[Option<LatLon>]) -> Result<EvalRow> {
    let error_m = match (r.lat, r.lon) {
        (Some(a), Some(b)) => horizontal_distance_m(LatLon { lat_deg: a, lon_deg: b }, q.truth),
        _ => None,
    };
    let error_sigmas = match (r.lat, r.lon, r.covariance_m2) {
        (Some(a), Some(b), Some(cov)) => {
            let e = LocalFrame::from_latlon(q.truth)?
                .latlon_to_local(LatLon { lat_deg: a, lon_deg: b })?;
            mahalanobis_2d(e, cov)
        }
        _ => None,
    };
    let top1 = r.top5.first();
    Ok(EvalRow {
        name: q.name.clone(),
        status: LocateStatus::of(r.lat.is_some()).into(),
        lat: r.lat,
        lon: r.lon,
        error_m,
        error_sigmas,
        inliers: r.inliers,
        top1_tile: top1.map(|c| c.name.clone()),
        top1_inliers: top1.map_or(0, |c| c.inliers),
        global_top1_distance_m: r
            .global_top50
            .first()
            .and_then(|h| centres.get(h.tile_id))
            .and_then(|&c| horizontal_distance_m(c?, q.truth)),
        reason: r.reason.clone(),
        total_ms: r.timings_ms.total,
    })
}

/// Recall@N at each radius, the error statistics, and how many true
/// positions lie inside the estimate's 95 % ellipse.
struct Summary {
    recall: serde_json::Map<String, serde_json::Value>,
    stats: ErrorStats,
    coverage: serde_json::Value,
    with_covariance: usize,
    inside_95: usize,
}

impl Summary {
    fn of(rows: &[EvalRow], rankings: &Rankings, db: &[[f64; 2]]) -> Result<Summary> {
        let mut recall = serde_json::Map::new();
        for radius in RECALL_RADII_M {
            let g = recall_at_n(&rankings.global, &rankings.truth, db, &RECALL_N_VALUES, radius)?;
            let r = recall_at_n(&rankings.reranked, &rankings.truth, db, &RECALL_N_VALUES, radius)?;
            recall.insert(format!("global@{radius}m"), json!(g));
            recall.insert(format!("reranked@{radius}m"), json!(r));
        }
        let stats = error_stats(&rows.iter().map(|r| r.error_m).collect::<Vec<_>>());
        let sigmas: Vec<f64> = rows.iter().filter_map(|r| r.error_sigmas).collect();
        let inside_95 = sigmas.iter().filter(|d| **d * **d <= CHI2_2DOF_95).count();
        let coverage = json!({"with_covariance": sigmas.len(), "inside_95_ellipse": inside_95});
        Ok(Summary { recall, stats, coverage, with_covariance: sigmas.len(), inside_95 })
    }
}

/// Writes `rows` as CSV to `out`, atomically.
fn write_csv(out: &Path, rows: &[EvalRow]) -> Result<()> {
    let mut s = String::from("name,status,lat,lon,error_m,inliers,top1_tile,top1_inliers,global_top1_distance_m,total_ms\n");
    for r in rows {
        let o = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.8}"));
        s += &format!(
            "{},{},{},{},{},{},{},{},{},{:.1}\n",
            r.name,
            r.status,
            o(r.lat),
            o(r.lon),
            o(r.error_m),
            r.inliers,
            r.top1_tile.clone().unwrap_or_default(),
            r.top1_inliers,
            o(r.global_top1_distance_m),
            r.total_ms
        );
    }
    write_atomically(out, s.as_bytes())
}

/// Prints the rows and the summary as text.
fn print_text(rows: &[EvalRow], summary: &Summary) {
    let Summary { recall, stats, inside_95, with_covariance, .. } = summary;
    println!(
        "{:<16} {:<14} {:>9} {:>8} {:<34}",
        "query", "status", "error_m", "inliers", "top-1 tile"
    );
    for r in rows {
        println!(
            "{:<16} {:<14} {:>9} {:>8} {:<34}",
            r.name,
            r.status,
            r.error_m.map_or("-".into(), |e| format!("{e:.2}")),
            r.inliers,
            r.top1_tile.clone().unwrap_or_default()
        );
    }
    println!("recall@{:?}", RECALL_N_VALUES);
    for (k, v) in recall {
        println!("  {k:<16} {v}");
    }
    let f = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.2}"));
    println!(
        "localized {}/{} ({:.0} %); error m: mean {} median {} RMSE {} max {}",
        stats.localized,
        stats.queries,
        stats.percent_localized,
        f(stats.mean_m),
        f(stats.median_m),
        f(stats.rmse_m),
        f(stats.max_m)
    );
    println!(
        "ground truth inside the fix's 95 % ellipse: {inside_95} of {with_covariance} localized"
    );
}

/// Planar position used for tiles outside the queries' UTM zone, metres.
const FAR_AWAY_M: f64 = 1e10;

/// The folder of the file `p` (`.` for a bare name).
fn csv_dir(p: &Path) -> PathBuf {
    p.parent()
        .filter(|d| !d.as_os_str().is_empty())
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}
