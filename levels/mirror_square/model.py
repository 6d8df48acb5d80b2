"""Mirror-square model: bilateral mirror training around a 20 cm square.

The subject moves the healthy handle H clockwise and the impaired handle I
counter-clockwise around their squares, in mirror symmetry (see
:mod:`levels.mirror_square.geometry`). The healthy damping is the challenge
level (``healthy_damping``, live); the impaired damping comes from the
adaptation engine's ``damping`` channel ``(k_healthy, k_impaired)`` in N·s/mm,
driven by the condition's law (none, fixed-step, BLS, or the pre-train sweep).

Per tick the model reports ``perf.signals["speed_healthy"]`` and
``["speed_impaired"]`` (mm/s) and commands the damping per DOF
``(k_H, k_H, k_I, k_I)``. Per window of ``window_s`` it computes the
kinematic features (mean speed, peak speed, number of peaks; eq. 1.1 of
docs/adaptation.md) of both sides and their dissimilarity
``L = Σ (x^I − x^H)²`` over normalized features (eq. 1.2).

Score: 10 points per second in symmetry (mirror error below
``symmetry_tol_mm``) plus 100 per lap completed by both hands.
"""

from __future__ import annotations

import logging
import math
from array import array
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from adaptation.engine import Performance
from adaptation.state import AdaptState
from devices.base import Command, Sample, as_vector
from levels.base import Event, InputState, Level, StepResult
from levels.mirror_square import kernels as K
from levels.mirror_square.config import K_MAX, K_MIN, MirrorSquareConfig
from levels.mirror_square.geometry import PointerMap, pointer_to_impaired, progress

log = logging.getLogger(__name__)
NAN = float("nan")
_SETTLING = Performance(signals={})
DAMPING_BAND = 0.001  # N·s/mm: the impaired damping counts as settled within ± this


def start_positions(a: float) -> tuple[float, float, float, float]:
    """Start corners ``[H_x, H_y, I_x, I_y]`` (m): mirrored bottom corners."""
    return (-a, -a, a, -a)


class ScaleNormalizer:
    """Fallback feature normalizer: divide by fixed scales (100 mm/s, 100 mm/s, 3 peaks).

    Used only when no BLS bundle (and so no fitted FeatureNormalizer) exists.
    """

    scales = np.array([100.0, 100.0, 3.0])

    def transform(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, dtype=float) / self.scales


def adjustment_delay(
    times: np.ndarray,
    values: np.ndarray,
    tail: float = 0.25,
    smooth: int = 5,
    start_windows: int | None = None,
) -> float | None:
    """Time from the start until the dissimilarity reaches its steady band (s).

    Window series ``values`` (one L per window, ending at ``times``, s):

    - steady level ``μ`` and spread ``σ``: mean and standard deviation of the
      last ``tail`` fraction of the windows; ``s``: standard deviation of
      the smoothed series (below) over that tail, the noise of a
      ``smooth``-window mean (successive windows are correlated, so not
      ``σ/√smooth``). Start level ``L₀``: mean of the first ``start_windows``
      windows (1..``smooth``; default ``smooth``): the windows before the
      damping first moved, so that a law that acts at once is not measured
      against its own corrected windows.
    - If ``L₀ − μ ≤ 2 √(s² + σ²/start_windows)`` the start is not
      distinguishable from the steady level (no measurable adjustment, e.g.
      unassisted): None. (0.0 is a real delay: the band reached in the first
      window; "instant" and "never" no longer read the same.)
    - Otherwise the band is ``L ≤ μ + max(2 s, 0.1 (L₀ − μ))``: within the
      noise of the steady level, or 90 % of the way down from the start. The
      series, smoothed by a centred ``smooth``-window mean (no lag), must
      enter it and stay for at least 80 % of the remaining windows (a rare
      excursion, e.g. a missed peak at a window edge, does not reset it). The
      delay is the end time of the first such window; the last time if none.

    The band is defined by the size of the drop, not by the noise alone, so
    a noisy series that never improves does not get a short delay. NaN with
    fewer than ``2 · smooth`` windows. The steady level must be reached
    within the first ``1 − tail`` of the trial for the figure to mean
    anything: use trials several times longer than the expected delay.
    """
    v = np.asarray(values, dtype=float)
    t = np.asarray(times, dtype=float)
    n = v.size
    if n < 2 * smooth:
        return NAN
    # centred moving mean, shrinking at both ends: no lag
    c = np.cumsum(np.concatenate(([0.0], v)))
    half = smooth // 2
    idx = np.arange(n)
    lo = np.maximum(idx - half, 0)
    hi = np.minimum(idx + smooth - half, n)
    sm = (c[hi] - c[lo]) / (hi - lo)
    k = max(3, int(math.ceil(tail * n)))
    mu = float(v[-k:].mean())
    sd = float(v[-k:].std())
    s = float(sm[-k:].std())
    n0 = min(max(1, smooth if start_windows is None else int(start_windows)), smooth)
    drop = float(v[:n0].mean()) - mu
    if drop <= 2.0 * math.sqrt(s * s + sd * sd / n0):
        return None
    inside = sm <= mu + max(2.0 * s, 0.1 * drop)
    # fraction of windows inside the band from j on, for every j
    frac = np.cumsum(inside[::-1])[::-1] / np.arange(n, 0, -1)
    ok = np.flatnonzero(inside & (frac >= 0.8))
    return float(t[int(ok[0])]) if ok.size else float(t[-1])


