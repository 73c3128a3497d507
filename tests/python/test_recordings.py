"""Recordings of a real `jamrec run`, read back by independent tools.

- the MCAP file, decoded message by message with the official `mcap` reader
  and `mcap-protobuf-support` (schemas from the file's own FileDescriptorSet),
  against the JSON Lines copy of the same run: same topics, same counts, same
  values, doubles bit for bit;
- the Rerun files (`run --rerun-save` and `view --save`) with the `rerun` CLI
  (`rrd verify`, `rrd stats`, `rrd print`) and the SDK's RRD reader;
- a recording cut short: `jamrec inspect` calls it incomplete and still counts
  what is there, and the `mcap` reader reads up to the cut, then fails;
- Rerun's own MCAP importer (`rerun mcap convert`): one entity per topic whose
  `jamrec.v1.<Type>:message` column holds every message of the topic, field
  for field, on the `message_log_time` / `message_publish_time` timelines.

Run through scripts/python-tests.sh (venv, pinned versions, JAMREC_BIN).
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import struct
import subprocess
import sys
from collections import Counter
from pathlib import Path

import duckdb
import polars as pl
import pytest
from google.protobuf.descriptor import FieldDescriptor
from mcap.reader import NonSeekingReader, make_reader
from mcap_protobuf.decoder import DecoderFactory

JAMREC = os.environ.get("JAMREC_BIN") or str(
    Path(os.environ.get("CARGO_TARGET_DIR", Path.home() / ".cache/jamrec-target")) / "release/jamrec"
)
RERUN = shutil.which("rerun", path=str(Path(sys.executable).parent)) or shutil.which("rerun")

TOPIC_TYPES = {
    "/run/header": "jamrec.v1.RunHeader",
    "/compression/step": "jamrec.v1.CompressionStep",
    "/packing/state": "jamrec.v1.PackingState",
    "/contacts/change": "jamrec.v1.ContactChange",
    "/packing/displacement": "jamrec.v1.DisplacementField",
    "/moduli": "jamrec.v1.Moduli",
    "/run/end": "jamrec.v1.RunEnd",
}
# Every run emits these; /contacts/change only when the contact network
# changes, which it does (8 times) in the run below.
ALWAYS = set(TOPIC_TYPES) - {"/contacts/change"}

N = 16
# About 3 s: 9 accepted states, ~2800 compression steps, 8 bracketed changes.
RUN_ARGS = ["--n", str(N), "--p-min", "1e-6", "--p-max", "1e-2", "--per-decade", "2", "--quiet", "--no-timings"]
RUN_ID = f"d2-n{N}-a2000-s1"

# The phases of the schema's Phase enum.
PHASE_LADDER = 3


def sh(*args: str | Path, timeout: float = 300, check: bool = True) -> subprocess.CompletedProcess[str]:
    """Runs a command, returns its output; on failure the assertion shows it."""
    cmd = [str(a) for a in args]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False)
    if check:
        assert p.returncode == 0, f"{' '.join(cmd)} exited {p.returncode}\nstdout:\n{p.stdout}\nstderr:\n{p.stderr}"
    return p


def rerun_cli(*args: str | Path, check: bool = True) -> subprocess.CompletedProcess[str]:
    assert RERUN, "the rerun CLI (rerun-sdk) is not installed"
    return sh(RERUN, *args, check=check)


# ---------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One real run: its MCAP file, JSON Lines copy and Rerun file."""
    d = tmp_path_factory.mktemp("run")
    out = d / "out"
    jsonl = d / "copy.jsonl"
    rrd = d / "run.rrd"
    sh(JAMREC, "run", *RUN_ARGS, "--out", out, "--jsonl", jsonl, "--rerun-save", rrd)
    mcaps = sorted(out.glob("*.mcap"))
    assert [p.name for p in mcaps] == [f"{RUN_ID}.mcap"], f"files in --out: {sorted(p.name for p in out.iterdir())}"
    assert not list(out.glob("*.partial")), "a .partial file was left behind by a completed run"
    assert jsonl.is_file() and rrd.is_file()
    return {"dir": d, "mcap": mcaps[0], "jsonl": jsonl, "rrd": rrd}


