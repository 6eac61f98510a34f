"""Shared helpers for the oracle tests: run one of skyloc's `oracle_*` example
binaries on a JSON payload and return its JSON answer.

Each example reads one JSON object on stdin and writes one JSON object on
stdout. The binaries are built once per session with `cargo build --examples`.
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
    subprocess.run(["cargo", "build", "--quiet", "--examples"], cwd=ROOT, check=True)
    return _target_dir() / "debug" / "examples"


@pytest.fixture(scope="session")
def run_oracle(oracle_bins):
    def run(example: str, payload: dict) -> dict:
        out = subprocess.run(
            [str(oracle_bins / example)],
            input=json.dumps(payload).encode(),
            capture_output=True,
            check=False,
        )
        if out.returncode != 0:
            raise AssertionError(f"{example} failed: {out.stderr.decode()}")
        return json.loads(out.stdout)

    return run


@pytest.fixture(scope="session")
def data_dir():
    if not DATA.is_dir():
        raise AssertionError(f"real data folder {DATA} is missing (set SKYLOC_DATA)")
    return DATA