def settling_time(times: np.ndarray, values: np.ndarray, band: float, tail: float = 0.25) -> float:
    """Time until ``values`` stay within ``±band`` of their tail mean (80 % rule as above), s.

    0 when they are there from the first window (e.g. an unadapted damping).
    """
    v = np.asarray(values, dtype=float)
    n = v.size
    if n < 4:
        return NAN
    k = max(2, int(math.ceil(tail * n)))
    inside = np.abs(v - v[-k:].mean()) <= band
    frac = np.cumsum(inside[::-1])[::-1] / np.arange(n, 0, -1)
    ok = np.flatnonzero(inside & (frac >= 0.8))
    if not ok.size:
        return float(times[-1])
    return 0.0 if ok[0] == 0 else float(times[int(ok[0])])  # 0: settled from the start


def stroke_sparc(speeds: Any, starts: list[int], fs: float, min_s: float = 0.3) -> float:
    """Mean SPARC (eq. 1.3) over the strokes of one hand; NaN without a full stroke.

    A stroke is one side of the square, from one corner passage to the next
    (``starts``: sample indices); strokes shorter than ``min_s`` are skipped.
    """
    from adaptation.performance import sparc

    if fs <= 0 or len(starts) < 2:
        return NAN
    arr = np.frombuffer(speeds, dtype=float) if len(speeds) else np.zeros(0)
    vals = []
    for a, b in zip(starts[:-1], starts[1:], strict=True):
        seg = arr[a:b]
        if seg.size >= min_s * fs and seg.max() > 1e-6:
            vals.append(sparc(seg, fs))
    return float(np.mean(vals)) if vals else NAN


