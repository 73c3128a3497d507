"""The Parquet archive of `jamreplay archive`, read by pyarrow, polars and
DuckDB, checked against the JSON Lines copies of the same runs; and
`jamreplay report` producing its files.

Run through scripts/python-tests.sh (venv, pinned versions, JAMREC_BIN).
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import duckdb
import polars as pl
import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest

JAMREC = os.environ.get("JAMREC_BIN") or str(
    Path(os.environ.get("CARGO_TARGET_DIR", Path.home() / ".cache/jamrec-target")) / "release/jamrec"
)
JAMREPLAY = str(Path(JAMREC).with_name("jamreplay"))

# Two sizes, two seeds each: four short trajectories (about 2 s each).
RUNS = [(16, 1), (16, 2), (32, 1), (32, 2)]
ARGS = ["--p-min", "1e-6", "--p-max", "1e-3", "--per-decade", "3", "--quiet", "--no-timings"]


@pytest.fixture(scope="module")
def ensemble(tmp_path_factory):
    root = tmp_path_factory.mktemp("ens")
    copies = {}
    for n, seed in RUNS:
        copy = root / f"n{n}-s{seed}.jsonl"
        subprocess.run(
            [JAMREC, "run", "--n", str(n), "--seed", str(seed), *ARGS, "--out", str(root / "runs"), "--jsonl", str(copy)],
            check=True,
        )
        copies[f"d2-n{n}-a2000-s{seed}"] = [json.loads(line) for line in copy.read_text().splitlines()]
    dataset = root / "dataset"
    subprocess.run([JAMREPLAY, "archive", str(root / "runs"), "--out", str(dataset)], check=True, capture_output=True)
    return root, dataset, copies


def states_of(records):
    return [r["message"] for r in records if r["topic"] == "/packing/state" and r["message"].get("phase") == 3]


def test_pyarrow_reads_the_hive_partitions_and_the_run_headers(ensemble):
    _, dataset, copies = ensemble
    states = ds.dataset(dataset / "states", format="parquet", partitioning="hive").to_table()
    expected = sum(len(states_of(r)) for r in copies.values())
    assert states.num_rows == expected
    assert set(states.column("n").to_pylist()) == {16, 32}
    assert set(states.column("alpha_milli").to_pylist()) == {2000}
    # Positions are lists of fixed-size 2-vectors; stress a fixed-size list of 4.
    row = states.slice(0, 1).to_pylist()[0]
    assert len(row["stress"]) == 4
    assert all(len(p) == 2 for p in row["positions"])
    # The run headers travel as file metadata.
    part = next((dataset / "runs").rglob("*.parquet"))
    meta = pq.read_metadata(part).metadata
    headers = json.loads(meta[b"jamrec.run_headers"])
    assert {h["run_id"] for h in headers} <= set(copies)


def test_polars_values_equal_the_recordings(ensemble):
    _, dataset, copies = ensemble
    df = pl.read_parquet(str(dataset / "states" / "**" / "*.parquet"), hive_partitioning=True)
    for run_id, records in copies.items():
        want = [(s["state_index"], s["pressure"], s["phi"]) for s in states_of(records)]
        got = (
            df.filter(pl.col("run_id") == run_id)
            .sort("state_index")
            .select(["state_index", "pressure", "phi"])
            .rows()
        )
        assert [tuple(x) for x in got] == want, run_id
    moduli = pl.read_parquet(str(dataset / "moduli" / "**" / "*.parquet"), hive_partitioning=True)
    for run_id, records in copies.items():
        g = [r["message"]["g"] for r in records if r["topic"] == "/moduli" and r["message"].get("phase") == 3]
        assert moduli.filter(pl.col("run_id") == run_id).sort("state_index")["g"].to_list() == g


def test_duckdb_counts_every_table(ensemble):
    _, dataset, copies = ensemble
    con = duckdb.connect()
    runs = con.execute(f"select count(*) from read_parquet('{dataset}/runs/**/*.parquet', hive_partitioning=true)").fetchone()[0]
    assert runs == len(RUNS)
    steps = con.execute(f"select count(*) from read_parquet('{dataset}/steps/**/*.parquet', hive_partitioning=true)").fetchone()[0]
    assert steps == sum(1 for r in copies.values() for x in r if x["topic"] == "/compression/step")
    changes = con.execute(
        f"select count(*) from read_parquet('{dataset}/changes/**/*.parquet', hive_partitioning=true)"
    ).fetchone()[0]
    assert changes == sum(1 for r in copies.values() for x in r if x["topic"] == "/contacts/change")
    kinds = {k for (k,) in con.execute(f"select distinct kind from read_parquet('{dataset}/changes/**/*.parquet')").fetchall()}
    assert kinds <= {"point", "jump"}
    fams = con.execute(
        f"select n, count(*) from read_parquet('{dataset}/families/**/*.parquet', hive_partitioning=true) group by n order by n"
    ).fetchall()
    assert [n for n, _ in fams] == [16, 32]


def test_report_writes_its_figures_tables_and_index(ensemble, tmp_path):
    root, _, _ = ensemble
    out = tmp_path / "report"
    subprocess.run([JAMREPLAY, "report", str(root / "runs"), "--out", str(out)], check=True, capture_output=True)
    md = (out / "report.md").read_text()
    for name in ["families", "changes", "decompose", "fit", "ensemble"]:
        assert (out / "tables" / f"{name}.json").stat().st_size > 0
    pngs = sorted((out / "figures").glob("*.png"))
    assert len(pngs) >= 5, pngs
    for png in pngs:
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert png.with_suffix(".svg").exists()
        assert png.name in md
