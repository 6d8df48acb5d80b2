"""CSV export and its documentation."""

from __future__ import annotations

import csv
import json
import re
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from storetest_helpers import tick_row

from adaptation.engine import ParamChange, Performance
from adaptation.state import AdaptState
from devices.base import Sample
from game.store import SEGMENTS, SessionRecorder, SessionStore
from levels.base import StepResult

DOC = Path(__file__).resolve().parents[2] / "docs" / "data-format.md"


@pytest.fixture
def store(tmp_path: Path):
    s = SessionStore(tmp_path / "s.db")
    yield s
    s.close()


def read_csv(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        return list(reader.fieldnames or []), list(reader)


def test_export_writes_every_value_exactly(store: SessionStore, tmp_path: Path) -> None:
    sid = store.start_session("S01", "probe", "sim", "training", 5, {"k": 1})
    with SessionRecorder(store, sid) as rec:
        rec.event(0.0, "session_start", {"seed": 5})
        for i in range(50):
            rec.record(*tick_row(i))
        rec.param_change(ParamChange(0.05, "assistance", (0.1, -0.2), (0.3, 0.0), "therapist"))
    paths = store.export_csv(sid, tmp_path / "out")
    assert [p.name for p in paths] == [
        "samples.csv",
        "events.csv",
        "param_changes.csv",
        "session.json",
    ]
    header, rows = read_csv(tmp_path / "out" / "samples.csv")
    assert header == [
        "t", "sample_t", "valid",
        "position_0", "position_1", "velocity_0", "velocity_1", "force_0", "force_1",
        "extra_motor",
        "adapt_difficulty_0", "adapt_difficulty_1",
        "adapt_transparency_0", "adapt_transparency_1",
        "adapt_assistance_0", "adapt_assistance_1",
        "error_0", "error_1", "trial_outcome", "signal_speed", "out_i", "out_half",
    ]  # fmt: skip
    assert len(rows) == 50
    for i, row in enumerate(rows):
        t, s, a, r = tick_row(i)
        assert float(row["t"]) == t and float(row["sample_t"]) == s.t and row["valid"] == "1"
        assert [float(row[f"position_{j}"]) for j in (0, 1)] == s.position.tolist()
        assert [float(row[f"force_{j}"]) for j in (0, 1)] == s.force.tolist()
        assert float(row["extra_motor"]) == s.extra["motor"]
        assert [float(row[f"adapt_difficulty_{j}"]) for j in (0, 1)] == list(a.difficulty)
        assert [float(row[f"adapt_assistance_{j}"]) for j in (0, 1)] == list(a.assistance)
        assert [float(row[f"error_{j}"]) for j in (0, 1)] == list(r.perf.error)
        assert row["trial_outcome"] == ""
        assert float(row["out_half"]) == r.outputs["half"]
    _, events = read_csv(tmp_path / "out" / "events.csv")
    assert events == [{"t": "0.0", "kind": "session_start", "data": '{"seed":5}'}]
    _, changes = read_csv(tmp_path / "out" / "param_changes.csv")
    assert changes == [
        {
            "t": "0.05",
            "name": "assistance",
            "source": "therapist",
            "old": "[0.1,-0.2]",
            "new": "[0.3,0.0]",
        }
    ]
    meta = json.loads((tmp_path / "out" / "session.json").read_text())
    assert (meta["id"], meta["seed"], meta["status"], meta["config"]) == (
        sid,
        5,
        "complete",
        {"k": 1},
    )
    assert not list((tmp_path / "out").glob("*.tmp"))


def test_export_fills_gaps_of_changing_layouts(store: SessionStore, tmp_path: Path) -> None:
    sid = store.start_session(None, "probe", "sim", "training", 5, {})
    adapt = AdaptState(damping=(0.004, 0.008))
    s1 = Sample.make(0.0, [1.0], [2.0], [3.0], emg=[4.0, -5.0])
    s2 = Sample.make(0.1, [1.5, 2.5], [0.0, 0.0], [np.nan, np.inf])
    with SessionRecorder(store, sid) as rec:
        rec.record(0.0, s1, adapt, StepResult(Performance(trial_outcome=0.75), outputs={"a": 1}))
        rec.record(0.1, None, adapt, StepResult(Performance()))
        rec.record(0.2, s2, adapt, StepResult(Performance(), outputs={"b": 2.0}))
    store.export_csv(sid, tmp_path)
    header, rows = read_csv(tmp_path / "samples.csv")
    assert header[:5] == ["t", "sample_t", "valid", "position_0", "position_1"]
    assert "emg_1" in header and "adapt_damping_1" in header
    assert header[-2:] == ["out_a", "out_b"]
    first, missing, second = rows
    assert (first["emg_1"], first["position_1"], first["trial_outcome"]) == ("-5.0", "", "0.75")
    assert (first["out_a"], first["out_b"]) == ("1.0", "")
    assert missing["valid"] == "" and missing["position_0"] == "" and missing["sample_t"] == ""
    assert missing["adapt_damping_1"] == "0.008"
    assert (second["force_0"], second["force_1"], second["valid"]) == ("nan", "inf", "0")
    assert second["emg_0"] == ""


def test_export_of_unknown_session_raises(store: SessionStore, tmp_path: Path) -> None:
    with pytest.raises(KeyError):
        store.export_csv(99, tmp_path)


def test_every_table_column_and_csv_group_is_documented(store: SessionStore) -> None:
    doc = DOC.read_text(encoding="utf-8")
    raw = sqlite3.connect(store.path)
    try:
        tables = [r[0] for r in raw.execute("SELECT name FROM sqlite_master WHERE type='table'")]
        for table in tables:
            if table == "sqlite_sequence":
                continue
            section = re.search(rf"### `{table}`\n(.*?)(?=\n### |\n## )", doc, re.S)
            assert section, f"docs/data-format.md has no section for table {table}"
            for col in (r[1] for r in raw.execute(f"PRAGMA table_info({table})")):
                assert f"| `{col}` |" in section.group(1), f"{table}.{col} is not documented"
    finally:
        raw.close()
    for key in SEGMENTS:
        assert f"| `{key}` |" in doc, f"layout segment {key} is not documented"
    csv_section = doc.split("### `samples.csv`", 1)[1].split("### `events.csv`", 1)[0]
    for col in (
        "t", "sample_t", "valid", "position_<i>", "velocity_<i>", "force_<i>", "emg_<i>",
        "extra_<name>", "adapt_difficulty_<i>", "adapt_transparency_<i>",
        "adapt_assistance_<i>", "adapt_damping_<i>", "error_<i>", "trial_outcome",
        "signal_<name>", "out_<name>",
    ):  # fmt: skip
        assert f"| `{col}` |" in csv_section, f"samples.csv column {col} is not documented"


def test_batches_are_exported_sample_by_sample(store: SessionStore, tmp_path: Path) -> None:
    """Every sample of every batch, at its own rate, with its tick; a session without
    batches writes no batches.csv."""
    from devices.base import SampleBatch, SampleBlock

    sid = store.start_session(None, "batches", "sim", "training", 1, {})
    rec = SessionRecorder(store, sid)
    adapt = AdaptState((0.0,), (), (), ())
    rng = np.random.default_rng(3)
    blocks = []
    for k in range(3):
        emg = rng.normal(0.0, 20.0, (4, 8))
        emg[1, 2] = np.nan if k == 1 else emg[1, 2]
        blocks.append(SampleBlock.make((4 * k + 1 + np.arange(4)) / 1200.0, [0.0], [0.0],
                                       [0.5], emg))  # fmt: skip
    batches = [SampleBatch(block=blocks[0]), SampleBatch(), SampleBatch(blocks[1].samples()),
               SampleBatch(block=blocks[2])]  # fmt: skip
    for k, batch in enumerate(batches):
        rec.record(k / 300, batch.latest, adapt, StepResult(Performance()), batch)
    rec.close()
    paths = store.export_csv(sid, tmp_path / "out")
    assert [p.name for p in paths][-1] == "batches.csv"
    header, rows = read_csv(tmp_path / "out" / "batches.csv")
    assert header[:4] == ["tick", "t", "sample_t", "valid"]
    assert header[4:] == ["position_0", "velocity_0", "force_0"] + [f"emg_{i}" for i in range(8)]
    assert len(rows) == 12 and [r["tick"] for r in rows] == ["0"] * 4 + ["2"] * 4 + ["3"] * 4
    expected = [s for b in blocks for s in b.samples()]
    for row, s in zip(rows, expected, strict=True):
        assert float(row["sample_t"]) == s.t and row["valid"] == ("1" if s.valid else "0")
        got = np.array([float(row[f"emg_{i}"]) for i in range(8)])
        np.testing.assert_array_equal(got, s.emg)
        assert float(row["force_0"]) == 0.5
    assert rows[5]["valid"] == "0" and rows[5]["emg_2"] == "nan"
    # no batches: no file
    sid2 = store.start_session(None, "plain", "sim", "training", 1, {})
    rec2 = SessionRecorder(store, sid2)
    rec2.record(0.0, Sample.make(0.0, [0.0], [0.0], [0.0]), adapt, StepResult(Performance()))
    rec2.close()
    assert "batches.csv" not in [p.name for p in store.export_csv(sid2, tmp_path / "plain")]
