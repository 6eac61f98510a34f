#!/usr/bin/env python3
"""Split each fix's error into the components along and across the drone's track.

    python3 scripts/error_along_track.py EVAL_JSON GROUND_TRUTH.csv [--json]

EVAL_JSON is `skyloc eval --json` output; GROUND_TRUTH.csv has the columns `filename`,
`latitude`, `longitude` and `datetime_original` (EXIF, `YYYY:MM:DD HH:MM:SS`), as
`brighton-beach/ground_truth.csv` has. The track at a photo is the direction from the GNSS
position of the photo before it to the one after it (photos more than `MAX_GAP_S` apart are not
neighbours; a photo at the end of a line uses itself and its one neighbour).

Why: a GNSS position recorded a moment before or after the exposure is off along the track, by
speed × delay, in every line whatever its direction; an error of the fix (or of the map) has no
reason to follow the direction of flight. A consistent along-track component is therefore the
ground truth's error, not the localizer's. Only the standard library is used; positions are
converted to local east/north metres by an equirectangular approximation about each truth point
(its error is far below a centimetre over these distances).
"""
import csv
import json
import math
import statistics
import sys
from datetime import datetime

MAX_GAP_S = 15.0
EARTH_RADIUS_M = 6_371_008.8


def east_north(lat0, lon0, lat, lon):
    """Metres east and north of (lat0, lon0)."""
    k = math.pi / 180.0 * EARTH_RADIUS_M
    return (lon - lon0) * k * math.cos(math.radians(lat0)), (lat - lat0) * k


def tracks(rows):
    """Unit east/north track direction and speed (m/s) per filename."""
    t = [datetime.strptime(r["datetime_original"], "%Y:%m:%d %H:%M:%S").timestamp() for r in rows]
    out = {}
    for i, r in enumerate(rows):
        near = [j for j in (i - 1, i + 1) if 0 <= j < len(rows) and abs(t[j] - t[i]) <= MAX_GAP_S]
        if not near:
            continue
        a, b = (min(near), max(near)) if len(near) == 2 else sorted((i, near[0]))
        de, dn = east_north(float(rows[a]["latitude"]), float(rows[a]["longitude"]),
                            float(rows[b]["latitude"]), float(rows[b]["longitude"]))
        d = math.hypot(de, dn)
        if d > 0 and t[b] > t[a]:
            out[r["filename"]] = ((de / d, dn / d), d / (t[b] - t[a]))
    return out


def main(argv):
    if len(argv) < 3:
        sys.exit(__doc__)
    report = json.load(open(argv[1]))
    rows = list(csv.DictReader(open(argv[2])))
    truth = {r["filename"]: r for r in rows}
    track = tracks(rows)
    out = []
    for q in report["queries"]:
        name = q["name"]
        if q.get("lat") is None or name not in truth or name not in track:
            continue
        g = truth[name]
        de, dn = east_north(float(g["latitude"]), float(g["longitude"]), q["lat"], q["lon"])
        (ue, un), speed = track[name]
        out.append((name, de * ue + dn * un, de * un - dn * ue, speed))
    if not out:
        sys.exit("no localized query with a track")
    along = [a for _, a, _, _ in out]
    summary = {
        "n": len(out),
        "ahead": sum(a > 0 for a in along),
        "along_median_m": statistics.median(along),
        "along_mean_m": statistics.mean(along),
        "speed_median_mps": statistics.median(s for *_, s in out),
    }
    summary["delay_s"] = summary["along_median_m"] / summary["speed_median_mps"]
    if "--json" in argv:
        rows = [{"name": n, "along_m": a, "right_m": r, "speed_mps": v} for n, a, r, v in out]
        print(json.dumps({"rows": rows, **summary}, indent=1))
        return
    for name, a, right, speed in out:
        print(f"{name}\talong {a:+.2f} m\tright {right:+.2f} m\tspeed {speed:.2f} m/s")
    print(f"\nalong track: median {summary['along_median_m']:+.2f} m, mean {summary['along_mean_m']:+.2f} m, "
          f"{summary['ahead']} of {summary['n']} ahead of the recorded position; median speed "
          f"{summary['speed_median_mps']:.2f} m/s, so a delay of {summary['delay_s']:+.2f} s between the "
          f"recorded position and the exposure explains the median")


if __name__ == "__main__":
    main(sys.argv)
