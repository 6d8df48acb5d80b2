"""Packet authentication (HMAC-SHA256), key files, bind addresses and first-sender pinning.

The tagged layout is built by hand from docs/protocols.md (header with the
auth flag, values, ``HMAC-SHA256(key, header + values)``, then the CRC32 of
everything before it) and compared with the encoder; the device refuses
spoofed packets from the robot's own address and tags its commands. Loopback
only; constructors that would bind elsewhere are only constructed.
"""

from __future__ import annotations

import contextlib
import hashlib
import hmac
import os
import socket
import struct
import zlib
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from devtest_helpers import wait_for
from hypothesis import given
from hypothesis import strategies as st

from devices.base import Command, DeviceProfile
from devices.registry import DeviceOptionError, device_entry, make_device
from devices.safety import SafetyLimits
from devices.udp import (
    PacketError,
    UDPDevice,
    decode_command,
    decode_sample,
    encode_command,
    encode_sample,
    is_loopback,
    load_key,
)
from game.runtime.loop import ManualClock

KEY = bytes(range(32))
OTHER = bytes(range(1, 33))
PROFILE = DeviceProfile(
    n_dof=2, max_force=3.0, max_force_rate=1e6, damping_range=(0.0, 1.0), safe_damping=0.2,
    stale_after_s=0.1, resume_ramp_s=0.0,
)  # fmt: skip


def key_file(folder: Path, text: str = KEY.hex(), mode: int = 0o600) -> Path:
    path = folder / "robot.key"
    path.write_text(text + "\n", encoding="ascii")
    os.chmod(path, mode)
    return path


# ------------------------------------------------------------ the tagged layout


def test_a_signed_sample_has_the_documented_bytes() -> None:
    header = b"MTRS" + bytes([1, 0x01 | 0x04, 2, 0]) + struct.pack("<I", 7) + struct.pack("<d", 1.5)
    body = header + struct.pack("<6d", 0.5, -0.5, 1.0, 2.0, 3.0, 4.0)
    tag = hmac.new(KEY, body, hashlib.sha256).digest()
    packet = body + tag + struct.pack("<I", zlib.crc32(body + tag))
    assert encode_sample(7, 1.5, [0.5, -0.5], [1, 2], [3, 4], key=KEY) == packet
    pkt = decode_sample(packet, 2, KEY)
    assert (pkt.seq, pkt.t) == (7, 1.5) and pkt.force.tolist() == [3.0, 4.0]


def test_a_signed_command_has_the_documented_bytes() -> None:
    cmd = Command(force=np.array([1.0, -2.0]))
    body = b"MTRC" + bytes([1, 0x01 | 0x20, 2, 0]) + struct.pack("<I", 3) + struct.pack("<d", 9.0)
    body += struct.pack("<2d", 1.0, -2.0)
    tag = hmac.new(KEY, body, hashlib.sha256).digest()
    packet = body + tag + struct.pack("<I", zlib.crc32(body + tag))
    assert encode_command(3, 9.0, cmd, 2, key=KEY) == packet
    assert decode_command(packet, KEY)[2].force.tolist() == [1.0, -2.0]


@pytest.mark.parametrize(
    ("make", "key", "reason"),
    [
        (lambda: encode_sample(1, 0.0, [0, 0], [0, 0], [0, 0], key=OTHER), KEY, "tag"),
        (lambda: encode_sample(1, 0.0, [0, 0], [0, 0], [0, 0]), KEY, "unauthenticated"),
        (lambda: encode_sample(1, 0.0, [0, 0], [0, 0], [0, 0], key=KEY), None, "unexpected_tag"),
    ],
)
def test_samples_without_the_right_tag_are_refused(make, key, reason: str) -> None:
    with pytest.raises(PacketError) as info:
        decode_sample(make(), 2, key)
    assert info.value.reason == reason


