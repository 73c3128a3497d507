"""The Parquet archive of `jamreplay archive`, read by pyarrow, polars and
DuckDB, checked against the JSON Lines copies of the same runs; the Arrow IPC
archive (`--format arrow`, uncompressed and zstd) read memory-mapped by
pyarrow.ipc and by polars, equal to the Parquet one value for value; and
`jamreplay report` producing its files.

Run through scripts/python-tests.sh (venv, pinned versions, JAMREC_BIN).
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
from pathlib import Path

import duckdb
import polars as pl
import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.ipc
import pyarrow.parquet as pq
import pytest
from polars.testing import assert_frame_equal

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
    assert kinds <= {"point", "jump", "degenerate", "unresolved"}
    fams = con.execute(
        f"select n, count(*) from read_parquet('{dataset}/families/**/*.parquet', hive_partitioning=true) group by n order by n"
    ).fetchall()
    assert [n for n, _ in fams] == [16, 32]


def test_report_writes_its_figures_tables_and_index(ensemble, tmp_path):
    root, _, _ = ensemble
    out = tmp_path / "report"
    subprocess.run([JAMREPLAY, "report", str(root / "runs"), "--out", str(out)], check=True, capture_output=True)
    md = (out / "report.md").read_text()
    for name in ["families", "changes", "decompose", "fit", "ensemble", "claims"]:
        assert (out / "tables" / f"{name}.json").stat().st_size > 0
    pngs = sorted((out / "figures").glob("*.png"))
    assert len(pngs) >= 5, pngs
    for png in pngs:
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert png.with_suffix(".svg").exists()
        assert png.name in md


# ---------------------------------------------------------------- the Arrow IPC archive

TABLES = ["changes", "families", "fits", "moduli", "runs", "states", "steps"]
# The row order within a file is the writer's; across a partitioned table it
# depends on the reader, so whole tables are sorted by these.
KEYS = {
    "runs": ["run_id"],
    "steps": ["run_id", "step"],
    "states": ["run_id", "state_index"],
    "moduli": ["run_id", "state_index"],
    "changes": ["run_id", "change_index"],
    "families": ["run_id", "family"],
    "fits": ["dim", "n", "alpha_milli"],
}


@pytest.fixture(scope="module")
def ipc_archives(ensemble):
    """The Arrow IPC archives of the same runs: uncompressed (the default) and zstd."""
    root, _, _ = ensemble
    out = {}
    for compression in ["none", "zstd"]:
        out[compression] = root / f"dataset-arrow-{compression}"
        args = [] if compression == "none" else ["--compression", "zstd"]
        subprocess.run(
            [JAMREPLAY, "archive", str(root / "runs"), "--out", str(out[compression]), "--format", "arrow", *args],
            check=True,
            capture_output=True,
        )
    return out


@pytest.fixture(params=["none", "zstd"])
def ipc(request, ipc_archives):
    return request.param, ipc_archives[request.param]


def files(root: Path, suffix: str) -> list[Path]:
    return sorted(p.relative_to(root) for p in root.rglob("*") if p.is_file() and p.name.endswith(suffix))


def exact(v):
    """A value with every float replaced by its bits: equal means bit-identical
    (NaN equals a NaN of the same bits, -0.0 differs from 0.0)."""
    if isinstance(v, float):
        return ("f64", struct.pack("<d", v))
    if isinstance(v, list):
        return [exact(x) for x in v]
    if isinstance(v, dict):
        return {k: exact(x) for k, x in v.items()}
    return v


def read_ipc_mmap(path: Path) -> pa.Table:
    """The table of an IPC file read through a memory map (which its
    buffers keep open)."""
    return pa.ipc.open_file(pa.memory_map(str(path), "r")).read_all()


def test_ipc_has_the_parquet_files_tables_and_partitions(ensemble, ipc):
    _, dataset, _ = ensemble
    _, out = ipc
    parquet = files(dataset, ".parquet")
    assert sorted({p.parts[0] for p in parquet}) == TABLES
    assert files(out, ".arrow") == [p.with_suffix(".arrow") for p in parquet]
    assert [p for p in out.rglob("*") if p.is_file() and not p.name.endswith(".arrow")] == [], "nothing else (no temporaries)"


def test_pyarrow_ipc_equals_parquet_file_by_file(ensemble, ipc):
    """Memory-mapped pyarrow.ipc against pyarrow.parquet: same schema, same
    metadata, same rows in the same order, floats bit for bit."""
    _, dataset, _ = ensemble
    _, out = ipc
    compared = 0
    for rel in files(dataset, ".parquet"):
        want = pq.read_table(dataset / rel)
        path = out / rel.with_suffix(".arrow")
        assert pa.ipc.open_file(pa.memory_map(str(path), "r")).num_record_batches == 1
        got = read_ipc_mmap(path)
        assert got.schema.equals(want.schema, check_metadata=False), f"{rel}:\n{got.schema}\n!=\n{want.schema}"
        assert [f.nullable for f in got.schema] == [f.nullable for f in want.schema]
        meta = got.schema.metadata
        assert meta[b"jamrec.table"] == rel.parts[0].encode()
        # Parquet keeps them as the file's key-value metadata (pyarrow leaves
        # them off the schema it reads); IPC as the schema's metadata.
        file_meta = pq.read_metadata(dataset / rel).metadata
        assert {k: v for k, v in file_meta.items() if k != b"ARROW:schema"} == meta, rel
        headers = json.loads(meta[b"jamrec.run_headers"])
        runs = pq.read_table(dataset / "runs" / Path(*rel.parts[1:]))
        assert [h["run_id"] for h in headers] == runs["run_id"].to_pylist()
        assert got.num_rows == want.num_rows > 0
        assert exact(got.to_pylist()) == exact(want.to_pylist()), rel
        compared += got.num_rows
    # Every table of the small ensemble, nearly 1,000 rows (988 on
    # 2026-12-18): a floor that an empty or truncated archive cannot pass.
    assert compared > 500


def test_polars_read_ipc_equals_read_parquet(ensemble, ipc):
    _, dataset, _ = ensemble
    _, out = ipc
    for rel in files(dataset, ".parquet"):
        got = pl.read_ipc(out / rel.with_suffix(".arrow"))
        want = pl.read_parquet(dataset / rel)
        # Same columns, dtypes and order; floats exactly; NaN equal to NaN.
        assert_frame_equal(got, want, check_exact=True)
    for table in TABLES:
        got = pl.scan_ipc(str(out / table / "**" / "*.arrow"), hive_partitioning=True).collect().sort(KEYS[table])
        want = pl.read_parquet(str(dataset / table / "**" / "*.parquet"), hive_partitioning=True).sort(KEYS[table])
        assert_frame_equal(got, want, check_exact=True)


def test_pyarrow_dataset_and_duckdb_over_the_ipc_partitions(ensemble, ipc):
    _, dataset, copies = ensemble
    _, out = ipc
    con = duckdb.connect()
    for table in TABLES:
        arrow = ds.dataset(out / table, format="ipc", partitioning="hive").to_table()
        parquet = ds.dataset(dataset / table, format="parquet", partitioning="hive").to_table()
        keys = [(k, "ascending") for k in KEYS[table]]
        assert exact(arrow.sort_by(keys).to_pylist()) == exact(parquet.sort_by(keys).to_pylist()), table
        # DuckDB scans the pyarrow dataset (it has no reader of its own for Arrow IPC files).
        ipc_ds = ds.dataset(out / table, format="ipc", partitioning="hive")
        n = con.execute("select count(*) from ipc_ds").fetchone()[0]
        m = con.execute(f"select count(*) from read_parquet('{dataset}/{table}/**/*.parquet', hive_partitioning=true)").fetchone()[0]
        assert n == m == parquet.num_rows
    states = ds.dataset(out / "states", format="ipc", partitioning="hive").to_table()
    assert states.num_rows == sum(len(states_of(r)) for r in copies.values())


def test_uncompressed_ipc_is_read_without_a_copy_and_zstd_is_smaller(ipc_archives):
    """Uncompressed: a memory-mapped read allocates nothing (the columns point
    into the map). zstd: the buffers are decompressed into memory, and the
    file is smaller. The steps table: the largest, and it compresses (buffers
    that zstd does not shrink, like the positions of `states`, are stored
    as they are)."""
    rel = Path("steps/dim=2/n=32/alpha_milli=2000/part-0.arrow")
    plain, zstd = ipc_archives["none"] / rel, ipc_archives["zstd"] / rel
    for path, copies in [(plain, False), (zstd, True)]:
        before = pa.total_allocated_bytes()
        table = read_ipc_mmap(path)
        allocated = pa.total_allocated_bytes() - before
        if copies:
            assert allocated > path.stat().st_size, allocated
        else:
            assert allocated == 0, f"{allocated} bytes allocated reading a memory-mapped uncompressed file"
        assert table.num_rows > 0
        del table
    assert zstd.stat().st_size < plain.stat().st_size / 2, (zstd.stat().st_size, plain.stat().st_size)