class MirrorSquareLevel(Level):
    """The mirror-square game model (no pygame)."""

    name = "mirror-square"

    def __init__(self, config: MirrorSquareConfig, normalizer: Any = None) -> None:
        self.cfg = config
        self.a = config.half_side_m
        self._normalizer = normalizer
        self._notice: str | None = None
        self.model_source = "none"
        # where the view is drawn, for the mouse spring; kept across resets (the window stays)
        self._pointer_map = PointerMap()
        self.reset(None)

    # -- set-up ------------------------------------------------------------
    def _load_normalizer(self) -> None:
        if self._normalizer is not None:
            return
        from levels.mirror_square.bundle import resolve_model

        try:
            bundle, message = resolve_model(self.cfg.model_path)
        except ImportError as exc:  # adaptation.damping / bls not present
            bundle, message = None, f"BLS support unavailable ({exc})"
        self._notice = message
        if bundle is not None:
            self._normalizer = bundle.normalizer
            self.model_source = bundle.source
        else:
            self._normalizer = ScaleNormalizer()

    def reset(self, seed: int | None = None) -> None:
        cfg = self.cfg
        self.rng = np.random.default_rng(seed)
        self._load_normalizer()
        self.t = 0.0
        self._dt = 0.0
        self.k_healthy = cfg.healthy_damping
        self.k_impaired = cfg.impaired_damping
        self._cmd: Command | None = None
        self._seen_kh = NAN  # healthy value of the damping channel seen last tick
        self._cmd_k = (NAN, NAN)
        x0 = start_positions(self.a)
        self._h = (x0[0], x0[1], 0.0, 0.0)
        self._i = (x0[2], x0[3], 0.0, 0.0)
        self._obs: dict[str, Any] = {"t": 0.0, "a": self.a, "h": self._h, "i": self._i}
        self._fh = (0.0, 0.0)
        self._fi = (0.0, 0.0)
        # the per-tick features live in one float vector (kernels.F_*), stepped compiled
        m = self._m = np.zeros(K.FEATURES)
        m[K.F_A] = self.a
        m[K.F_TOL] = cfg.symmetry_tol_mm
        m[K.F_LP_ON] = 1.0 if cfg.speed_filter_hz > 0.0 else 0.0
        self._lp_dt = -1.0
        # laps: unwrapped progress along each side's own path, m
        m[K.F_S_H] = progress(x0[0], x0[1], self.a)
        m[K.F_S_I] = progress(-x0[2], x0[3], self.a)
        self.speed_h = self.speed_i = 0.0
        self.mirror_err_mm = 0.0
        self.in_symmetry = False
        # per-tick accumulators
        self._n = 0
        self.speeds_h = array("d")
        self.speeds_i = array("d")
        # sample index where each stroke (one side of the square) starts, per hand
        self.strokes_h: list[int] = [0]
        self.strokes_i: list[int] = [0]
        self.trace_h: list[tuple[float, float]] = []
        self._trace_every = 4
        # windows
        self._win_h: list[float] = []
        self._win_ticks = 0  # ticks in the window, valid or not: windows are in seconds
        self._win_i: list[float] = []
        self._win_n = 0
        self.windows: list[dict[str, float]] = []
        self.last_dissimilarity = NAN
        self._events: list[Event] = []
        self._started = False
        self._done = False
        self._sweep_trained: dict[str, Any] | None = None
        if cfg.condition == "sweep":
            from levels.mirror_square.laws import sweep_values

            self.sweep_schedule = sweep_values(cfg)
            self.duration = len(self.sweep_schedule) * cfg.sweep_hold_s
        else:
            self.sweep_schedule = np.zeros(0)
            self.duration = cfg.duration_s

    # -- inputs ------------------------------------------------------------
    def observation(self) -> Mapping[str, Any]:
        obs = self._obs
        obs["t"] = self.t
        obs["h"] = self._h
        obs["i"] = self._i
        return obs

    def human_effort(self, inputs: InputState, player: np.ndarray | None) -> np.ndarray:
        """Hand force per DOF (N): the virtual player's, else the human inputs.

        Healthy handle: W/A/S/D or arrow keys (``key_force`` per axis) plus the
        right stick. Impaired handle: a virtual spring from the mouse pointer
        (``mouse_stiffness``, capped at ``mouse_force_cap``) plus the left stick;
        the pointer is mapped onto the impaired square where the view draws it
        (:meth:`set_view_layout`). Tracked hands (a camera) pull both handles with
        the same spring instead (:meth:`_tracked_hands`); keys and sticks play a
        handle whose hand is not tracked (or before the table marker is calibrated).
        """
        if type(player) is np.ndarray and player.dtype == np.float64 and player.shape == (4,):
            f = player.tolist()
            if f[0] == f[0] and f[1] == f[1] and f[2] == f[2] and f[3] == f[3]:
                return player  # the virtual player plays both handles (no NaN: no human side)
        else:
            f = [float(v) for v in player] if player is not None else [NAN, NAN, NAN, NAN]
        cfg = self.cfg
        if inputs.hands:
            self._tracked_hands(inputs, f)
        if f[0] != f[0] or f[1] != f[1]:
            kx = inputs.key_axis("d", "a") + inputs.key_axis("right", "left")
            ky = inputs.key_axis("w", "s") + inputs.key_axis("up", "down")
            kx, ky = max(-1.0, min(1.0, kx)), max(-1.0, min(1.0, ky))
            norm = math.hypot(kx, ky)
            if norm > 1.0:
                kx, ky = kx / norm, ky / norm
            fx = cfg.key_force * kx + cfg.stick_force * inputs.axis("rx")
            fy = cfg.key_force * ky + cfg.stick_force * inputs.axis("ry")
            f[0], f[1] = fx, fy
        if f[2] != f[2] or f[3] != f[3]:
            fx = cfg.stick_force * inputs.axis("lx")
            fy = cfg.stick_force * inputs.axis("ly")
            if inputs.pointer is not None:
                tx, ty = pointer_to_impaired(
                    inputs.pointer[0], inputs.pointer[1], self.a, self._pointer_map
                )
                sx = cfg.mouse_stiffness * (tx - self._i[0])
                sy = cfg.mouse_stiffness * (ty - self._i[1])
                n = math.hypot(sx, sy)
                cap = cfg.mouse_force_cap
                if n > cap:
                    sx, sy = (sx * cap / n, sy * cap / n) if n > 0 else (0.0, 0.0)
                fx += sx
                fy += sy
            f[2], f[3] = fx, fy
        return np.array(f)

    def _spring(
        self, target: tuple[float, float], handle: tuple[float, ...]
    ) -> tuple[float, float]:
        """The mouse spring toward ``target`` (m, the handle's frame): ``mouse_stiffness``
        (N/m) times the offset, its length capped at ``mouse_force_cap`` (N)."""
        cfg = self.cfg
        sx = cfg.mouse_stiffness * (target[0] - handle[0])
        sy = cfg.mouse_stiffness * (target[1] - handle[1])
        n = math.hypot(sx, sy)
        cap = cfg.mouse_force_cap
        if n > cap:
            sx, sy = sx * cap / n, sy * cap / n
        return sx, sy

    def _tracked_hands(self, inputs: InputState, f: list[float]) -> None:
        """Tracked hands (a camera's markers, ``InputState.hands``) pull the handles the
        virtual player leaves (NaN entries of ``f``, N) with the mouse spring.

        A hand's target is its projection on the table plane (``HandPose.on_table``,
        m, table frame: x to the subject's right, y away) minus its square's centre:
        ``(-camera_centre_x_mm, camera_centre_y_mm)`` for the left hand,
        ``(+camera_centre_x_mm, camera_centre_y_mm)`` for the right, in mm. The
        ``camera_healthy`` hand moves the healthy handle, the other the impaired one.
        No table marker calibrated yet: no force from the hands.
        """
        cfg = self.cfg
        cx, cy = cfg.camera_centre_x_mm / 1000.0, cfg.camera_centre_y_mm / 1000.0
        impaired = "right" if cfg.camera_healthy == "left" else "left"
        for name, o, handle in ((cfg.camera_healthy, 0, self._h), (impaired, 2, self._i)):
            centre = (-cx if name == "left" else cx, cy)  # each hand's square on its side
            if f[o] == f[o] and f[o + 1] == f[o + 1]:
                continue  # the virtual player plays this handle
            h = inputs.hand(name)
            if h is None or h.on_table is None:
                continue
            target = (h.on_table[0] - centre[0], h.on_table[1] - centre[1])
            f[o], f[o + 1] = self._spring(target, handle)

    def set_view_layout(
        self, rect: tuple[float, float, float, float], window: tuple[float, float]
    ) -> None:
        """The view's rectangle (x, y, w, h) in a window of (w, h) pixels: the mouse
        pointer's frame (:class:`~levels.mirror_square.geometry.PointerMap`)."""
        self._pointer_map.set(rect, window)

    def set_live_parameter(self, name: str, value: Any) -> None:
        """Live ``healthy_damping`` (N·s/mm, [K_MIN, K_MAX]): the challenge level.

        Refused during the pre-train sweep, which holds the healthy damping
        fixed so that every window of the training data has the same challenge.
        """
        if name != "healthy_damping":
            super().set_live_parameter(name, value)
            return
        v = float(value)
        if not (math.isfinite(v) and K_MIN <= v <= K_MAX):
            raise ValueError(
                f"healthy_damping = {v:g} is out of range [{K_MIN:g}, {K_MAX:g}] N·s/mm"
            )
        if self.cfg.condition == "sweep":
            raise ValueError(
                "healthy_damping cannot change during the pre-train sweep: the sweep holds it "
                f"at {self.k_healthy:g} N·s/mm"
            )
        self.k_healthy = v
        self._events.append(Event("challenge", {"healthy_damping": v}))

    # -- the step ------------------------------------------------------------
    def step(
        self, sample: Sample | None, inputs: InputState, adapt: AdaptState, dt: float
    ) -> StepResult:
        self.t += dt
        self._dt = dt
        cfg = self.cfg
        events = self._events
        self._events = []
        if not self._started:
            self._started = True
            events.append(Event("trial_start", {"condition": cfg.condition}))
            if self._notice:
                events.append(Event("model_fallback", {"message": self._notice}))
        damp = adapt.damping
        if len(damp) == 2:
            self.k_impaired = damp[1]
            if damp[0] != self._seen_kh:
                # the channel's healthy value moved: a therapist pin or script, not a law
                # (a live change that the session mirrored into the channel is not a new one)
                if self._seen_kh == self._seen_kh and damp[0] != self.k_healthy:
                    self.k_healthy = damp[0]
                    events.append(Event("challenge", {"healthy_damping": damp[0]}))
                self._seen_kh = damp[0]
        if sample is None or not sample.valid:
            # the window is time, like the damping law's: a missing sample still counts
            self._win_ticks += 1
            if self._win_ticks * dt >= cfg.window_s - 1e-9:
                self._close_window(1.0 / dt)
            return StepResult(Performance(valid=False), tuple(events))
        hx, hy, ix, iy = sample.position.tolist()
        hvx, hvy, ivx, ivy = sample.velocity.tolist()
        fhx, fhy, fix, fiy = sample.force.tolist()
        self._h = (hx, hy, hvx, hvy)
        self._i = (ix, iy, ivx, ivy)
        m = self._m
        if dt != self._lp_dt and cfg.speed_filter_hz > 0.0:
            self._lp_dt = dt
            m[K.F_LP_A] = 1.0 - math.exp(-2.0 * math.pi * cfg.speed_filter_hz * dt)
        new = K.features_step(m, hx, hy, ix, iy, hvx, hvy, ivx, ivy, fhx, fhy, fix, fiy, dt)
        sh, si, err, in_sym = m[K.F_SPEED_H : K.F_IN_SYM + 1].tolist()
        self.speed_h, self.speed_i = sh, si
        self.mirror_err_mm = err
        self.in_symmetry = in_sym != 0.0
        self._n += 1
        self.speeds_h.append(sh)
        self.speeds_i.append(si)
        if self._n % self._trace_every == 0:
            self.trace_h.append((hx, hy))
            if len(self.trace_h) > 600:
                del self.trace_h[:100]
        if new:
            self._new_strokes(new, events)
        self._win_h.append(sh)
        self._win_i.append(si)
        self._win_ticks += 1
        if self._win_ticks * dt >= cfg.window_s - 1e-9:
            self._close_window(1.0 / dt)
        done = self.t >= self.duration - 1e-9
        if done and not self._done:
            self._done = True
            if cfg.condition == "sweep":
                events.append(Event("sweep_done", self._finish_sweep()))
            events.append(Event("trial_end", {"score": self.score}))
        if self.t > cfg.window_s + 1e-9:
            perf = Performance(signals={"speed_healthy": sh, "speed_impaired": si})
        else:
            perf = _SETTLING  # start transient: no adaptation decision on the first window
        return StepResult(
            perf,
            tuple(events),
            {"mirror_error_mm": err, "k_healthy": self.k_healthy, "k_impaired": self.k_impaired},
            done,
        )

    def _new_strokes(self, new: int, events: list[Event]) -> None:
        """Book the strokes and laps that :func:`~levels.mirror_square.kernels.features_step`
        found begun this tick (its ``NEW_*`` bits)."""
        if new & K.NEW_STROKE_H:  # a corner passed: a new stroke (one side of the square)
            self.strokes_h.append(len(self.speeds_h))
        if new & K.NEW_STROKE_I:
            self.strokes_i.append(len(self.speeds_i))
        if new & K.NEW_LAP_H:
            events.append(Event("lap", {"side": "healthy", "laps": self.laps_h}))
        if new & K.NEW_LAP_I:
            events.append(Event("lap", {"side": "impaired", "laps": self.laps_i}))

    @property
    def laps_h(self) -> int:
        """Laps completed by the healthy hand."""
        return int(self._m[K.F_LAPS_H])

    @property
    def laps_i(self) -> int:
        """Laps completed by the impaired hand."""
        return int(self._m[K.F_LAPS_I])

    @property
    def time_in_symmetry(self) -> float:
        """Time with the mirror error within ``symmetry_tol_mm``, s."""
        return float(self._m[K.F_TIS])

    @property
    def _sum_err(self) -> float:
        return float(self._m[K.F_SUM_ERR])

    @property
    def _sum_fdiff(self) -> float:
        return float(self._m[K.F_SUM_FDIFF])

    def _close_window(self, fs: float) -> None:
        from adaptation.performance import kinematic_features

        wh = np.asarray(self._win_h)
        wi = np.asarray(self._win_i)
        n_ticks = self._win_ticks
        self._win_h = []
        self._win_i = []
        self._win_ticks = 0
        if wh.size < max(2, n_ticks // 2):
            return  # mostly missing data: no features from this window
        fh = kinematic_features(wh, fs)
        fi = kinematic_features(wi, fs)
        norm = self._normalizer.transform(np.array([fh, fi], dtype=float))
        d = norm[1] - norm[0]
        L = float(d @ d)
        self.last_dissimilarity = L
        self.windows.append(
            {
                "t": round(self.t, 6),  # window end, s (the sum of dt drifts by ~1e-12)
                "mean_h": fh[0],
                "peak_h": fh[1],
                "peaks_h": fh[2],
                "mean_i": fi[0],
                "peak_i": fi[1],
                "peaks_i": fi[2],
                "L": L,
                "k_healthy": self.k_healthy,
                "k_impaired": self.k_impaired,
            }
        )

    def _finish_sweep(self) -> dict[str, Any]:
        """Train (or update) the model from this sweep and the earlier ones saved with it."""
        from levels.mirror_square.training import (
            load_sweeps,
            save_sweep,
            sweep_dir,
            sweep_records,
            train_bundle,
            update_bundle,
        )

        records = sweep_records(self.windows, self.cfg)
        self.sweep_records = records
        info: dict[str, Any] = {"windows": len(records["k_impaired"])}
        sweeps = [records]
        out = self.cfg.model_out
        existing = None
        if out:
            previous, skipped = load_sweeps(sweep_dir(out))
            sweeps = previous + sweeps
            if skipped:
                info["skipped_sweeps"] = skipped
            existing = self._existing_model(out)
        seed = int(self.rng.integers(2**31))
        try:
            if existing is not None:
                # an existing model is updated (eq. 5.5), not refitted: its normalizer and
                # maps stay, the new sweep's windows join its accumulators
                bundle, meta = update_bundle(existing, records)
            else:
                bundle, meta = train_bundle(sweeps, seed=seed)
        except (ValueError, ImportError) as exc:
            info["error"] = f"training failed: {exc}"
            self._sweep_trained = info
            return info
        info.update(meta)
        if not out:
            info["warning"] = (
                "the trained model was not saved: run the sweep with --subject ID "
                "or --set model_out=PATH"
            )
        else:
            from levels.mirror_square.bundle import save_bundle

            try:
                save_sweep(sweep_dir(out), records)
                info["model_path"] = str(save_bundle(out, bundle.model, bundle.normalizer, meta))
            except OSError as exc:
                info["error"] = f"cannot save the model to {out}: {exc}"
        self._sweep_trained = info
        return info

    @staticmethod
    def _existing_model(out: str) -> Any:
        """The model already saved at ``out`` (a 3-feature step model), or None."""
        from levels.mirror_square.bundle import ModelError, load_bundle

        path = Path(out).with_suffix(".npz")
        if not path.is_file():
            return None
        try:
            bundle = load_bundle(path)
        except ModelError as exc:
            log.warning("sweep: the model at %s is not usable (%s); training a new one", out, exc)
            return None
        if bundle.model.n_inputs != 3:
            return None
        return bundle

    # -- outputs -------------------------------------------------------------
    def device_command(self) -> Command:
        k = (self.k_healthy, self.k_impaired)
        if k != self._cmd_k:
            self._cmd_k = k
            self._cmd = Command(damping=as_vector((k[0], k[0], k[1], k[1])))
        assert self._cmd is not None
        return self._cmd

    @property
    def laps(self) -> int:
        return min(self.laps_h, self.laps_i)

    @property
    def score(self) -> float:
        return round(10.0 * self.time_in_symmetry + 100.0 * self.laps, 1)

    def snapshot(self) -> dict[str, Any]:
        return {
            "t": self.t,
            "duration": self.duration,
            "condition": self.cfg.condition,
            "half_side_m": self.a,
            "healthy": list(self._h),
            "impaired": list(self._i),
            "speed_healthy": self.speed_h,
            "speed_impaired": self.speed_i,
            "mirror_error_mm": self.mirror_err_mm,
            "symmetry_tol_mm": self.cfg.symmetry_tol_mm,
            "in_symmetry": self.in_symmetry,
            "time_in_symmetry": self.time_in_symmetry,
            "laps": self.laps,
            "laps_healthy": self.laps_h,
            "laps_impaired": self.laps_i,
            "k_healthy": self.k_healthy,
            "k_impaired": self.k_impaired,
            "dissimilarity": self.last_dissimilarity,
            "trace_healthy": self.trace_h[-300:],
            "notice": self._notice,
            "score": self.score,
            "sweep_step": self._sweep_step(),
        }

    def _sweep_step(self) -> tuple[int, int] | None:
        """(hold now, holds in all), 1-based, during the pre-train sweep; else None."""
        n = len(self.sweep_schedule)
        if not n:
            return None
        return min(int(self.t // self.cfg.sweep_hold_s) + 1, n), n

    def metrics(self) -> dict[str, Any]:
        """Evaluation metrics of the trial (docs/mirror-square.md, metrics), the key ones first.

        Bilateral errors are the means over windows of ``|x^I − x^H|``: mean
        speed (mm/s), peak speed (mm/s), number of peaks. ``force_difference_n``
        is the mean of ``| |F_H| − |F_I| |`` (N); ``position_error_mm`` the mean
        mirror error ``‖mirror(p_I) − p_H‖`` (mm); SPARC per side is the mean
        over its strokes (see :func:`stroke_sparc`); ``adjustment_delay_s``: see
        :func:`adjustment_delay` (None with ``adjustment_measurable`` False when the
        dissimilarity never dropped beyond its noise);
        ``damping_impaired`` is the final impaired damping (N·s/mm).
        """
        w = self.windows
        fs = 1.0 / self._dt if self._dt > 0 else 0.0
        out: dict[str, Any] = dict.fromkeys(
            (
                "dissimilarity_mean",
                "adjustment_delay_s",
                "mean_velocity_error",
                "peak_velocity_error",
                "n_peaks_error",
                "force_difference_n",
                "position_error_mm",
                "sparc_impaired",
                "sparc_healthy",
                "damping_impaired",
            ),
            NAN,
        )
        if w:

            def get(key: str) -> np.ndarray:
                return np.array([r[key] for r in w], dtype=float)

            L = get("L")
            out["dissimilarity_mean"] = float(L.mean())
            k_w = get("k_impaired")
            moved = np.flatnonzero(k_w != k_w[0])
            delay = adjustment_delay(
                get("t"), L, start_windows=int(moved[0]) if moved.size else None
            )
            out["adjustment_delay_s"] = delay
            # None: L never dropped beyond its noise; NaN: too few windows to tell
            out["adjustment_measurable"] = delay is not None and math.isfinite(delay)
            out["mean_velocity_error"] = float(np.mean(np.abs(get("mean_i") - get("mean_h"))))
            out["peak_velocity_error"] = float(np.mean(np.abs(get("peak_i") - get("peak_h"))))
            out["n_peaks_error"] = float(np.mean(np.abs(get("peaks_i") - get("peaks_h"))))
        if self._n:
            out["force_difference_n"] = self._sum_fdiff / self._n
            out["position_error_mm"] = self._sum_err / self._n
        for side, speeds, starts in (
            ("impaired", self.speeds_i, self.strokes_i),
            ("healthy", self.speeds_h, self.strokes_h),
        ):
            out[f"sparc_{side}"] = stroke_sparc(speeds, starts, fs)
        out["damping_impaired"] = self.k_impaired
        out.update(
            {
                "condition": self.cfg.condition,
                "damping_healthy": self.k_healthy,
                "time_in_symmetry_s": self.time_in_symmetry,
                "laps": self.laps,
                "laps_healthy": self.laps_h,
                "laps_impaired": self.laps_i,
                "duration_s": self.t,
                "windows": len(w),
                "model_source": self.model_source,
                "model_notice": self._notice,
            }
        )
        if w:
            L = np.array([r["L"] for r in w], dtype=float)
            out["dissimilarity_final"] = float(np.mean(L[-max(1, len(L) // 4) :]))
            t_w = np.array([r["t"] for r in w], dtype=float)
            k_w = np.array([r["k_impaired"] for r in w], dtype=float)
            out["damping_settle_s"] = settling_time(t_w, k_w, DAMPING_BAND)
            out["speed_healthy_mean"] = float(np.mean([r["mean_h"] for r in w]))
            out["speed_impaired_mean"] = float(np.mean([r["mean_i"] for r in w]))
        if self._sweep_trained is not None:
            out["sweep"] = self._sweep_trained
        return out
