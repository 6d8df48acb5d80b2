"""Lab Streaming Layer inlet: EMG, force or pose streams as a Device.

pylsl is imported inside :meth:`LSLDevice.open`. A device thread resolves
the stream (bounded timeouts, retried until the stream appears, so a stream
started after the game, or restarted during it, is picked up), pulls chunks,
converts every sample, keeps the latest one and a bounded backlog of all of
them (:meth:`LSLDevice.read_batch` hands the backlog over: every sample once,
in arrival order, e.g. 2 kHz EMG for a game ticking at 240 Hz), and never
lets an LSL error reach the game thread.

Delivery: the thread waits for the next sample with ``pull_sample`` (it
returns as soon as one arrives) and then takes whatever else is already
there with a non-blocking ``pull_chunk``, so every sample reaches the
backlog without delay, once and in order. (A ``pull_chunk`` with a timeout
holds its chunk for the whole timeout: 20 ms chunks from a 300 Hz stream left
most 240 Hz ticks without a fresh sample.) The clock offset
(``time_correction``, whose first estimate takes about a second) runs in a
thread of its own, so it never stalls the samples (it used to block the pull
loop for 0.2 s, long enough for the watchdog to call a stale spell); sample
times are kept strictly increasing when the estimate changes.

Network: liblsl is configured at the first :meth:`LSLDevice.open` of the
process (:func:`configure_network`) through a generated configuration file
that ``LSLAPICFG`` points to: with ``network="loopback"`` (the default) IPv6
is off, discovery is limited to this machine (``ResolveScope = machine``,
``KnownPeers = {127.0.0.1}``) and the multicast listener binds to 127.0.0.1
(liblsl still binds its resolver's query socket to 0.0.0.0: docs/protocols.md). With
``network="lab"`` nothing is changed: liblsl uses the lab's own
``lsl_api.cfg`` (or ``LSLAPICFG``) and its defaults. liblsl reads its
configuration once per process, before its first stream operation.

Channel layout (see docs/protocols.md): ``fields`` names the blocks of
``n_dof`` channels at the start of each LSL sample, in order, out of
``position``, ``velocity`` and ``force``; every remaining channel is EMG.
With ``fields=()`` (the default, an EMG stream) all channels are EMG and
position/velocity/force are zero. A stream with fewer channels than the
layout needs, or (when the profile declares ``emg_channels``, e.g. the 8 of
the emg-trigger game's armband) another number of EMG channels, is refused
with one line: :meth:`LSLDevice.open` raises OSError when the stream is
there at open, else the device reports it (``error``, status ``LOST``, event
``stream_refused``) when it appears. LSL is input-only here: commands are
counted and dropped.

Every sample carries its receive time (``Sample.rx``, time.monotonic()),
taken when the pull loop got its chunk.
"""

from __future__ import annotations

import atexit
import collections
import contextlib
import logging
import math
import os
import shutil
import tempfile
import threading
import time
from collections.abc import Sequence
from typing import Any

from devices.base import Command, DeviceProfile, DeviceStatus, Sample

FIELDS = ("position", "velocity", "force")
# clock-offset estimate: refreshed this often, s; one attempt waits at most this long, s
# (in the correction thread: the first estimate needs about 1 s)
CORRECTION_EVERY_S = 5.0
CORRECTION_TIMEOUT_S = 2.0
# the pull loop waits at most this long for a sample before it checks for stop/stale, s
PULL_WAIT_S = 0.02
NETWORKS = ("loopback", "lab")
#: liblsl configuration of the "loopback" network (INI format of lsl_api.cfg)
LOOPBACK_CONFIG = """\
; written by motortrain (devices/lsl.py): LSL on this machine only
[ports]
IPv6 = disable
[multicast]
ResolveScope = machine
ListenAddress = 127.0.0.1
[lab]
KnownPeers = {127.0.0.1}
[log]
; warnings and errors only: liblsl's INFO lines are not for the user's terminal
level = -1
"""

log = logging.getLogger(__name__)
_network: str | None = None  # what configure_network() chose for this process
_network_lock = threading.Lock()


