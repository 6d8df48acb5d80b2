"""LSL: every sample once, in order, without delay or a false stale spell.

A fake ``pylsl`` models the two liblsl behaviours behind the old losses: a
``pull_chunk`` with a timeout holds its chunk for the whole timeout (measured
with liblsl 1.18: 20 ms chunks of ~7 samples from a 300 Hz stream), and
``time_correction`` blocks until its first estimate is ready (about 1 s on a
real network). The network test runs liblsl itself in a subprocess (its
configuration is read once per process) and lists that process's sockets.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import pytest
from devtest_helpers import wait_for

import devices.lsl as lsl_module
from devices.base import DeviceProfile
from devices.lsl import LOOPBACK_CONFIG, LSLDevice, configure_network
from devices.safety import SafetyLimits
from game.runtime.loop import ManualClock

ROOT = Path(__file__).resolve().parents[2]
PROFILE = DeviceProfile(n_dof=1, stale_after_s=0.1)


class FakeInlet:
    def __init__(self) -> None:
        self.cond = threading.Condition()
        self.queue: list[tuple[list[float], float]] = []
        self.held_with_data = 0  # pull_chunk calls that sat on samples already there
        self.correcting = threading.Event()
        self.release = threading.Event()  # set: time_correction answers
        self.closed = threading.Event()

    def push(self, value: float, ts: float) -> None:
        with self.cond:
            self.queue.append(([value], ts))
            self.cond.notify_all()

    def open_stream(self, timeout: float) -> None:
        pass

    def close_stream(self) -> None:
        self.closed.set()
        self.release.set()

    def pull_sample(self, timeout: float = 0.0):
        with self.cond:
            if not self.queue:
                self.cond.wait(timeout)
            if not self.queue:
                return None, None
            return self.queue.pop(0)

    def pull_chunk(self, timeout: float = 0.0, max_samples: int = 1024):
        if timeout > 0:
            with self.cond:
                if self.queue:
                    self.held_with_data += 1
            self.closed.wait(timeout)  # liblsl fills the chunk for the whole timeout
        with self.cond:
            out, self.queue = self.queue[:max_samples], self.queue[max_samples:]
        return [v for v, _ in out], [t for _, t in out]

    def time_correction(self, timeout: float = 0.0) -> float:
        self.correcting.set()
        self.release.wait()  # a slow first estimate: ignores the timeout, like a bad network
        self.correcting.clear()
        return 0.0


def fake_pylsl(inlet: FakeInlet) -> SimpleNamespace:
    info = SimpleNamespace(
        channel_count=lambda: 1,
        name=lambda: "fake",
        type=lambda: "EMG",
        nominal_srate=lambda: 300.0,
        source_id=lambda: "fake-1",
    )
    return SimpleNamespace(
        resolve_bypred=lambda pred, n, timeout: [info],
        StreamInlet=lambda info, max_buflen=1, recover=True: inlet,
        local_clock=time.monotonic,
    )


@pytest.fixture
def rig(monkeypatch: pytest.MonkeyPatch):
    inlet = FakeInlet()
    monkeypatch.setitem(sys.modules, "pylsl", fake_pylsl(inlet))
    monkeypatch.setattr(lsl_module, "configure_network", lambda network="loopback": None)
    dev = LSLDevice(PROFILE, stream_type="EMG", fields=())
    dev.open()
    wait_for(lambda: dev.stream_info is not None, "the fake inlet")
    yield dev, inlet
    inlet.release.set()
    dev.close()


def collect(dev: LSLDevice, want: int) -> list[float]:
    got: list[float] = []
    wait_for(lambda: got.extend(s.emg[0] for s in dev.read_batch()) or len(got) >= want,
             f"{want} samples")  # fmt: skip
    return got


def test_a_blocking_time_correction_does_not_stall_the_samples(rig) -> None:
    dev, inlet = rig
    wait_for(inlet.correcting.is_set, "the first clock-offset estimate to start")
    clock = ManualClock()
    gate = SafetyLimits(dev, clock)
    gate.open()
    got: list[float] = []
    # the game ticks at 240 Hz on samples that keep coming while the estimate blocks
    for k in range(1, 61):
        inlet.push(float(k), k / 300.0)
        before = len(got)

        def arrived(b: int = before) -> bool:
            got.extend(s.emg[0] for s in gate.read_batch().samples)
            return len(got) > b

        wait_for(arrived, "the sample, while time_correction blocks", timeout=2.0)
        clock.advance(1 / 240)
    assert inlet.correcting.is_set()  # still estimating: nothing waited for it
    assert got == [float(k) for k in range(1, 61)]
    assert gate.counters["stale_episodes"] == 0
    assert not gate.stale


def test_every_sample_arrives_once_in_order_and_is_never_held_back(rig) -> None:
    dev, inlet = rig
    inlet.release.set()  # the clock offset is known
    got: list[float] = []
    for k in range(1, 41):
        inlet.push(float(k), k / 300.0)
        if k % 4 == 0:  # sometimes a few at once
            got.extend(collect(dev, 4))
    assert got == [float(k) for k in range(1, 41)]
    assert inlet.held_with_data == 0
    assert dev.counters["samples"] == 40 and dev.counters["bad_samples"] == 0


def test_a_clock_offset_that_moves_back_keeps_sample_times_increasing() -> None:
    dev = LSLDevice(PROFILE, stream_type="EMG")
    last = dev._accept([[1.0], [2.0]], [10.0, 10.01], 0.0, 1)
    assert last == 10.01
    last2 = dev._accept([[3.0], [4.0]], [10.02, 10.03], -0.5, 1, last)  # estimate moved back
    times = [s.t for s in dev.read_batch()]
    assert times[:2] == [10.0, 10.01]
    assert times[2] > 10.01 and times[3] > times[2] and last2 == times[3]
    assert dev.counters["reordered"] == 2


def test_configure_network_writes_a_loopback_config_once(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setattr(lsl_module, "_network", None)
    monkeypatch.delenv("LSLAPICFG", raising=False)
    path = configure_network("loopback")
    assert os.environ["LSLAPICFG"] == path
    text = Path(path).read_text()
    assert text == LOOPBACK_CONFIG
    assert "IPv6 = disable" in text and "ResolveScope = machine" in text
    assert configure_network("loopback") == path  # idempotent
    with pytest.raises(ValueError, match="already configured"):
        configure_network("lab")
    with pytest.raises(ValueError, match="network must be one of"):
        LSLDevice(PROFILE, network="internet")


def test_the_lab_network_leaves_liblsl_alone(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(lsl_module, "_network", None)
    monkeypatch.setenv("LSLAPICFG", "lab.cfg")
    assert configure_network("lab") is None
    assert os.environ["LSLAPICFG"] == "lab.cfg"


PROBE = r"""
import os, sys, threading, time
sys.path.insert(0, sys.argv[2])
from devices.lsl import configure_network
configure_network(sys.argv[1])
import pylsl

