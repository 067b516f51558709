"""Shared fixtures: the repository, the binaries built by `cargo test --release`, and an
operator store with the coupled cavity's operators (built once per test session)."""

import csv
import os
import pathlib
import subprocess

import numpy as np
import pytest

import bemdem

ROOT = pathlib.Path(__file__).resolve().parents[2]
CASES = ROOT / "data" / "cases"


def binary(name: str) -> pathlib.Path:
    """A binary of the workspace (BEMDEM_BIN_DIR, default target/release)."""
    path = pathlib.Path(os.environ.get("BEMDEM_BIN_DIR", ROOT / "target" / "release")) / name
    if not path.exists():
        pytest.fail(f"{path} is missing: build it with cargo build --release (make test does)")
    return path


def run_binary(case: pathlib.Path, out: pathlib.Path, *args: str) -> None:
    subprocess.run([str(binary("dem-runner")), "run", str(case), "--out", str(out), *args], check=True, capture_output=True)


def read_probes_csv(path: pathlib.Path):
    """probes.csv as (columns, t, {column: values}), every number parsed exactly (float())."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    data = np.array([[float(x) for x in r] for r in body])
    return header[1:], data[:, 0], {c: data[:, k + 1] for k, c in enumerate(header[1:])}


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.ascontiguousarray(a, dtype=np.float64), np.ascontiguousarray(b, dtype=np.float64)
    return a.shape == b.shape and np.array_equal(a.view(np.uint64), b.view(np.uint64))


@pytest.fixture(scope="session")
def cavity_store(tmp_path_factory):
    """A store holding the operators of the coupled cavity at D_ref = 20 cm."""
    store = tmp_path_factory.mktemp("store")
    ops = bemdem.build_operators(CASES / "cavity-coupled-20cm.toml", store=store)
    return store, ops
