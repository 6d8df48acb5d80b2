"""The stand-in robot's two-tool mode (``python -m devices.udp_robot --tools 2``).

Physics checked against hand-computed steady states: a constant wrench f
against the spring K moves a tool by f/K (2 N at 1000 N/m: 2 mm), a torque
τ turns it by τ/K_r (0.015 N·m at 0.3 N·m/rad: 0.05 rad); clamping to ±4 N
and ±0.03 N·m; the jaws' first-order lag (1 − e^(−t/τ) after t); the path's
blend and its clock; the CSV form; and one-line errors for bad files.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from devices.base import Command, quat_to_rotvec, rotvec_to_quat
from devices.udp import decode_sample, encode_command, encode_sample
from devices.udp_robot import ScriptedPath, ToolsRobot, main

HZ = 480.0
DT = 1.0 / HZ


def still_path(tools: int = 2, grip: float = 0.0) -> ScriptedPath:
    rows = [[0.05 * (1 - 2 * k), 0.01, 0.0, 1.0, 0.0, 0.0, 0.0, grip] for k in range(tools)]
    return ScriptedPath(np.array([0.0, 1.0]), np.array([rows, rows]))


def robot(path: ScriptedPath | None = None) -> ToolsRobot:
    return ToolsRobot(("127.0.0.1", 9), path or still_path(), rate_hz=HZ)


def command(r: ToolsRobot, force: list[float]) -> None:
    assert r._apply(encode_command(1, 0.0, Command(force=np.array(force)), 14, 2, pose=True))


def settle(r: ToolsRobot, seconds: float = 1.5) -> None:
    for _ in range(round(seconds * HZ)):
        r.step(DT)


def test_a_wrench_against_the_springs_moves_each_tool_by_f_over_k() -> None:
    r = robot()
    command(r, [2.0, 0.0, -1.0, 0.0, 0.0, 0.015, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    settle(r)
    # the right tool: 2 mm along x, -1 mm along z, 0.05 rad about z; the left did not move
    assert r.x[:3] == pytest.approx([0.05 + 0.002, 0.01, -0.001], abs=1e-6)
    assert r.x[3:6] == pytest.approx([0.0, 0.0, 0.015 / 0.3], abs=1e-5)
    assert r.x[7:10] == pytest.approx([-0.05, 0.01, 0.0], abs=1e-9)
    # the force block of its samples is the wrench it applied (0 on the grasp DOF)
    assert r.force == [2.0, 0.0, -1.0, 0.0, 0.0, 0.015, 0.0] + [0.0] * 7


def test_wrenches_are_clamped_to_4_n_and_0_03_nm_and_the_grasp_value_is_ignored() -> None:
    r = robot()
    command(r, [10.0, -10.0, 0.0, 1.0, -1.0, 0.0, 5.0] + [0.0, 0.0, 3.0, 0.0, 0.0, 0.02, -5.0])
    assert r.force == [4.0, -4.0, 0.0, 0.03, -0.03, 0.0, 0.0, 0.0, 0.0, 3.0, 0.0, 0.0, 0.02, 0.0]
    assert r.counters["clamped"] == 4
    settle(r)
    assert r.x[0] - 0.05 == pytest.approx(0.004, abs=1e-6)  # 4 N / 1000 N/m
    # NaN anywhere, or another number of values: no wrench at all
    command(r, [math.nan] + [1.0] * 13)
    assert r.force == [0.0] * 14
    r._apply(encode_command(2, 0.0, Command(force=np.ones(7)), 7, 2, pose=True))
    assert r.force == [0.0] * 14


def test_the_jaws_follow_the_grip_with_a_60_ms_lag() -> None:
    r = robot(still_path(grip=1.0))
    r.g = [0.0, 0.0]
    n = round(0.06 * HZ)
    for _ in range(n):
        r.step(DT)
    assert r.g[0] == pytest.approx(1.0 - math.exp(-n * DT / 0.06), abs=1e-12)
    assert r.x[6] == r.g[0] and r.x[13] == r.g[1]


def test_orientation_integrates_the_base_frame_angular_velocity() -> None:
    # no springs: a tool spinning at 1 rad/s about z turns by 1 rad in 1 s
    r = ToolsRobot(("127.0.0.1", 9), still_path(), rate_hz=HZ, rot_stiffness=0.0,
                   rot_damping=0.0)  # fmt: skip
    r.ang[0] = [0.0, 0.0, 1.0]
    settle(r, 1.0)
    assert r.x[3:6] == pytest.approx([0.0, 0.0, 1.0], abs=1e-9)
    assert math.sqrt(sum(c * c for c in r.q[0])) == pytest.approx(1.0, abs=1e-12)


def test_the_path_is_blended_and_its_clock_starts_with_the_first_command() -> None:
    q1 = rotvec_to_quat([0.0, 0.0, 1.0]).tolist()
    rows0 = [[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0]] * 2
    rows1 = [[0.1, 0.0, 0.0, *[-c for c in q1], 1.0]] * 2  # -q: the same orientation
    path = ScriptedPath(np.array([0.0, 2.0]), np.array([rows0, rows1]))
    mid = path.at(1.0)
    assert mid[0, :3].tolist() == pytest.approx([0.05, 0.0, 0.0])
    assert mid[0, 7] == pytest.approx(0.5)
    # halfway between the identity and 1 rad about z (the sign made continuous):
    # the normalised linear blend of the two quaternions, 0.5 rad by symmetry
    assert quat_to_rotvec(mid[0, 3:7]) == pytest.approx([0.0, 0.0, 0.5], abs=1e-12)
    assert path.at(2.0 + 1.0) == pytest.approx(mid)  # it repeats every period
    r = robot(path)
    settle(r, 0.5)
    assert r.path_t is None and r.x[0] == pytest.approx(0.0, abs=1e-12)  # waiting
    command(r, [0.0] * 14)
    settle(r, 0.5)
    assert r.path_t == pytest.approx(0.5)


def test_its_samples_decode_as_the_two_tool_form() -> None:
    r = robot()
    command(r, [1.0] + [0.0] * 13)
    r.step(DT)
    pkt = decode_sample(encode_sample(1, 0.0, r.x, r.v, r.force, version=2, pose=True), 14)
    assert (pkt.tools, pkt.grasp) == (2, True)
    assert pkt.position == pytest.approx(r.x, abs=1e-12) and pkt.force[0] == 1.0


def test_csv_files_round_trip_and_bad_ones_are_one_line_errors(tmp_path) -> None:
    f = tmp_path / "path.csv"
    header = "t," + ",".join(f"{k}_{c}" for k in ("right", "left")
                             for c in ("x", "y", "z", "qw", "qx", "qy", "qz", "grip"))  # fmt: skip
    rows = ["0,0.1,0,0,1,0,0,0,0,-0.1,0,0,1,0,0,0,0", "1,0.1,0,0,0,0,0,1,1,-0.1,0,0,1,0,0,0,0.5"]
    f.write_text("\n".join([header, *rows]) + "\n")
    path = ScriptedPath.read_csv(f, 2)
    assert path.tools == 2 and path.period_s == 1.0
    assert path.at(1.0)[0].tolist() == pytest.approx([0.1, 0, 0, 1, 0, 0, 0, 0])  # wraps
    f.write_text("\n".join(rows) + "\n")  # no header: the same path
    assert ScriptedPath.read_csv(f).poses.tolist() == path.poses.tolist()
    bad = {
        "0,1,2\n1,1,2\n": "columns",
        "0,0.1,0,0,1,0,0,0,0\n": "two rows",
        "0,0.1,0,0,1,0,0,0,0\n0,0.1,0,0,1,0,0,0,0\n": "increase",
        "0,0.1,0,0,1,0,0,0,0\n1,0.1,0,0,0,0,0,0,0\n": "norm 0",
        "0,0.1,0,0,1,0,0,0,0\n1,0.1,0,0,1,0,0,0,1.5\n": "grip",
        "0,0.1,0,0,1,0,0,0,0\n1,nan,0,0,1,0,0,0,0\n": "finite",
        "0,a,b\n1,c,d\n0,e,f\n": "numbers",
    }
    for text, why in bad.items():
        f.write_text(text)
        with pytest.raises(ValueError, match=why) as err:
            ScriptedPath.read_csv(f)
        assert "\n" not in str(err.value)
    f.write_text("\n".join(rows) + "\n")
    with pytest.raises(ValueError, match="holds 2 tools, not 1"):
        ScriptedPath.read_csv(f, 1)


def test_the_command_line_refuses_bad_tool_options(tmp_path, capsys) -> None:
    f = tmp_path / "bad.csv"
    f.write_text("0,1\n1,1\n")
    for argv, why in (
        (["--tools", "2", "--path", str(f)], "columns"),
        (["--tools", "9"], "--tools must be in"),
        (["--path", str(f)], "--path needs --tools"),
        (["--tools", "2", "--pose"], "leave out --pose"),
    ):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2
        assert why in capsys.readouterr().err