def test_commands_without_the_right_tag_are_refused() -> None:
    cmd = Command(force=np.ones(2))
    for packet, key, reason in [
        (encode_command(1, 0.0, cmd, 2, key=OTHER), KEY, "tag"),
        (encode_command(1, 0.0, cmd, 2), KEY, "unauthenticated"),
        (encode_command(1, 0.0, cmd, 2, key=KEY), None, "unexpected_tag"),
    ]:
        with pytest.raises(PacketError) as info:
            decode_command(packet, key)
        assert info.value.reason == reason


@given(st.binary(min_size=0, max_size=120), st.integers(0, 255))
def test_a_flipped_byte_of_a_signed_sample_never_passes(noise: bytes, where: int) -> None:
    good = bytearray(encode_sample(5, 2.0, [0.1, 0.2], [0, 0], [0, 0], key=KEY))
    good[where % len(good)] ^= 0x5A
    body = bytes(good[:-4])
    forged = body + struct.pack("<I", zlib.crc32(body))  # even with the CRC fixed up
    for data in (bytes(good), forged, noise):
        with contextlib.suppress(PacketError):
            decode_sample(data, 2, KEY)
            assert data == encode_sample(5, 2.0, [0.1, 0.2], [0, 0], [0, 0], key=KEY)


# ------------------------------------------------------------ key files


def test_a_key_file_holds_hex_and_is_private(tmp_path: Path) -> None:
    assert load_key(key_file(tmp_path)) == KEY
    spaced = key_file(tmp_path, " ".join(KEY.hex()[i : i + 8] for i in range(0, 64, 8)))
    assert load_key(spaced) == KEY


@pytest.mark.parametrize(
    ("text", "mode", "message"),
    [
        ("00" * 8, 0o600, "holds 8 bytes; at least 16"),
        ("not hex at all", 0o600, "hexadecimal"),
        (KEY.hex(), 0o644, "chmod 600"),
    ],
)
def test_a_bad_key_file_is_one_line(tmp_path: Path, text: str, mode: int, message: str) -> None:
    with pytest.raises(ValueError, match=message) as info:
        load_key(key_file(tmp_path, text, mode))
    assert "\n" not in str(info.value) and str(tmp_path) not in str(info.value)


def test_a_directory_or_missing_file_is_not_a_key(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="not a regular file"):
        load_key(tmp_path)
    with pytest.raises(ValueError, match="cannot be read"):
        load_key(tmp_path / "nope.key")


def test_the_udp_key_option_reads_the_file(tmp_path: Path) -> None:
    opts = device_entry("udp").parse_options({"key": str(key_file(tmp_path))})
    assert opts["key"] == KEY
    with pytest.raises(DeviceOptionError, match="option key=.*hexadecimal"):
        device_entry("udp").parse_options({"key": str(key_file(tmp_path, "zz"))})


# ------------------------------------------------------------ bind addresses


def test_a_bind_off_loopback_needs_the_robot_or_a_key() -> None:
    assert is_loopback("127.0.0.1") and is_loopback("127.5.0.1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.5")
    with pytest.raises(
        ValueError, match=r"0\.0\.0\.0 \(not loopback\) needs robot=HOST:PORT or key"
    ):
        UDPDevice(PROFILE, host="0.0.0.0")
    UDPDevice(PROFILE, host="0.0.0.0", robot=("192.168.1.20", 50501))  # constructed, not bound
    UDPDevice(PROFILE, host="0.0.0.0", key=KEY)
    UDPDevice(PROFILE, host="127.0.0.1")


def test_the_registry_refuses_it_in_one_line() -> None:
    spec = SimpleNamespace(make_device=lambda config: SimpleNamespace(profile=PROFILE),
                           control_hz=240)  # fmt: skip
    with pytest.raises(DeviceOptionError, match="device 'udp': binding 0.0.0.0") as info:
        make_device("udp", spec, None, {"host": "0.0.0.0"})
    assert "\n" not in str(info.value)
    dev = make_device("udp", spec, None, {"host": "0.0.0.0", "robot": "192.168.1.20:50501"})
    assert dev.host == "0.0.0.0" and dev.local_address is None  # nothing bound


