#!/usr/bin/env python3
"""The compact-block study's table (docs/compact.md) from results/compact/, written by
scripts/compact-study.sh, and the rule that judges each candidate against the baseline.

  compact_report.py DIR                  the markdown page
  compact_report.py --summary DIR NAME   one line on one candidate
  compact_report.py --combination DIR    "K RECODE-ARGS" of the passing choices together
"""
import json
import os
import sys

# The rule (docs/CHANGELOG.md, 2026-12-21), against the baseline of the same run.
MEDIAN_SLACK_M = 0.25
MAX_SLACK_M = 0.5
ORTHOLOC_SLACK_M = 0.5
WRONG_FIX_M = 5.0
ELLIPSE_95_SIGMAS = 5.991464547107979 ** 0.5

KEYPOINT_CANDIDATES = {"k1024": 1024, "baseline": 512, "k256": 256}
CODING_CANDIDATES = ["q4", "pca64", "pca32", "pq32", "pq16"]
LABELS = {
    "baseline": "baseline: 512 keypoints, i8, global f32",
    "k1024": "1024 keypoints",
    "k256": "256 keypoints",
    "q4": "descriptors q4 (16 levels, row bounds)",
    "pca64": "descriptors PCA 64-D, i8",
    "pca32": "descriptors PCA 32-D, i8",
    "pq32": "descriptors PQ 32 × 8 bit",
    "pq16": "descriptors PQ 16 × 8 bit",
    "global-f16": "global descriptors f16",
}


def load(d, name, part):
    with open(os.path.join(d, f"{name}-{part}.json")) as f:
        return json.load(f)


def measures(d, name):
    b = load(d, name, "bytes")
    br = load(d, name, "brighton")
    ol = load(d, name, "ortholoc")
    el = load(d, name, "elsewhere")
    wrong = [q for q in br["queries"] if q["status"] == "localized" and q["error_m"] > WRONG_FIX_M]
    outside = [q for q in wrong if (q.get("error_sigmas") or 0) > ELLIPSE_95_SIGMAS]
    tile = (b["features_bytes_per_tile"] + b["image_bytes_per_tile"] + b["index_bytes_per_tile"]
            + b["parameter_bytes"] / max(b["tiles"], 1))
    return {
        "status": {q["name"]: q["status"] for q in br["queries"]},
        "features": b["features_bytes_per_tile"],
        "index": b["index_bytes_per_tile"],
        "tile": tile,
        "cosine": b["mean_cosine"],
        "localized": br["error"]["localized"],
        "queries": br["error"]["queries"],
        "median": br["error"]["median_m"],
        "max": br["error"]["max_m"],
        "wrong": len(wrong),
        "outside": len(outside),
        "ol_status": ol["status"],
        "ol_h": (ol.get("pose_error") or {}).get("horizontal_m"),
        "elsewhere": el["error"]["localized"],
    }


def verdict(m, base):
    """Why a candidate fails the rule, or None when it passes."""
    why = []
    if m["localized"] < base["localized"]:
        why.append(f"Brighton {m['localized']} localized")
    if m["outside"]:
        why.append(f"{m['outside']} wrong fix outside its ellipse")
    if m["median"] is not None and base["median"] is not None and m["median"] > base["median"] + MEDIAN_SLACK_M:
        why.append("median error")
    if m["max"] is not None and base["max"] is not None and m["max"] > base["max"] + MAX_SLACK_M:
        why.append("max error")
    if m["ol_status"] != "localized":
        why.append("OrthoLoC not localized")
    elif base["ol_h"] is not None and m["ol_h"] > base["ol_h"] + ORTHOLOC_SLACK_M:
        why.append("OrthoLoC error")
    if m["elsewhere"]:
        why.append("photo from elsewhere localized")
    return "; ".join(why) or None


def present(d, name):
    return os.path.exists(os.path.join(d, f"{name}-elsewhere.json"))


def passing(d, names, base):
    return [n for n in names if present(d, n) and verdict(measures(d, n), base) is None]


def combination(d):
    base = measures(d, "baseline")
    by_bytes = lambda n: measures(d, n)["tile"]
    ks = passing(d, KEYPOINT_CANDIDATES, base)
    k = KEYPOINT_CANDIDATES[min(ks, key=by_bytes)] if ks else 512
    args = []
    codings = passing(d, CODING_CANDIDATES, base)
    if codings:
        args += ["--descriptors", min(codings, key=by_bytes)]
    if passing(d, ["global-f16"], base):
        args += ["--global", "f16"]
    return k, args


def f(v, nd=2):
    return "–" if v is None else f"{v:.{nd}f}"


