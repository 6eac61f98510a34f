"""Shared helpers for the oracle tests: run one of skyloc's `oracle_*` bridge
binaries (crate `skyloc-tools`, `tools/src/bin/`) on a JSON payload and return
its JSON answer.

Each bridge reads one JSON object on stdin and writes one JSON object on
stdout. The binaries are built once per session with
`cargo build -p skyloc-tools --bins`.
"""
import json
import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
DATA = pathlib.Path(os.environ.get("SKYLOC_DATA", ROOT.parent / "shared" / "data"))


def _target_dir() -> pathlib.Path:
    return pathlib.Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))


@pytest.fixture(scope="session")
def oracle_bins():
    subprocess.run(
        ["cargo", "build", "--quiet", "-p", "skyloc-tools", "--bins"], cwd=ROOT, check=True
    )
    return _target_dir() / "debug"


@pytest.fixture(scope="session")
def run_oracle(oracle_bins):
    def run(bridge: str, payload: dict) -> dict:
        out = subprocess.run(
            [str(oracle_bins / bridge)],
            input=json.dumps(payload).encode(),
            capture_output=True,
            check=False,
        )
        if out.returncode != 0:
            raise AssertionError(f"{bridge} failed: {out.stderr.decode()}")
        return json.loads(out.stdout)

    return run


@pytest.fixture(scope="session")
def data_dir():
    if not DATA.is_dir():
        raise AssertionError(f"real data folder {DATA} is missing (set SKYLOC_DATA)")
    return DATA
