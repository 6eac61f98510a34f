#!/usr/bin/env python3
"""One-screen summary of `training/eval_pipeline.sh OUT_DIR` (standard library only).

  python3 training/summarize_pipeline.py OUT_DIR [--json OUT.json]

Prints, per evaluation, what the model-selection rule compares: Brighton photos localized,
median / max error (m) against their EXIF GNSS, with the default and the Brighton-only bundle;
the aero-vloc query (default bundle) and the same query against the Brighton-only bundle (a
photo from elsewhere: must be not_localized); the OrthoLoC frame's horizontal error (m) and
rotation error (deg) against its 6-DoF pose.
"""
from __future__ import annotations

import json
import os
import sys


def eval_summary(path):
    d = json.load(open(path))
    e = d["error"]
    rows = {q["name"]: {"status": q["status"], "error_m": q["error_m"], "inliers": q["inliers"],
                        "reason": q["reason"]} for q in d["queries"]}
    return {"localized": e["localized"], "queries": e["queries"], "median_m": e["median_m"],
            "max_m": e["max_m"], "per_query": rows}


def main():
    out = sys.argv[1]
    s = {k: eval_summary(os.path.join(out, f"{k}.json"))
         for k in ("brighton", "brighton_only", "aero_vloc", "elsewhere")}
    o = json.load(open(os.path.join(out, "ortholoc.json")))
    s["ortholoc"] = {"status": o["status"], "inliers": o.get("inliers"), "reason": o.get("reason"),
                     "pose_error": o.get("pose_error")}

    def f(x):
        return "–" if x is None else f"{x:.2f}"

    for k in ("brighton", "brighton_only", "aero_vloc", "elsewhere"):
        v = s[k]
        print(f"{k:>14}: {v['localized']}/{v['queries']} localized, median {f(v['median_m'])} m, max {f(v['max_m'])} m")
        if k in ("aero_vloc", "elsewhere"):
            for name, q in v["per_query"].items():
                print(f"{'':>16}{name}: {q['status']} {f(q['error_m'])} m, {q['inliers']} inliers; {q['reason'] or ''}")
    pe = s["ortholoc"]["pose_error"] or {}
    print(f"{'ortholoc':>14}: {s['ortholoc']['status']}, {s['ortholoc']['inliers']} inliers, horizontal "
          f"{f(pe.get('horizontal_m'))} m, rotation {f(pe.get('rotation_deg'))} deg; {s['ortholoc']['reason'] or ''}")
    if "--json" in sys.argv:
        json.dump(s, open(sys.argv[sys.argv.index("--json") + 1], "w"), indent=1)


if __name__ == "__main__":
    main()
