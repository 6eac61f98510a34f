"""skyloc::geo against pyproj (PROJ): WGS84 <-> UTM in standard, edge and forced
zones of both hemispheres, and Web Mercator.

Tolerances (the brief's): forward <= 1 mm in easting and northing, inverse <= 1e-9 degrees.
Run with `pytest -s` to see the measured maxima.
"""
from collections import defaultdict

import numpy as np
import pytest
from pyproj import Transformer

FWD_TOL_M = 1e-3
INV_TOL_DEG = 1e-9
_T = {}


def transformer(src, dst):
    key = (src, dst)
    if key not in _T:
        _T[key] = Transformer.from_crs(src, dst, always_xy=True)
    return _T[key]


def standard_zone(lat, lon):
    """The textbook UTM zone rule with the Norway and Svalbard exceptions."""
    n = min(int(np.floor((lon + 180.0) / 6.0)) + 1, 60)
    if 56.0 <= lat < 64.0 and 3.0 <= lon < 12.0:
        n = 32
    if lat >= 72.0:
        for lo, hi, z in ((0, 9, 31), (9, 21, 33), (21, 33, 35), (33, 42, 37)):
            if lo <= lon < hi:
                n = z
    return (32600 if lat >= 0 else 32700) + n


def cm(epsg):
    return -183.0 + 6.0 * (epsg % 100)


def build_points(rng):
    """Returns (lat, lon, forced_epsg or None) rows and a label per row."""
    rows, labels = [], []
    # 1. uniform in standard zones, both hemispheres
    for lat, lon in zip(rng.uniform(-80, 84, 1200), rng.uniform(-180, 180, 1200)):
        rows.append([lat, lon, None]); labels.append("standard")
    # 2. within 0.01 deg of a zone boundary (either side), standard zone
    b = rng.integers(0, 60, 400) * 6.0 - 180.0
    for lat, lon in zip(rng.uniform(-80, 84, 400), b + rng.uniform(-0.01, 0.01, 400)):
        lon = float(np.clip(lon, -180, 180))
        rows.append([lat, lon, None]); labels.append("edge")
    # 3. forced neighbouring zone, up to 1 deg beyond that zone's edge (|dlon| in [2.9, 4])
    for lat in rng.uniform(-80, 84, 500):
        z = int(rng.integers(1, 61))
        north = lat >= 0
        dlon = rng.uniform(2.9, 4.0) * rng.choice([-1, 1])
        lon = ((cm(z) + dlon + 180.0) % 360.0) - 180.0
        rows.append([lat, lon, (32600 if north else 32700) + z]); labels.append("forced")
    # 4. Norway / Svalbard: widened standard zones, and their neighbours forced (up to 7 deg)
    for lat, lon in zip(rng.uniform(56, 64, 150), rng.uniform(0, 15, 150)):
        rows.append([lat, lon, None]); labels.append("norway")
    for lat, lon in zip(rng.uniform(72, 84, 150), rng.uniform(-3, 45, 150)):
        rows.append([lat, lon, None]); labels.append("svalbard")
    for lat, lon in zip(rng.uniform(72, 84, 100), rng.uniform(0, 9, 100)):
        rows.append([lat, lon, 32632]); labels.append("svalbard-forced-32")
    # 5. the other hemisphere forced near the equator
    for lat, lon in zip(rng.uniform(-2, 2, 200), rng.uniform(-180, 180, 200)):
        e = standard_zone(lat, lon)
        other = e + 100 if e < 32700 else e - 100
        rows.append([lat, lon, other]); labels.append("hemisphere-forced")
    return rows, labels