def changed(m, base):
    """Photos localized in one of the two runs only: "-lost +gained"."""
    loc = lambda s, n: s.get(n) == "localized"
    lost = [n for n in base["status"] if loc(base["status"], n) and not loc(m["status"], n)]
    gained = [n for n in m["status"] if loc(m["status"], n) and not loc(base["status"], n)]
    stem = lambda n: os.path.splitext(n)[0]
    return " ".join([f"−{stem(n)}" for n in lost] + [f"+{stem(n)}" for n in gained]) or "–"


def row(label, m, base):
    v = verdict(m, base)
    return (f"| {label} | {m['features'] / 1024:.1f} | {m['index']:.0f} | {m['tile'] / 1024:.1f} | "
            f"{m['cosine']:.4f} | {m['localized']}/{m['queries']} | {changed(m, base)} | {f(m['median'])} | {f(m['max'])} | "
            f"{m['wrong']} ({m['outside']}) | {m['ol_status'].replace('_', ' ')} {f(m['ol_h'])} | "
            f"{'localized' if m['elsewhere'] else 'not localized'} | {'passes' if v is None else v} |")


def page(d):
    base = measures(d, "baseline")
    out = ["# Compact feature blocks", "",
           "Generated by `bash scripts/compact-study.sh` (`scripts/compact_report.py`); the rule was written "
           "before the run (docs/CHANGELOG.md, 2026-12-21). Bytes per tile: the features block (keypoint "
           "positions and scores, 12 bytes a keypoint, and the descriptors in the candidate's coding), the "
           "index (record and global descriptor) and the map image, plus the coding's per-bundle parameters "
           "spread over the default region's tiles. Keypoint counts are real builds; codings are encoded and "
           "decoded by `tools/src/bin/recode_bundle.rs`, then stored as i8. Cosine: mean cosine of the "
           "decoded descriptors to the originals. Brighton: 12 photos against the default region, "
           "median / max horizontal error (m) from the photos' GNSS; wrong: fixes more than 5 m off (of them "
           "outside their 95 % ellipse). OrthoLoC: the oblique frame's horizontal error (m). Elsewhere: the "
           "aero-vloc photo against a Brighton-only bundle.", "",
           f"A candidate passes when, against the baseline of the same run: as many Brighton photos "
           f"localized, no wrong fix outside its ellipse, median error ≤ +{MEDIAN_SLACK_M} m, max ≤ "
           f"+{MAX_SLACK_M} m, OrthoLoC localized within +{ORTHOLOC_SLACK_M} m, the photo from elsewhere "
           f"not localized.", "",
           "| candidate | features / tile (KiB) | index / tile (B) | tile total (KiB) | cosine | Brighton "
           "localized | photos lost / gained | median | max | wrong (outside) | OrthoLoC | elsewhere | verdict |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name in ["baseline", "k1024", "k256", *CODING_CANDIDATES, "global-f16", "combined"]:
        if present(d, name):
            label = LABELS.get(name) or combined_label(d)
            out.append(row(label, measures(d, name), base))
    k, args = combination(d)
    chosen = "combined" if present(d, "combined") and verdict(measures(d, "combined"), base) is None else "baseline"
    out += ["", f"Chosen by the rule: **{combined_label(d) if chosen == 'combined' else LABELS['baseline']}**."]
    out += ["", "Map images (the pipeline never reads them: no fix changes), re-encoded from the stored "
            "quality-80 JPEGs of the default region:", "",
            "| JPEG quality | image / tile (KiB) | PSNR against the stored image (dB) |", "|---|---|---|"]
    b = load(d, "baseline", "bytes")
    out.append(f"| 80 (stored) | {b['image_bytes_per_tile'] / 1024:.1f} | – |")
    for q in (60, 40):
        p = os.path.join(d, f"map-q{q}-bytes.json")
        if os.path.exists(p):
            m = json.load(open(p))
            out.append(f"| {q} | {m['image_bytes_per_tile'] / 1024:.1f} | {f(m['map_psnr_db'], 1)} |")
    return "\n".join(out) + "\n"


def combined_label(d):
    k, args = combination(d)
    return "combined: " + ", ".join([f"{k} keypoints"] + [a for a in args if not a.startswith("--")])


def main(argv):
    if argv[:1] == ["--summary"]:
        d, name = argv[1], argv[2]
        m = measures(d, name)
        v = verdict(m, measures(d, "baseline"))
        print(f"{m['tile'] / 1024:.1f} KiB/tile, Brighton {m['localized']}/{m['queries']} "
              f"{f(m['median'])}/{f(m['max'])} m, OrthoLoC {m['ol_status']} {f(m['ol_h'])} m, "
              f"elsewhere {m['elsewhere']}: {'passes' if v is None else v}")
    elif argv[:1] == ["--combination"]:
        k, args = combination(argv[1])
        print(k, " ".join(args))
    else:
        sys.stdout.write(page(argv[0]))


if __name__ == "__main__":
    main(sys.argv[1:])