def configure_network(network: str = "loopback") -> str | None:
    """Choose liblsl's network for this process; call before any other LSL use.

    ``"loopback"`` writes :data:`LOOPBACK_CONFIG` to a private temporary
    file and points ``LSLAPICFG`` to it (returns its path); ``"lab"`` leaves
    liblsl's configuration alone (returns None). Calling it again with the
    same network does nothing.

    Raises:
        ValueError: an unknown network, or another network than the one this
            process already chose (liblsl reads its configuration only once).
    """
    global _network
    if network not in NETWORKS:
        raise ValueError(f"LSL network must be one of {NETWORKS}, got {network!r}")
    with _network_lock:
        if _network is not None:
            if _network != network:
                raise ValueError(
                    f"LSL is already configured for the {_network} network in this process; "
                    f"restart to use {network}"
                )
            return os.environ.get("LSLAPICFG") if network == "loopback" else None
        _network = network
        if network == "lab":
            return None
        folder = tempfile.mkdtemp(prefix="motortrain-lsl-")
        atexit.register(shutil.rmtree, folder, True)
        path = os.path.join(folder, "lsl_api.cfg")
        with open(path, "w", encoding="ascii") as f:
            f.write(LOOPBACK_CONFIG)
        os.environ["LSLAPICFG"] = path
        log.info("LSL limited to this machine (loopback configuration)")
        return path


def check_fields(fields: Sequence[str]) -> tuple[str, ...]:
    """Validate a channel layout; returns it as a tuple."""
    fields = tuple(fields)
    bad = [f for f in fields if f not in FIELDS]
    if bad or len(set(fields)) != len(fields):
        raise ValueError(f"fields must be distinct names from {FIELDS}, got {fields}")
    return fields


def lsl_to_sample(
    t: float,
    values: Sequence[float],
    n_dof: int,
    fields: Sequence[str] = (),
    rx: float | None = None,
) -> Sample:
    """Convert one LSL sample (timestamp ``t`` in s, channel values) to a :class:`Sample`
    received at ``rx`` (s, time.monotonic(); :attr:`devices.base.Sample.rx`).

    Raises:
        ValueError: when the sample has fewer channels than ``fields`` need.
    """
    vals = [float(v) for v in values]
    need = n_dof * len(fields)
    if len(vals) < need:
        raise ValueError(f"layout {tuple(fields)} needs {need} channels, sample has {len(vals)}")
    blocks = {"position": None, "velocity": None, "force": None}
    for k, name in enumerate(fields):
        blocks[name] = vals[k * n_dof : (k + 1) * n_dof]
    zeros = [0.0] * n_dof
    rest = vals[need:]
    return Sample.make(
        t,
        blocks["position"] or zeros,
        blocks["velocity"] or zeros,
        blocks["force"] or zeros,
        emg=rest if rest else None,
        rx=rx,
    )


def check_channels(
    name: str, count: int, n_dof: int, fields: Sequence[str], emg_channels: int | None
) -> str | None:
    """Why a stream of ``count`` channels cannot feed this layout (one line), or None."""
    need = n_dof * len(fields)
    if count < need:
        return f"stream {name!r} has {count} channels; layout {tuple(fields)} needs {need}"
    if emg_channels is not None and count - need != emg_channels:
        layout = f" after the layout {tuple(fields)}" if fields else ""
        return (
            f"stream {name!r} has {count - need} EMG channels{layout}; the game needs "
            f"{emg_channels}"
        )
    return None