@pytest.fixture(scope="module")
def geo_case(run_oracle):
    rng = np.random.default_rng(20240601)
    rows, labels = build_points(rng)
    fwd_payload = [[float(a), float(o), (None if z is None else int(z))] for a, o, z in rows]
    # inverse inputs: pyproj forward of fresh points (standard + forced), so the
    # inverse is checked against an independent projection
    inv_rows, inv_truth = [], []
    for lat, lon, z in rows[::2]:
        epsg = standard_zone(lat, lon) if z is None else z
        e, n = transformer("EPSG:4326", f"EPSG:{epsg}").transform(lon, lat)
        inv_rows.append([epsg, e, n]); inv_truth.append([lat, lon])
    merc = [[float(a), float(o)] for a, o in zip(rng.uniform(-85, 85, 300), rng.uniform(-180, 180, 300))]
    merc_inv = [list(transformer("EPSG:4326", "EPSG:3857").transform(o, a)) for a, o in merc]
    refused = [[85.0, 0.0, None], [-84.5, 10.0, None], [10.0, 30.0, 32601], [91.0, 0.0, None]]
    payload = {
        "forward": fwd_payload + refused,
        "inverse": inv_rows + [[32631, float("nan"), 0.0], [4326, 5e5, 0.0]],
        "mercator": merc + [[86.0, 0.0]],
        "mercator_inverse": merc_inv,
    }
    payload = _nan_to_none(payload)
    return rows, labels, inv_rows, inv_truth, merc, merc_inv, run_oracle("oracle_geo", payload)


def _nan_to_none(x):
    if isinstance(x, float) and np.isnan(x):
        return None
    if isinstance(x, list):
        return [_nan_to_none(v) for v in x]
    if isinstance(x, dict):
        return {k: _nan_to_none(v) for k, v in x.items()}
    return x


def test_forward_utm_matches_pyproj(geo_case):
    rows, labels, *_, out = geo_case
    assert len(rows) >= 2000
    fwd = out["forward"]
    worst = defaultdict(float)
    worst_crate = defaultdict(float)
    for (lat, lon, z), label, got, crate in zip(rows, labels, fwd, out["forward_utm_crate"]):
        assert got is not None, (lat, lon, z, label)
        epsg = standard_zone(lat, lon) if z is None else z
        assert got[0] == epsg, (lat, lon, z, got)
        e, n = transformer("EPSG:4326", f"EPSG:{epsg}").transform(lon, lat)
        err = max(abs(got[1] - e), abs(got[2] - n))
        worst[label] = max(worst[label], err)
        if crate is not None:
            worst_crate[label] = max(worst_crate[label], abs(crate[0] - e), abs(crate[1] - n))
    print("\nforward max |dE|,|dN| vs pyproj (m):", {k: f"{v:.3e}" for k, v in worst.items()})
    print("utm crate, same points (m):        ", {k: f"{v:.3e}" for k, v in worst_crate.items()})
    assert max(worst.values()) <= FWD_TOL_M


def test_refusals(geo_case):
    rows, *_, out = geo_case
    tail = out["forward"][len(rows):]
    assert tail == [None, None, None, None]
    assert out["inverse"][-2:] == [None, None]
    assert out["mercator"][-1] is None


def test_inverse_utm_matches_pyproj(geo_case):
    _, _, inv_rows, inv_truth, *_, out = geo_case
    got = out["inverse"][: len(inv_rows)]
    worst_truth = worst_proj = 0.0
    for (epsg, e, n), (lat, lon), g in zip(inv_rows, inv_truth, got):
        assert g is not None, (epsg, e, n)
        plon, plat = transformer(f"EPSG:{epsg}", "EPSG:4326").transform(e, n)
        dlon = lambda a, b: abs(((a - b + 180.0) % 360.0) - 180.0)
        worst_proj = max(worst_proj, abs(g[0] - plat), dlon(g[1], plon))
        worst_truth = max(worst_truth, abs(g[0] - lat), dlon(g[1], lon))
    print(f"\ninverse max error (deg): vs pyproj inverse {worst_proj:.3e}, "
          f"vs original lat/lon {worst_truth:.3e}  ({len(inv_rows)} points)")
    assert worst_proj <= INV_TOL_DEG
    assert worst_truth <= INV_TOL_DEG


def test_web_mercator_matches_pyproj(geo_case):
    *_, merc, merc_inv, out = geo_case
    t = transformer("EPSG:4326", "EPSG:3857")
    worst_f = max(max(abs(g[0] - x), abs(g[1] - y))
                  for (lat, lon), g in zip(merc, out["mercator"]) for x, y in [t.transform(lon, lat)])
    worst_i = max(max(abs(g[0] - lat), abs(g[1] - lon))
                  for (lat, lon), g in zip(merc, out["mercator_inverse"]))
    print(f"\nweb mercator: forward max {worst_f:.3e} m, inverse max {worst_i:.3e} deg")
    assert worst_f <= FWD_TOL_M
    assert worst_i <= INV_TOL_DEG
