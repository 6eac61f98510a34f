"""scripts/error_along_track.py against a flight built in UTM with pyproj (PROJ): two lines flown
north-east and south-west at 2 m/s, one photo every 7 s, each fix placed 1.0 m ahead of its
recorded position along the line and 0.5 m to its right. The script, which works in degrees,
must recover both components and the 0.5 s delay.

Tolerance: 3 cm, what the UTM grid's convergence (0.7 degrees here) and the equirectangular
approximation leave of a metre.
"""
import contextlib
import csv
import importlib.util
import io
import json
import math
import pathlib
from datetime import datetime, timedelta

from pyproj import Transformer

ROOT = pathlib.Path(__file__).resolve().parents[2]
TOL_M = 0.03
SPEED = 2.0
STEP_S = 7
AHEAD_M, RIGHT_M = 1.0, 0.5


def load_script():
    spec = importlib.util.spec_from_file_location("error_along_track", ROOT / "scripts" / "error_along_track.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def flight():
    """(name, time, easting, northing, unit track east/north) of each photo, zone 15N."""
    out, t0 = [], datetime(2016, 6, 23, 16, 32, 0)
    e, n = 576663.0, 5188164.0
    k = 0
    for heading_deg, photos in [(44.0, 5), (-136.0, 5)]:
        u = (math.sin(math.radians(heading_deg)), math.cos(math.radians(heading_deg)))
        for _ in range(photos):
            out.append((f"P{k:02d}.JPG", t0 + timedelta(seconds=STEP_S * k), e, n, u))
            e, n, k = e + u[0] * SPEED * STEP_S, n + u[1] * SPEED * STEP_S, k + 1
        t0 += timedelta(seconds=60)  # a turn: the next line is not a neighbour of this one
        e, n = e + 20.0, n - 20.0
    return out


def test_the_along_and_across_components_and_the_delay_are_recovered(tmp_path):
    to_geo = Transformer.from_crs("EPSG:32615", "EPSG:4326", always_xy=True)
    photos = flight()
    gt, queries = tmp_path / "gt.csv", []
    with open(gt, "w", newline="") as f:
        w = csv.DictWriter(f, ["filename", "latitude", "longitude", "datetime_original"])
        w.writeheader()
        for name, t, e, n, (ue, un) in photos:
            lon, lat = to_geo.transform(e, n)
            w.writerow({"filename": name, "latitude": repr(lat), "longitude": repr(lon),
                        "datetime_original": t.strftime("%Y:%m:%d %H:%M:%S")})
            fe, fn = e + AHEAD_M * ue + RIGHT_M * un, n + AHEAD_M * un - RIGHT_M * ue
            flon, flat = to_geo.transform(fe, fn)
            queries.append({"name": name, "lat": flat, "lon": flon})
    report = tmp_path / "eval.json"
    report.write_text(json.dumps({"queries": queries + [{"name": "unlocalized.JPG", "lat": None, "lon": None}]}))

    mod = load_script()
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        mod.main(["error_along_track.py", str(report), str(gt), "--json"])
    got = json.loads(buf.getvalue())

    assert got["n"] == len(photos) and got["ahead"] == len(photos)
    worst = 0.0
    for r in got["rows"]:
        worst = max(worst, abs(r["along_m"] - AHEAD_M), abs(r["right_m"] - RIGHT_M))
        assert abs(r["speed_mps"] - SPEED) < 0.01, r
    assert worst < TOL_M, worst
    assert abs(got["delay_s"] - AHEAD_M / SPEED) < TOL_M / SPEED