class LSLDevice:
    """An LSL inlet as a device.

    Args:
        profile: limits (input-only, but the watchdog timeout applies).
        stream_type: LSL stream type to resolve, e.g. "EMG".
        stream_name: LSL stream name to resolve instead of (or with) the type.
        source_id: LSL source id; the most specific selector.
        fields: channel layout (module docstring).
        resolve_timeout_s: bound of one resolve attempt, s.
        name: device name.
        backlog: samples kept for :meth:`read_batch` (at 2 kHz, 4096 is ~2 s);
            when it is full the oldest go first (counter ``dropped``).
        network: ``"loopback"`` (default: LSL on this machine only) or
            ``"lab"`` (liblsl's own configuration); see :func:`configure_network`.
    """

    def __init__(
        self,
        profile: DeviceProfile,
        stream_type: str | None = "EMG",
        stream_name: str | None = None,
        source_id: str | None = None,
        fields: Sequence[str] = (),
        resolve_timeout_s: float = 1.0,
        name: str = "lsl",
        backlog: int = 4096,
        network: str = "loopback",
    ) -> None:
        if network not in NETWORKS:
            raise ValueError(f"network must be one of {NETWORKS}, got {network!r}")
        self.network = network
        if not (stream_type or stream_name or source_id):
            raise ValueError("give a stream type, name or source id to resolve")
        if not resolve_timeout_s > 0:
            raise ValueError("resolve_timeout_s must be > 0")
        self.profile = profile
        self.name = name
        self.stream_type = stream_type
        self.stream_name = stream_name
        self.source_id = source_id
        self.fields = check_fields(fields)
        self.resolve_timeout_s = float(resolve_timeout_s)
        self.counters: dict[str, int] = {
            "samples": 0,
            "bad_samples": 0,
            "resolves": 0,
            "errors": 0,
            "commands_dropped": 0,
            "dropped": 0,
            "corrections": 0,
            "reordered": 0,
        }
        self.error: str | None = None
        self.stream_info: dict[str, Any] | None = None
        if not backlog >= 1:
            raise ValueError("backlog must be >= 1")
        # filled by the device thread, emptied by read_batch(); deque ops are atomic
        self._backlog: collections.deque[Sample] = collections.deque(maxlen=int(backlog))
        self._batching = False  # read_batch() called: a full backlog now means lost samples
        self._latest: Sample | None = None
        self._status = DeviceStatus.CLOSED
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._pylsl: Any = None
        self._correction = 0.0  # clock offset of the stream, s (set by the correction thread)
        self._first_resolve = threading.Event()  # the thread's first resolve attempt is over
        self._refused = False  # the stream it found cannot feed the layout (self.error says why)
        self._events: collections.deque[tuple[str, dict]] = collections.deque(maxlen=64)

    def _predicate(self) -> str:
        parts = []
        for key, value in (
            ("type", self.stream_type),
            ("name", self.stream_name),
            ("source_id", self.source_id),
        ):
            if value:
                if "'" in value:
                    raise ValueError(f"LSL {key} must not contain quotes: {value!r}")
                parts.append(f"{key}='{value}'")
        return " and ".join(parts)

    @property
    def status(self) -> DeviceStatus:
        return self._status

    def receive_clock(self) -> float:
        """The clock of the samples' ``rx`` stamps, s (time.monotonic())."""
        return time.monotonic()

    def drain_events(self) -> list[tuple[str, dict]]:
        """``stream_refused`` (``message``: the one line) since the last call, oldest first."""
        events = self._events
        return [events.popleft() for _ in range(len(events))]

    def open(self) -> None:
        """Start the device thread and wait for its first resolve attempt (at most
        ``resolve_timeout_s`` and a second).

        Raises:
            RuntimeError: pylsl or liblsl is missing.
            OSError: the stream found cannot feed the layout (too few channels, or
                another EMG channel count than the profile's ``emg_channels``):
                one line naming both counts.
        """
        if self._thread is not None:
            return
        configure_network(self.network)  # before pylsl's first stream operation
        try:
            import pylsl
        except Exception as exc:  # ImportError, or liblsl missing (RuntimeError)
            raise RuntimeError(f"LSL device needs pylsl and liblsl: {exc}") from exc
        self._pylsl = pylsl
        self._predicate()  # validate before starting the thread
        self._latest = None
        self._backlog.clear()
        self._batching = False
        self._correction = 0.0
        self._stop.clear()
        self._first_resolve.clear()
        self._refused = False
        self._status = DeviceStatus.WAITING
        self._thread = threading.Thread(target=self._run, name=f"{self.name}-lsl", daemon=True)
        self._thread.start()
        self._first_resolve.wait(self.resolve_timeout_s + 1.0)
        if self._refused:
            message = self.error or "the stream cannot feed this game"
            self.close()
            raise OSError(message)

    def read(self) -> Sample | None:
        return self._latest

    def read_batch(self) -> list[Sample]:
        """Every sample received since the last call, oldest first (bounded backlog)."""
        self._batching = True
        backlog = self._backlog
        out = []
        pop = backlog.popleft
        for _ in range(len(backlog)):
            out.append(pop())  # popleft is atomic: the thread may append meanwhile
        return out

    def command(self, cmd: Command) -> None:
        self.counters["commands_dropped"] += 1

    def close(self) -> None:
        thread = self._thread
        if thread is not None:
            self._stop.set()
            thread.join(timeout=3.0)
            self._thread = None
        self._status = DeviceStatus.CLOSED

    # -------------------------------------------------------------- thread
    def _run(self) -> None:
        pylsl = self._pylsl
        inlet = None
        corrector: threading.Thread | None = None
        last_rx: float | None = None
        last_t = -math.inf
        n = self.profile.n_dof
        stale_after = self.profile.stale_after_s
        pred = self._predicate()
        while not self._stop.is_set():
            try:
                if inlet is None:
                    self.counters["resolves"] += 1
                    found = pylsl.resolve_bypred(pred, 1, self.resolve_timeout_s)
                    if not found:
                        self._first_resolve.set()
                        continue
                    info = found[0]
                    why = check_channels(
                        info.name(), info.channel_count(), n, self.fields, self.profile.emg_channels
                    )
                    if why is not None:
                        if why != self.error:  # once per refusal, not once per attempt
                            self._events.append(("stream_refused", {"message": why}))
                        self.error = why
                        self._refused = True
                        self._status = DeviceStatus.LOST
                        self._first_resolve.set()
                        self._stop.wait(self.resolve_timeout_s)
                        continue
                    self._refused = False
                    inlet = pylsl.StreamInlet(info, max_buflen=1, recover=True)
                    inlet.open_stream(timeout=max(self.resolve_timeout_s, 1.0))
                    self.stream_info = {
                        "name": info.name(),
                        "type": info.type(),
                        "channels": info.channel_count(),
                        "rate_hz": info.nominal_srate(),
                        "source_id": info.source_id(),
                    }
                    corrector = threading.Thread(
                        target=self._correct, args=(inlet,), name=f"{self.name}-clock", daemon=True
                    )
                    corrector.start()
                    self._first_resolve.set()
                # wake at the first sample, then take what else is there without waiting
                values, stamp = inlet.pull_sample(timeout=PULL_WAIT_S)
                if values is not None:
                    chunk, stamps = inlet.pull_chunk(timeout=0.0, max_samples=1024)
                    last_t = self._accept(
                        [values, *chunk], [stamp, *stamps], self._correction, n, last_t
                    )
                    last_rx = pylsl.local_clock()
                    self._status = DeviceStatus.OK
                elif last_rx is not None and pylsl.local_clock() - last_rx > stale_after:
                    self._status = DeviceStatus.STALE
            except Exception as exc:  # pylsl raises LostError, TimeoutError, RuntimeError
                self._first_resolve.set()
                self.counters["errors"] += 1
                self.error = repr(exc)
                if last_rx is not None:
                    self._status = DeviceStatus.STALE
                if inlet is not None:
                    with contextlib.suppress(Exception):
                        inlet.close_stream()
                    inlet = None
                self._stop.wait(0.05)
        if inlet is not None:
            try:
                inlet.close_stream()
            except Exception:
                self.counters["errors"] += 1
        if corrector is not None:
            corrector.join(timeout=CORRECTION_TIMEOUT_S + 1.0)

    def _correct(self, inlet: Any) -> None:
        """The correction thread: refresh the stream's clock offset until stopped.

        Its ``time_correction`` calls may block for seconds; the pull loop
        never waits for them and uses the latest estimate.
        """
        while not self._stop.is_set():
            try:
                self._correction = float(inlet.time_correction(timeout=CORRECTION_TIMEOUT_S))
                self.counters["corrections"] += 1
                wait = CORRECTION_EVERY_S
            except Exception:  # a timeout (the first estimate takes ~1 s) or a lost stream
                wait = 0.5
            self._stop.wait(wait)

    def _accept(
        self, chunk: list, stamps: list, correction: float, n: int, last_t: float = -math.inf
    ) -> float:
        """Convert and queue a chunk; returns the time of the last sample queued.

        A sample time that would not advance past ``last_t`` (the clock
        offset estimate moved back) is set just after it (counter ``reordered``).
        """
        latest = None
        backlog = self._backlog
        fields = self.fields
        rx = time.monotonic()  # the chunk reached the pull loop
        for values, ts in zip(chunk, stamps, strict=False):
            try:
                t = float(ts) + correction
                if t <= last_t:
                    t = math.nextafter(last_t, math.inf)
                    self.counters["reordered"] += 1
                s = lsl_to_sample(t, values, n, fields, rx)
            except (ValueError, TypeError):
                self.counters["bad_samples"] += 1
                continue
            if len(backlog) == backlog.maxlen and self._batching:
                self.counters["dropped"] += 1  # the game does not collect them fast enough
            backlog.append(s)
            latest = s
            last_t = t
        self.counters["samples"] += len(chunk)
        if latest is not None:
            self._status = DeviceStatus.OK  # before the sample is visible: no WAITING with data
            self._latest = latest
        return last_t