# ------------------------------------------------------------ on the wire


def _socket() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(2.0)
    return sock


def test_a_keyed_device_refuses_spoofs_from_the_robots_own_address() -> None:
    robot = _socket()
    dev = UDPDevice(PROFILE, robot=robot.getsockname(), rate_hz=200.0, key=KEY)
    dev.open()
    z = [0.0, 0.0]
    try:
        dest = dev.local_address
        robot.sendto(encode_sample(1, 0.001, z, z, z, key=KEY), dest)
        # the same address and port, newer numbers: forged without the key
        robot.sendto(encode_sample(2, 0.002, [0.9, 0.9], z, z), dest)
        robot.sendto(encode_sample(3, 0.003, [0.9, 0.9], z, z, key=OTHER), dest)
        robot.sendto(encode_sample(4, 0.004, z, z, z, key=KEY), dest)
        wait_for(lambda: dev.counters["packets"] == 4, "the four datagrams")
        assert dev.counters["accepted"] == 2
        assert dev.malformed_reasons == {"unauthenticated": 1, "tag": 1}
        assert dev.read().position.tolist() == [0.0, 0.0]
        assert dev.authenticated
        # its commands carry a valid tag, and nothing without the key decodes them
        data = robot.recvfrom(4096)[0]
        decode_command(data, KEY)
        with pytest.raises(PacketError):
            decode_command(data)
    finally:
        dev.close()
        robot.close()


def test_the_stand_in_robot_speaks_the_keyed_protocol(tmp_path: Path) -> None:
    from devices.udp_robot import LoopbackRobot

    dev = UDPDevice(PROFILE, rate_hz=200.0, key=KEY)
    dev.open()
    robot = LoopbackRobot(
        dev.local_address, n_dof=2, rate_hz=200.0, key=load_key(key_file(tmp_path))
    )
    try:
        robot.start()
        wait_for(lambda: dev.counters["accepted"] >= 5, "the robot's signed samples")
        wait_for(lambda: robot.counters["commands"] >= 3, "the game's signed commands")
        assert dev.counters["malformed"] == 0 and robot.counters["bad_commands"] == 0
    finally:
        robot.stop()
        dev.close()


def test_the_first_sender_is_reported_once_without_its_address() -> None:
    robot = _socket()
    dev = UDPDevice(PROFILE, rate_hz=200.0)
    gate = SafetyLimits(dev, ManualClock())
    gate.open()
    z = [0.0, 0.0]
    try:
        for k in range(1, 4):
            robot.sendto(encode_sample(k, k * 0.001, z, z, z), dev.local_address)
        wait_for(lambda: dev.counters["accepted"] == 3, "three samples")
        gate.read()
        events = gate.drain_events()
        pinned = [d for kind, d in events if kind == "peer_pinned"]
        assert len(pinned) == 1
        port = robot.getsockname()[1]
        assert pinned[0]["source"] == "first sender" and pinned[0]["port"] == port
        assert pinned[0]["loopback"] is True
        assert "127.0.0.1" not in str(pinned[0])  # no address in the session's events
        assert f"port {port}" in pinned[0]["message"] and "robot=HOST:PORT" in pinned[0]["message"]
        gate.read()
        assert "peer_pinned" not in [k for k, _ in gate.drain_events()]
        # the device's counters are in the gate's (the session's summary)
        assert gate.counters["device.accepted"] == 3 and gate.counters["device.foreign"] == 0
    finally:
        gate.close()
        robot.close()


def test_a_named_robot_is_not_announced() -> None:
    robot = _socket()
    dev = UDPDevice(PROFILE, rate_hz=200.0, robot=robot.getsockname())
    dev.open()
    try:
        z = [0.0, 0.0]
        robot.sendto(encode_sample(1, 0.001, z, z, z), dev.local_address)
        wait_for(lambda: dev.counters["accepted"] == 1, "the sample")
        assert dev.drain_events() == []
    finally:
        dev.close()
        robot.close()