def sockets():
    inodes = set()
    for fd in os.listdir("/proc/self/fd"):
        try:
            link = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            continue
        if link.startswith("socket:["):
            inodes.add(link[8:-1])
    out = set()
    for kind in ("udp", "udp6", "tcp", "tcp6"):
        with open(f"/proc/self/net/{kind}") as f:
            for line in f.read().splitlines()[1:]:
                parts = line.split()
                if parts[9] in inodes:
                    out.add((kind, parts[1].split(":")[0]))
    return out

seen = set()
t = threading.Thread(target=pylsl.resolve_bypred, args=("type='NO-SUCH-STREAM'", 1, 1.0))
t.start()
for _ in range(8):
    time.sleep(0.1)
    seen |= sockets()
t.join()
print(sorted(seen))
"""


def _probe(network: str) -> set[tuple[str, str]]:
    try:
        import pylsl  # noqa: F401
    except Exception as exc:
        pytest.skip(f"liblsl cannot run here: {exc}")
    if not Path("/proc/self/net/udp").exists():
        pytest.skip("needs Linux /proc to list a process's sockets")
    env = {k: v for k, v in os.environ.items() if k != "LSLAPICFG"}
    out = subprocess.run(
        [sys.executable, "-c", PROBE, network, str(ROOT)],
        capture_output=True, text=True, timeout=60, env=env, cwd=ROOT / "tests",
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    return set(eval(out.stdout.strip().splitlines()[-1]))  # a printed list of tuples


def test_resolving_on_the_loopback_network_opens_no_ipv6_or_outside_sockets() -> None:
    lab = _probe("lab")
    if not any(kind.endswith("6") for kind, _ in lab):
        pytest.skip("liblsl opens no IPv6 socket on this host even by default")
    loop = _probe("loopback")
    assert loop, "the resolver opened no socket at all"
    assert not any(kind.endswith("6") for kind, _ in loop), loop  # no [::] sockets
    # IPv4 sockets are loopback or the wildcard (liblsl's resolver binds its query
    # socket to 0.0.0.0 whatever the configuration; docs/protocols.md)
    assert all(addr in ("0100007F", "00000000") for _, addr in loop), loop


def test_the_network_option_is_checked() -> None:
    from devices.registry import DeviceOptionError, device_entry

    entry = device_entry("lsl")
    assert entry.parse_options({"network": "lab"})["network"] == "lab"
    with pytest.raises(DeviceOptionError, match="network"):
        entry.parse_options({"network": "internet"})