@pytest.fixture(scope="module")
def mcap_messages(run: dict[str, Path]) -> list[tuple[str, str, int, object]]:
    """(topic, schema name, log_time, decoded protobuf message) of every message, in file order."""
    rows = []
    with open(run["mcap"], "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        for schema, channel, message, proto in reader.iter_decoded_messages(log_time_order=False):
            assert schema is not None, f"channel {channel.topic} has no schema"
            rows.append((channel.topic, schema.name, message.log_time, proto))
    return rows


@pytest.fixture(scope="module")
def jsonl_messages(run: dict[str, Path]) -> list[tuple[str, dict]]:
    rows = []
    with open(run["jsonl"], encoding="utf-8") as f:
        for n, line in enumerate(f, 1):
            rec = json.loads(line)
            assert set(rec) == {"topic", "message"}, f"line {n}: keys {sorted(rec)}"
            rows.append((rec["topic"], rec["message"]))
    return rows


# ---------------------------------------------------------------- comparison


def bits(x: float) -> bytes:
    return struct.pack("<d", x)


FLOAT_TYPES = {FieldDescriptor.TYPE_DOUBLE, FieldDescriptor.TYPE_FLOAT}
INT_TYPES = {
    FieldDescriptor.TYPE_INT32, FieldDescriptor.TYPE_INT64, FieldDescriptor.TYPE_UINT32,
    FieldDescriptor.TYPE_UINT64, FieldDescriptor.TYPE_SINT32, FieldDescriptor.TYPE_SINT64,
    FieldDescriptor.TYPE_FIXED32, FieldDescriptor.TYPE_FIXED64, FieldDescriptor.TYPE_SFIXED32,
    FieldDescriptor.TYPE_SFIXED64,
}


class Diff:
    """Collects every difference between a protobuf message and its JSON object."""

    def __init__(self) -> None:
        self.problems: list[str] = []
        # Scalar doubles -0.0 in JSON that protobuf, which does not write a
        # scalar equal to its default, necessarily reads back as +0.0.
        self.negative_zeros: list[str] = []
        self.compared_floats = 0

    def scalar(self, path: str, fd: FieldDescriptor, pv: object, jv: object, repeated: bool) -> None:
        if fd.type in FLOAT_TYPES:
            if not isinstance(jv, (float, int)) or isinstance(jv, bool):
                self.problems.append(f"{path}: JSON {jv!r} is not a number (protobuf {pv!r})")
                return
            self.compared_floats += 1
            if isinstance(jv, int):
                # An integral JSON number for a double: still exact if it converts.
                jv = float(jv)
            if bits(pv) != bits(jv):
                if not repeated and jv == 0.0 and math.copysign(1.0, jv) < 0 and bits(pv) == bits(0.0):
                    self.negative_zeros.append(path)
                else:
                    self.problems.append(f"{path}: protobuf {pv!r} ({bits(pv).hex()}) != JSON {jv!r} ({bits(jv).hex()})")
        elif fd.type in INT_TYPES or fd.type == FieldDescriptor.TYPE_ENUM:
            if not isinstance(jv, int) or isinstance(jv, bool) or pv != jv:
                self.problems.append(f"{path}: protobuf {pv!r} != JSON {jv!r}")
        elif fd.type == FieldDescriptor.TYPE_BOOL:
            if jv is not pv:
                self.problems.append(f"{path}: protobuf {pv!r} != JSON {jv!r}")
        elif fd.type == FieldDescriptor.TYPE_STRING:
            if pv != jv:
                self.problems.append(f"{path}: protobuf {pv!r} != JSON {jv!r}")
        else:
            self.problems.append(f"{path}: unexpected field type {fd.type}")

    def message(self, path: str, pm: object, jm: object) -> None:
        if not isinstance(jm, dict):
            self.problems.append(f"{path}: JSON {type(jm).__name__} where a message is expected")
            return
        fields = pm.DESCRIPTOR.fields
        names = {fd.name for fd in fields}
        for extra in sorted(set(jm) - names):
            self.problems.append(f"{path}.{extra}: in JSON, not a field of {pm.DESCRIPTOR.full_name}")
        for fd in fields:
            p = f"{path}.{fd.name}"
            jv = jm.get(fd.name)
            if fd.is_repeated:
                pv = list(getattr(pm, fd.name))
                jv = [] if jv is None else jv
                if not isinstance(jv, list) or len(jv) != len(pv):
                    self.problems.append(f"{p}: protobuf has {len(pv)} elements, JSON {jv!r:.80}")
                    continue
                for k, (a, b) in enumerate(zip(pv, jv)):
                    if fd.type == FieldDescriptor.TYPE_MESSAGE:
                        self.message(f"{p}[{k}]", a, b)
                    else:
                        self.scalar(f"{p}[{k}]", fd, a, b, repeated=True)
            elif fd.type == FieldDescriptor.TYPE_MESSAGE:
                present = pm.HasField(fd.name)
                if jv is None:
                    if present:
                        self.problems.append(f"{p}: set in protobuf, absent/null in JSON")
                elif not present:
                    self.problems.append(f"{p}: absent in protobuf, {jv!r:.80} in JSON")
                else:
                    self.message(p, getattr(pm, fd.name), jv)
            elif fd.has_presence:  # proto3 `optional` scalar
                present = pm.HasField(fd.name)
                if jv is None:
                    if present:
                        self.problems.append(f"{p}: {getattr(pm, fd.name)!r} in protobuf, absent/null in JSON")
                elif not present:
                    self.problems.append(f"{p}: unset in protobuf, {jv!r} in JSON")
                else:
                    self.scalar(p, fd, getattr(pm, fd.name), jv, repeated=False)
            else:
                if fd.name not in jm:
                    self.problems.append(f"{p}: missing in JSON (protobuf {getattr(pm, fd.name)!r:.80})")
                    continue
                self.scalar(p, fd, getattr(pm, fd.name), jv, repeated=False)


# ---------------------------------------------------------------- (a) MCAP vs JSON Lines


def test_mcap_layout(run: dict[str, Path]) -> None:
    """Channels, schemas and encodings as the format promises."""
    with open(run["mcap"], "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None, "a complete recording has a summary section"
        channels = {c.topic: c for c in summary.channels.values()}
        assert set(channels) <= set(TOPIC_TYPES), f"unknown topics {set(channels) - set(TOPIC_TYPES)}"
        assert ALWAYS <= set(channels), f"missing channels {ALWAYS - set(channels)}"
        for topic, c in channels.items():
            schema = summary.schemas[c.schema_id]
            assert c.message_encoding == "protobuf", topic
            assert schema.encoding == "protobuf", topic
            assert schema.name == TOPIC_TYPES[topic], topic
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        assert "jamrec" in metadata, f"metadata records: {sorted(metadata)}"
        assert summary.statistics is not None
        counted = sum(summary.statistics.channel_message_counts.values())
        assert counted == summary.statistics.message_count


def test_mcap_decodes_and_matches_jsonl(mcap_messages: list, jsonl_messages: list) -> None:
    m_topics = Counter(t for t, _, _, _ in mcap_messages)
    j_topics = Counter(t for t, _ in jsonl_messages)
    assert set(m_topics) == set(j_topics), (m_topics, j_topics)
    assert set(m_topics) == set(TOPIC_TYPES), f"missing topics {set(TOPIC_TYPES) - set(m_topics)}"
    assert m_topics == j_topics
    assert [t for t, *_ in mcap_messages] == [t for t, _ in jsonl_messages], "same messages, same order"
    assert m_topics["/run/header"] == 1 and m_topics["/run/end"] == 1
    assert mcap_messages[0][0] == "/run/header" and mcap_messages[-1][0] == "/run/end"

    diff = Diff()
    for k, ((topic, schema, _, proto), (_, js)) in enumerate(zip(mcap_messages, jsonl_messages)):
        assert schema == TOPIC_TYPES[topic]
        assert proto.DESCRIPTOR.full_name == schema
        diff.message(f"#{k} {topic}", proto, js)
    assert not diff.problems, f"{len(diff.problems)} differences, first ones:\n" + "\n".join(diff.problems[:30])
    assert diff.compared_floats > 1000
    if diff.negative_zeros:
        # Documented in crates/jamrec-msg/src/record/message.rs; say so in the test log.
        print(f"note: {len(diff.negative_zeros)} scalar -0.0 read back as +0.0: {diff.negative_zeros[:5]}")

    log_times = [t for _, _, t, _ in mcap_messages]
    assert log_times == sorted(log_times), "log_time (the step clock) is monotone"


def test_values_explicitly(mcap_messages: list, jsonl_messages: list) -> None:
    """The physics fields named one by one (the generic comparison covers them too)."""
    header = mcap_messages[0][3]
    assert header.run_id == RUN_ID
    assert (header.dim, header.n) == (2, N)
    assert len(header.diameters) == N
    states = [(p, j) for (t, _, _, p), (_, j) in zip(mcap_messages, jsonl_messages) if t == "/packing/state"]
    moduli = [(p, j) for (t, _, _, p), (_, j) in zip(mcap_messages, jsonl_messages) if t == "/moduli"]
    assert states and moduli
    for p, j in states:
        assert len(p.positions) == N * 2
        assert bits(p.pressure) == bits(j["pressure"]) and bits(p.phi) == bits(j["phi"])
        assert [bits(x) for x in p.positions] == [bits(x) for x in j["positions"]]
        assert p.pressure > 0 and 0.5 < p.phi < 1.0
    for p, j in moduli:
        assert bits(p.g) == bits(j["g"]) and bits(p.bulk) == bits(j["bulk"])
        assert bits(p.pressure) == bits(j["pressure"])
    end = mcap_messages[-1][3]
    assert end.n_states == sum(1 for p, _ in states if p.phase == PHASE_LADDER)
    assert end.n_steps == sum(1 for t, *_ in mcap_messages if t == "/compression/step")


def test_tables_agree(run: dict[str, Path], mcap_messages: list) -> None:
    """The same run seen as tables: duckdb over the JSON Lines, polars over the MCAP."""
    counts = dict(
        duckdb.execute(
            "select topic, count(*) from read_json(?, format='newline_delimited', columns={'topic': 'VARCHAR'}) "
            "group by topic",
            [str(run["jsonl"])],
        ).fetchall()
    )
    assert counts == dict(Counter(t for t, *_ in mcap_messages))

    header = mcap_messages[0][3]
    ladder = pl.DataFrame(
        [
            {"state_index": p.state_index, "target_index": p.target_index, "pressure_target": p.pressure_target,
             "pressure": p.pressure, "window_missed": p.window_missed}
            for t, _, _, p in mcap_messages
            if t == "/packing/state" and p.phase == PHASE_LADDER
        ]
    )
    assert ladder["state_index"].to_list() == list(range(ladder.height))
    assert ladder["pressure"].is_sorted(), "P grows along the ladder"
    ok = ladder.filter(~pl.col("window_missed"))
    assert (ok["pressure"] > ok["pressure_target"]).all()
    assert (ok["pressure"] <= (1 + header.zeta) * ok["pressure_target"]).all()


# ---------------------------------------------------------------- (b, c) Rerun files

ENTITIES = ["/packing/particles", "/packing/contacts", "/series/G"]


def check_rrd(path: Path) -> None:
    v = rerun_cli("rrd", "verify", path)
    assert "verified without error" in v.stdout + v.stderr, v.stdout + v.stderr
    stats = rerun_cli("rrd", "stats", path).stdout
    printed = rerun_cli("rrd", "print", path).stdout
    for e in ENTITIES + ["/packing/box", "/packing/displacement", "/series/phi", "/series/B"]:
        assert re.search(rf"^{re.escape(e)}: \d+$", stats, re.M), f"`rerun rrd stats {path}` lacks {e}:\n{stats}"
        assert f" - {e} - " in printed, f"`rerun rrd print {path}` lacks {e}"


def rrd_series(path: Path, entity: str) -> list[tuple[int, float]]:
    """(state, value) of a scalar series, through the SDK's RRD reader (pyarrow)."""
    import rerun.experimental as rx

    out = []
    reader = rx.RrdReader(path)
    assert len(reader.recordings()) == 1
    for chunk in reader.stream():
        if chunk.entity_path != entity:
            continue
        rb = chunk.to_record_batch()
        for state, scalars in zip(rb.column("state").to_pylist(), rb.column("Scalars:scalars").to_pylist()):
            out.append((state, scalars[0]))
    return sorted(out)


def rrd_rows(path: Path) -> dict[str, list[dict]]:
    """Every row of every data entity (blueprint and properties left out),
    without its row id and `log_time`, sorted: what the recording says."""
    import rerun.experimental as rx

    out: dict[str, list[dict]] = {}
    for chunk in rx.RrdReader(path).stream():
        e = chunk.entity_path
        if e.startswith(("/view", "/container", "/viewport", "/__properties")):
            continue
        rb = chunk.to_record_batch()
        cols = {n: rb.column(n).to_pylist() for n in rb.schema.names if n not in ("rerun.controls.RowId", "log_time")}
        out.setdefault(e, []).extend({n: v[i] for n, v in cols.items()} for i in range(rb.num_rows))
    return {e: sorted(rows, key=repr) for e, rows in out.items()}


def rgba(c: tuple[int, int, int]) -> int:
    return (c[0] << 24) | (c[1] << 16) | (c[2] << 8) | 0xFF


def test_run_rrd_entities(run: dict[str, Path], mcap_messages: list) -> None:
    """The spatial entities show each accepted state: particles, colours, contacts."""
    rows = rrd_rows(run["rrd"])
    particles = {r["state"]: r for r in rows["/packing/particles"]}
    contacts = {r["state"]: r for r in rows["/packing/contacts"]}
    states = [p for t, _, _, p in mcap_messages if t == "/packing/state" and p.phase == PHASE_LADDER]
    assert sorted(particles) == sorted(contacts) == [s.state_index for s in states]
    for s in states:
        row = particles[s.state_index]
        pos = row["Points2D:positions"]
        assert len(pos) == N
        assert all(-1e-5 <= x <= s.box_len * (1 + 1e-6) for xy in pos for x in xy), "wrapped into the cell"
        assert row["Points2D:radii"] == [struct.unpack("<f", struct.pack("<f", d / 2))[0] for d in s.diameters]
        colours = Counter(row["Points2D:colors"])
        small = min(s.diameters)
        n_small = sum(1 for i, d in enumerate(s.diameters) if d <= small * 1.0001 and i not in s.rattlers)
        assert colours[rgba((160, 160, 160))] == len(s.rattlers)
        assert colours[rgba((66, 133, 244))] == n_small
        assert colours[rgba((244, 160, 0))] == N - n_small - len(s.rattlers)
        strips = contacts[s.state_index]["LineStrips2D:strips"]
        assert len(strips) == len(s.contact_i) == s.n_contacts


def test_view_rrd_equals_run_rrd(run: dict[str, Path]) -> None:
    """`jamrec view` of the MCAP file holds the same data as the live `--rerun-save`
    (`rerun rrd compare` cannot tell: chunking and blueprint ids differ)."""
    view = run["dir"] / "view-same.rrd"
    sh(JAMREC, "view", run["mcap"], "--save", view)
    a, b = rrd_rows(run["rrd"]), rrd_rows(view)
    assert sorted(a) == sorted(b)
    for e in a:
        assert a[e] == b[e], f"{e}: {len(a[e])} rows live, {len(b[e])} from view"


def ladder_moduli(mcap_messages: list) -> list[tuple[int, float, float]]:
    return [(p.state_index, p.g, p.bulk) for t, _, _, p in mcap_messages if t == "/moduli" and p.phase == PHASE_LADDER]


def test_run_rrd(run: dict[str, Path], mcap_messages: list) -> None:
    check_rrd(run["rrd"])
    m = ladder_moduli(mcap_messages)
    assert rrd_series(run["rrd"], "/series/G") == [(k, g) for k, g, _ in m]
    assert rrd_series(run["rrd"], "/series/B") == [(k, b) for k, _, b in m]


def test_view_rrd(run: dict[str, Path], mcap_messages: list) -> None:
    view = run["dir"] / "view.rrd"
    sh(JAMREC, "view", run["mcap"], "--save", view)
    check_rrd(view)
    m = ladder_moduli(mcap_messages)
    assert rrd_series(view, "/series/G") == [(k, g) for k, g, _ in m]


# ---------------------------------------------------------------- (d) a recording cut short


def data_section_end(path: Path) -> int:
    """Where the data section ends: after the last chunk and its message indexes."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.chunk_indexes
    return max(c.chunk_start_offset + c.chunk_length + c.message_index_length for c in summary.chunk_indexes)


@pytest.mark.parametrize("where", ["file", "data"])
def test_truncated_mcap(run: dict[str, Path], mcap_messages: list, where: str) -> None:
    """Cut at 60 % of the file, and at 60 % of its data section.

    The summary section (schemas, indexes, statistics) is a large share of a
    small recording, so 60 % of the file can keep every message; 60 % of the
    data section always loses some.
    """
    data = run["mcap"].read_bytes()
    end = len(data) if where == "file" else data_section_end(run["mcap"])
    cut = run["dir"] / f"{RUN_ID}-cut-{where}.mcap"
    cut.write_bytes(data[: int(end * 0.6)])
    in_data = int(end * 0.6) < data_section_end(run["mcap"])
    print(f"note: {where}: cut at {int(end * 0.6)} of {len(data)} bytes (data section ends at {data_section_end(run['mcap'])})")

    full = json.loads(sh(JAMREC, "inspect", run["mcap"], "--json").stdout)
    assert full["complete"] is True and full["messages"] == len(mcap_messages)
    p = sh(JAMREC, "inspect", cut, "--json", check=False)
    # A finished recording's name that ends early is damaged: the report,
    # then one error line, exit 3 (README, exit codes).
    assert p.returncode == 3, f"jamrec inspect of a cut file exited {p.returncode}: {p.stderr}"
    assert p.stderr.startswith("error: ") and p.stderr.count("\n") <= 1, p.stderr
    assert "damaged" in p.stderr, p.stderr
    info = json.loads(p.stdout)
    assert info["complete"] is False, info
    assert info["run_id"] == RUN_ID
    assert info["damage"], info
    assert 0 < info["messages"] <= full["messages"]
    if in_data:
        assert info["messages"] < full["messages"], (info["messages"], full["messages"])
    print(f"note: {where}: jamrec inspect: {info['messages']} of {full['messages']} messages; damage: {info['damage']}")

    read = []
    with open(cut, "rb") as f:
        reader = NonSeekingReader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        with pytest.raises(Exception) as err:  # noqa: PT011 (the reader raises several kinds)
            for _, channel, _, proto in reader.iter_decoded_messages(log_time_order=False):
                read.append((channel.topic, proto))
    print(f"note: {where}: mcap NonSeekingReader read {len(read)} messages, then {type(err.value).__name__}: {err.value}")
    assert 0 < len(read) <= len(mcap_messages)
    if in_data:
        assert len(read) < len(mcap_messages)
    # What was read before the cut is the start of the whole file, unchanged.
    assert [(t, p.SerializeToString()) for t, p in read] == [
        (t, p.SerializeToString()) for t, _, _, p in mcap_messages[: len(read)]
    ]
    # jamrec recovers what the streaming reader does.
    assert info["messages"] == len(read)
    # and a crash record can still be watched.
    rrd = run["dir"] / f"{RUN_ID}-cut-{where}.rrd"
    sh(JAMREC, "view", cut, "--save", rrd)
    rerun_cli("rrd", "verify", rrd)


# ---------------------------------------------------------------- (e) Rerun's own MCAP importer

# Besides one entity per topic, `rerun mcap convert` writes the file's
# metadata records and its summary statistics.
MCAP_FILE_ENTITIES = {"/__mcap_metadata", "/__mcap_properties"}


def importer_struct(pm: object) -> dict:
    """A protobuf message as Rerun's protobuf decoder stores it, read back by
    pyarrow: nested messages as structs (None when unset), enums as
    `{name, value}`, repeated fields as lists (None when empty), proto3
    `optional` scalars None when unset; floats as their bits, so that equal
    means bit-identical."""

    def one(fd: FieldDescriptor, v: object) -> object:
        if fd.type == FieldDescriptor.TYPE_MESSAGE:
            return importer_struct(v)
        if fd.type == FieldDescriptor.TYPE_ENUM:
            return {"name": fd.enum_type.values_by_number[v].name, "value": v}
        return bits(v) if fd.type in FLOAT_TYPES else v

    out = {}
    for fd in pm.DESCRIPTOR.fields:
        v = getattr(pm, fd.name)
        if fd.is_repeated:
            out[fd.name] = [one(fd, x) for x in v] or None
        elif fd.has_presence and not pm.HasField(fd.name):
            out[fd.name] = None
        else:
            out[fd.name] = one(fd, v)
    return out


def float_bits(v: object) -> object:
    """pyarrow's reading of a row with every float as its bits."""
    if isinstance(v, float):
        return bits(v)
    if isinstance(v, list):
        return [float_bits(x) for x in v]
    if isinstance(v, dict):
        return {k: float_bits(x) for k, x in v.items()}
    return v


@pytest.fixture(scope="module")
def imported(run: dict[str, Path]) -> tuple[Path, str]:
    """`rerun mcap convert` of the run: the .rrd and what the command logged."""
    rrd = run["dir"] / "imported.rrd"
    p = rerun_cli("mcap", "convert", run["mcap"], "-o", rrd)
    return rrd, p.stdout + p.stderr


def imported_rows(rrd: Path) -> tuple[dict[str, list[tuple[int, int, dict]]], dict[str, dict]]:
    """Through the SDK's RRD reader: per entity, (log_time, publish_time,
    message) of every row holding a `jamrec.v1` message, in log_time order;
    and per entity its static columns (channel and schema, file metadata,
    statistics)."""
    import pyarrow as pa
    import rerun.experimental as rx

    messages: dict[str, list[tuple[int, int, dict]]] = {}
    static: dict[str, dict] = {}
    for chunk in rx.RrdReader(rrd).stream():
        rb = chunk.to_record_batch()
        e = chunk.entity_path
        columns = [n for n in rb.schema.names if n.startswith("jamrec.v1.")]
        if chunk.is_static:
            static.setdefault(e, {}).update(
                {n: rb.column(n).to_pylist() for n in rb.schema.names if n != "rerun.controls.RowId"}
            )
            continue
        assert len(columns) == 1, f"{e}: {rb.schema.names}"
        log = rb.column("message_log_time").cast(pa.int64()).to_pylist()
        publish = rb.column("message_publish_time").cast(pa.int64()).to_pylist()
        for t, p, m in zip(log, publish, rb.column(columns[0]).to_pylist()):
            assert m is not None and len(m) == 1, f"{e}: one message a row"
            messages.setdefault(f"{e}\t{columns[0]}", []).append((t, p, float_bits(m[0])))
    return {k: sorted(v, key=lambda r: r[0]) for k, v in messages.items()}, static


def test_rerun_mcap_convert_entities(run: dict[str, Path], imported: tuple[Path, str]) -> None:
    """One entity per topic plus the two file-level ones, in the converter's
    report and in `rerun rrd stats`; each topic's message component is named
    after its schema."""
    rrd, log = imported
    check = rerun_cli("rrd", "verify", rrd)
    assert "verified without error" in check.stdout + check.stderr
    listed = set(re.findall(r"^\s+(/[\w/]+),$", log, re.M))
    assert listed == set(TOPIC_TYPES) | MCAP_FILE_ENTITIES, log
    stats = rerun_cli("rrd", "stats", rrd).stdout
    per_entity = stats.split("Num chunks per entity", 1)[1].split("\n\n", 1)[0]
    assert set(re.findall(r"^(/\S+): \d+$", per_entity, re.M)) == set(TOPIC_TYPES) | MCAP_FILE_ENTITIES, stats
    for schema in TOPIC_TYPES.values():
        assert re.search(rf"^{re.escape(schema)}:message: \d+$", stats, re.M), f"{schema}:message not in\n{stats}"


def test_rerun_mcap_convert_holds_every_message(
    run: dict[str, Path], mcap_messages: list, imported: tuple[Path, str]
) -> None:
    """Per topic the importer's rows against the `mcap` reader: same count,
    same log and publish times, every field equal (floats bit for bit)."""
    rrd, _ = imported
    rows, static = imported_rows(rrd)
    with open(run["mcap"], "rb") as f:
        reader = make_reader(f)
        times = [(c.topic, m.log_time, m.publish_time) for _, c, m in reader.iter_messages(log_time_order=False)]
        summary = reader.get_summary()
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert [(t, lt) for t, lt, _ in times] == [(t, lt) for t, _, lt, _ in mcap_messages]

    want: dict[str, list[tuple[int, int, dict]]] = {}
    for (topic, schema, _, proto), (_, log_time, publish_time) in zip(mcap_messages, times):
        want.setdefault(f"{topic}\t{schema}:message", []).append((log_time, publish_time, importer_struct(proto)))
    assert sorted(rows) == sorted(want)
    counts = {k.split("\t")[0]: len(v) for k, v in rows.items()}
    assert counts == dict(Counter(t for t, *_ in mcap_messages)), counts
    print(f"note: rerun mcap convert: messages per entity {counts}")
    for key, w in want.items():
        got = rows[key]
        assert [r[:2] for r in got] == [r[:2] for r in sorted(w, key=lambda r: r[0])], f"{key}: times"
        bad = [k for k, (a, b) in enumerate(zip(got, sorted(w, key=lambda r: r[0]))) if a != b]
        assert not bad, f"{key}: {len(bad)} of {len(w)} messages differ, first #{bad[0]}:\n{got[bad[0]]}\n{w[bad[0]]}"

    # Static: the channel and schema of each topic, the file's metadata
    # record and its statistics.
    for topic, schema in TOPIC_TYPES.items():
        assert static[topic]["McapChannel:topic"] == [[topic]]
        assert static[topic]["McapSchema:name"] == [[schema]]
        assert static[topic]["McapChannel:message_encoding"] == [["protobuf"]]
    record = static["/__mcap_metadata"]["jamrec"][0][0]
    assert {kv["first"]: kv["second"] for kv in record} == metadata["jamrec"]
    by_id = {c.id: c.topic for c in summary.channels.values()}
    message_counts = static["/__mcap_properties"]["McapStatistics:channel_message_counts"][0][0]
    assert {by_id[x["channel_id"]]: x["message_count"] for x in message_counts} == counts
    assert static["/__mcap_properties"]["McapStatistics:message_count"] == [[len(mcap_messages)]]
