"""Demonstration files: the shipped one, real-device CSVs, and refused files."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from levels.params import ParameterError, apply_overrides
from levels.tunnels.config import TunnelsConfig
from levels.tunnels.learning import (
    DEFAULT_DEMO,
    DemonstrationError,
    angle_task,
    load_demonstration,
    phase_from_cycles,
    torque_task,
)

GOOD_ROWS = [
    (t, 30 + 20 * np.sin(2 * np.pi * 0.7 * t), 40 + 25 * np.sin(2 * np.pi * 0.7 * t - 0.6))
    for t in np.arange(0, 8, 0.02)
]


def write(path, header="t_s,mcp_deg,pip_deg", rows=GOOD_ROWS, extra=""):
    lines = ["# recorded on a real device", header]
    lines += [f"{t:.3f},{a:.4f},{b:.4f}" for t, a, b in rows]
    path.write_text("\n".join(lines) + "\n" + extra)
    return path


def test_shipped_demonstration_is_plausible():
    demo = load_demonstration(DEFAULT_DEMO)
    _, k_demo, _ = phase_from_cycles(demo.t, demo.q)
    f = k_demo / (2 * np.pi)
    assert 0.3 <= f <= 1.0
    # PIP lags MCP: the cross-correlation peaks at a positive lag below half a period
    a = demo.q[:, 0] - demo.q[:, 0].mean()
    b = demo.q[:, 1] - demo.q[:, 1].mean()
    dt = float(np.median(np.diff(demo.t)))
    lags = np.arange(0, int(0.5 / f / dt))
    xc = [np.dot(a[: a.size - lag], b[lag:]) for lag in lags]
    lag_s = lags[int(np.argmax(xc))] * dt
    assert 0.05 <= lag_s <= 0.5 / f
    # flexion angles within a finger's range of motion
    assert demo.q.min() > -0.3 and demo.q.max() < 1.6


def test_real_device_csv_in_degrees_is_accepted(tmp_path):
    demo = load_demonstration(write(tmp_path / "rec.csv"))
    assert demo.q.max() == pytest.approx(np.deg2rad(65), abs=0.01)
    model, stats = angle_task(demo)
    assert model.k_demo == pytest.approx(2 * np.pi * 0.7, rel=0.01)
    assert max(stats["nrmse_fit"]) < 0.03


@pytest.mark.parametrize(
    ("mutate", "line", "message"),
    [
        (lambda r: r[:5] + [(r[5][0], "abc", r[5][2])] + r[6:], 8, "not a number"),
        (lambda r: r[:9] + [(r[8][0], r[9][1], r[9][2])] + r[10:], 12, "does not increase"),
        (lambda r: r[:4] + [(r[4][0], float("nan"), r[4][2])] + r[5:], 7, "NaN"),
        (lambda r: r[:20], 22, "too short"),
        (lambda r: r[:100], 102, "too short"),
    ],
)
def test_malformed_csv_names_file_and_line(tmp_path, mutate, line, message):
    rows = [(t, a, b) for t, a, b in GOOD_ROWS]
    path = tmp_path / "bad.csv"
    lines = ["# recorded on a real device", "t_s,mcp_deg,pip_deg"]
    for t, a, b in mutate(rows):
        a_s = a if isinstance(a, str) else f"{a:.4f}"
        lines.append(f"{t:.3f},{a_s},{b:.4f}")
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DemonstrationError) as err:
        load_demonstration(path)
    assert f"{path}:{line}:" in str(err.value)
    assert message in str(err.value)


def test_bad_header_and_missing_file(tmp_path):
    with pytest.raises(DemonstrationError, match=r"bad\.csv:2: .*mcp_rad"):
        load_demonstration(write(tmp_path / "bad.csv", header="t_s,index,pip_rad"))
    path = tmp_path / "wide.csv"
    path.write_text("# x\nt_s,mcp_rad,pip_rad\n0,0.1,0.2,0.3\n")
    with pytest.raises(DemonstrationError, match=r"wide\.csv:3: expected 3 values"):
        load_demonstration(path)
    with pytest.raises(DemonstrationError, match=r"nope\.csv:0: cannot read"):
        load_demonstration(tmp_path / "nope.csv")


def test_a_refused_file_leaves_the_shipped_demonstration_in_use(tmp_path):
    bad = write(tmp_path / "bad.csv", rows=GOOD_ROWS[:10])
    cfg = TunnelsConfig()
    with pytest.raises(ParameterError, match=r"bad\.csv:\d+: too short"):
        apply_overrides(cfg, {"demo_path": str(bad)})
    assert cfg.demo_path == ""
    assert torque_task(cfg).source == str(DEFAULT_DEMO)
    good = write(tmp_path / "good.csv")
    new = apply_overrides(cfg, {"demo_path": str(good)})
    bundle = torque_task(new)
    assert bundle.source == str(good)
    assert bundle.torque.k_demo == pytest.approx(2 * np.pi * 0.7, rel=0.01)


def test_spreadsheet_export_with_a_byte_order_mark_and_crlf_is_accepted(tmp_path):
    path = write(tmp_path / "excel.csv")
    path.write_bytes(b"\xef\xbb\xbf" + path.read_text().replace("\n", "\r\n").encode())
    demo = load_demonstration(path)
    assert demo.q.shape == (len(GOOD_ROWS), 2)


def test_shipped_demonstration_is_what_make_demo_writes():
    """The asset is reproducible from its documented recipe, byte for byte."""
    import importlib.util

    script = DEFAULT_DEMO.parent / "make_demo.py"
    spec = importlib.util.spec_from_file_location("tunnels_make_demo", script)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert DEFAULT_DEMO.read_text(encoding="utf-8") == mod.text()


_CELL = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=32).map(repr),
    st.sampled_from(["", " ", "nan", "1e400", "-", "0x10", "1,5", "#", '"', "t_s"]),
    st.text(max_size=4),
)


@settings(max_examples=150)
@given(
    header=st.sampled_from(["t_s,mcp_rad,pip_rad", "t_s,mcp_deg,pip_deg", "t,mcp,pip", "x,y"]),
    rows=st.lists(st.lists(_CELL, min_size=0, max_size=4), max_size=40),
    raw=st.binary(max_size=64),
)
def test_any_file_is_loaded_or_refused_with_file_and_line(tmp_path_factory, header, rows, raw):
    """Garbage never escapes as another exception: DemonstrationError naming file:line."""
    path = tmp_path_factory.mktemp("fuzz") / "demo.csv"
    body = "\n".join([header] + [",".join(r) for r in rows]).encode("utf-8", "surrogatepass")
    for data in (body, raw, body + raw):
        path.write_bytes(data)
        try:
            load_demonstration(path)
        except DemonstrationError as exc:
            assert str(exc).startswith(f"{path}:")
            assert str(exc).split(":")[1].isdigit()


def test_an_edited_file_is_read_again_even_with_the_same_size_and_mtime(tmp_path):
    import os

    path = write(tmp_path / "rec.csv")
    first = load_demonstration(path)
    st = os.stat(path)
    text = path.read_text()
    path.write_text(text.replace("0.000,", "0.001,", 1))  # same size, t0 now differs
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))
    again = load_demonstration(path)
    assert again.digest != first.digest
    assert again.t[1] != first.t[1]


def test_a_binary_file_is_refused_naming_the_line(tmp_path):
    path = tmp_path / "rec.xlsx.csv"
    path.write_bytes(b"t_s,mcp_rad,pip_rad\n0,0.1,0.2\n\xff\xfe\x00PK")
    with pytest.raises(DemonstrationError, match=r"rec\.xlsx\.csv:3: not UTF-8"):
        load_demonstration(path)
