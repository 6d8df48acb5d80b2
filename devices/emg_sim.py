"""Simulated 8-channel forearm surface EMG (docs/emg-trigger.md, "Simulated EMG").

Two muscle groups (flexors, extensors) with activations a_g ∈ [0, 1] become
per-channel band-limited Gaussian noise whose amplitude follows the
activation, mixed onto a ring of 8 electrodes (a Myo-style armband) through a
per-subject spatial pattern:

    x_c(t) = Σ_g W_cg · a_g(t) (1 + c_A F_g(t)) · n_gc(t) + v_c(t) + h_c(t) + b_c(t)   (S1)
    W_cg   = G_g [χ + (1 − χ) exp(κ (cos(φ_c + Δ − ψ_g) − 1))]                   (S2)
    n_gc   = √ρ m_g + √(1 − ρ) m'_gc,   m = √β_g lo + √(1 − β_g) hi               (S3)
    β_g    = β_0 + (β_1 − β_0) F_g                                                (S4)
    Ḟ_g    = a_g (1 − F_g)/T_f − (1 − a_g) F_g / T_r                              (S5)
    h_c    = H_c sin(2π f_mains t + θ_c),   b_c: Ornstein–Uhlenbeck, time constant T_b  (S6)

φ_c = 2πc/8 the electrode angles, Δ the session's electrode shift (armband
rotation), ψ_g the group's centre angle, κ its spatial concentration, χ the
crosstalk floor, G_g the group's gain (output units at full activation on the
centre electrode); "lo" and "hi" are unit-variance white noise band-passed
(Butterworth, order 3 each) to [f_lo, f_c] and [f_c, f_hi] with
f_c = √(f_lo f_hi), so the spectrum stays in [f_lo, f_hi] and fatigue F_g
(S5) shifts power to the low half (the median frequency falls) while the
amplitude grows by c_A F_g. ρ is the share of each group's noise common to
all electrodes (neighbouring electrodes see the same motor units). v_c is
white sensor noise, h_c mains hum, b_c baseline drift.

Output units: Myo-like raw counts (the shared recordings show about 2–5 RMS at
rest and 5–50 during contraction); ``quantize=True`` rounds and clips to the
Myo's signed 8-bit range.

Rates 200 Hz (Myo) to 2 kHz; the band's upper edge is clipped to 0.45·rate.
Every random draw comes from the injected ``numpy.random.Generator``; the
activation-independent streams (filtered muscle noise, sensor noise, drift)
are drawn and filtered in blocks of :data:`NOISE_BLOCK_S` from the session
start, so generating n samples in one call or in several gives the same signal
(filters, drift, hum phase and fatigue carry
over between calls).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy import signal

from devices import emg_kernels
from devices.emg_kernels import mix_samples

CHANNELS = 8
GROUPS = ("flexor", "extensor")
MIN_RATE_HZ = 200.0
MAX_RATE_HZ = 2000.0
MYO_RANGE = (-128.0, 127.0)
FILTER_ORDER = 3  # Butterworth order of each sub-band (6 poles per band-pass)
#: the muscle noise, sensor noise and drift do not depend on the activation: they are
#: generated 0.25 s at a time, so a call per control tick costs only the mixing (S1)
NOISE_BLOCK_S = 0.25


@dataclass(frozen=True)
class EmgSubject:
    """One subject's EMG pattern and recording conditions.

    ``flexor_angle`` / ``extensor_angle`` ψ_g (rad) the groups' centres on the
    electrode ring; ``concentration`` κ (dimensionless, > 0) of (S2);
    ``flexor_gain`` / ``extensor_gain`` G_g (counts RMS at full activation on the
    centre electrode); ``crosstalk`` χ ∈ [0, 1); ``common_share`` ρ ∈ [0, 1] of
    (S3); ``noise_rms`` sensor noise (counts RMS); ``hum_amplitude`` mean mains
    hum amplitude (counts); ``drift_rms`` baseline drift (counts RMS) with time
    constant ``drift_time`` (s).
    """

    flexor_angle: float
    extensor_angle: float
    concentration: float = 2.0
    flexor_gain: float = 35.0
    extensor_gain: float = 40.0
    crosstalk: float = 0.1
    common_share: float = 0.3
    noise_rms: float = 1.5
    hum_amplitude: float = 1.0
    drift_rms: float = 0.5
    drift_time: float = 2.0

    def __post_init__(self) -> None:
        if not (self.concentration > 0 and 0 <= self.crosstalk < 1 and 0 <= self.common_share <= 1):
            raise ValueError(f"EMG subject needs κ > 0, χ in [0, 1), ρ in [0, 1]: {self}")
        if (
            min(
                self.flexor_gain,
                self.extensor_gain,
                self.noise_rms,
                self.hum_amplitude,
                self.drift_rms,
            )
            < 0
            or self.drift_time <= 0
        ):
            raise ValueError(f"EMG subject gains and noise levels must be >= 0: {self}")

    @classmethod
    def draw(cls, rng: np.random.Generator) -> EmgSubject:
        """A virtual subject: flexor centre uniform on the ring, extensors roughly
        opposite (π ± 0.4 rad), κ ∈ [1.2, 3], gains 25–50 counts, crosstalk
        0.05–0.2, noise 1–2 counts, hum 0.3–2 counts, drift 0.2–1 counts."""
        psi_f = float(rng.uniform(0.0, 2.0 * math.pi))
        return cls(
            flexor_angle=psi_f,
            extensor_angle=float((psi_f + math.pi + rng.uniform(-0.4, 0.4)) % (2.0 * math.pi)),
            concentration=float(rng.uniform(1.2, 3.0)),
            flexor_gain=float(rng.uniform(25.0, 50.0)),
            extensor_gain=float(rng.uniform(25.0, 50.0)),
            crosstalk=float(rng.uniform(0.05, 0.2)),
            common_share=float(rng.uniform(0.2, 0.4)),
            noise_rms=float(rng.uniform(1.0, 2.0)),
            hum_amplitude=float(rng.uniform(0.3, 2.0)),
            drift_rms=float(rng.uniform(0.2, 1.0)),
        )

    def quiet(self) -> EmgSubject:
        """The same muscles without sensor noise, hum or drift (for checks of the
        muscle signal alone)."""
        return replace(self, noise_rms=0.0, hum_amplitude=0.0, drift_rms=0.0)


@dataclass(frozen=True)
class FatigueParams:
    """Fatigue (S4, S5): ``time`` T_f (s) to fatigue under full activation,
    ``recovery`` T_r (s), ``amplitude_gain`` c_A (amplitude × (1 + c_A) when
    fully fatigued), ``low_share`` (β_0, β_1) the low-band power share fresh and
    fully fatigued."""

    time: float = 60.0
    recovery: float = 120.0
    amplitude_gain: float = 0.3
    low_share: tuple[float, float] = (0.5, 0.9)

    def __post_init__(self) -> None:
        b0, b1 = self.low_share
        if not (self.time > 0 and self.recovery > 0 and self.amplitude_gain >= 0):
            raise ValueError(f"fatigue needs positive times and amplitude_gain >= 0: {self}")
        if not (0 <= b0 <= 1 and 0 <= b1 <= 1):
            raise ValueError(f"fatigue low_share values must be in [0, 1]: {self}")


def _noise_gain(sos: np.ndarray, rate: float) -> float:
    """RMS of the filter's output for unit white noise (√Σh²), from a long impulse response."""
    n = int(4 * rate)
    impulse = np.zeros(n)
    impulse[0] = 1.0
    h = signal.sosfilt(sos, impulse)
    return float(np.sqrt(np.sum(h * h)))


class EmgSimulator:
    """Streaming generator of (S1)–(S6) for one subject at ``rate_hz`` (200..2000).

    ``mains_hz`` 50 or 60; ``band`` (f_lo, f_hi) in Hz of the muscle signal;
    ``session_shift`` Δ (rad) the electrode shift of the first session (see
    :meth:`new_session`); ``shift_sd`` the standard deviation (rad) of a drawn
    shift; ``quantize`` rounds and clips to the Myo's 8-bit range.
    """

    channels = CHANNELS

    def __init__(
        self,
        subject: EmgSubject,
        rate_hz: float,
        rng: np.random.Generator,
        mains_hz: float = 50.0,
        band: tuple[float, float] = (20.0, 150.0),
        session_shift: float = 0.0,
        shift_sd: float = 0.15,
        fatigue: FatigueParams | None = None,
        quantize: bool = False,
    ) -> None:
        if not (MIN_RATE_HZ <= rate_hz <= MAX_RATE_HZ):
            raise ValueError(f"EMG rate must be {MIN_RATE_HZ:g}..{MAX_RATE_HZ:g} Hz, got {rate_hz}")
        if mains_hz not in (50.0, 60.0):
            raise ValueError(f"mains frequency must be 50 or 60 Hz, got {mains_hz}")
        f_lo, f_hi = float(band[0]), min(float(band[1]), 0.45 * rate_hz)
        if not (0.0 < f_lo < f_hi):
            raise ValueError(f"band {band} Hz is empty at {rate_hz:g} Hz (upper edge <= 0.45 rate)")
        if not math.isfinite(session_shift) or shift_sd < 0:
            raise ValueError("session_shift must be finite and shift_sd >= 0")
        self.subject = subject
        self.rate = float(rate_hz)
        self.mains = float(mains_hz)
        self.band = (f_lo, f_hi)
        self.split = math.sqrt(f_lo * f_hi)
        self.fatigue_params = fatigue or FatigueParams()
        self.shift_sd = float(shift_sd)
        self.quantize = quantize
        self._rng = rng
        self._sos_lo = signal.butter(
            FILTER_ORDER, (f_lo, self.split), "bandpass", fs=self.rate, output="sos"
        )
        self._sos_hi = signal.butter(
            FILTER_ORDER, (self.split, f_hi), "bandpass", fs=self.rate, output="sos"
        )
        self._norm_lo = 1.0 / _noise_gain(self._sos_lo, self.rate)
        self._norm_hi = 1.0 / _noise_gain(self._sos_hi, self.rate)
        # streams per sub-band: 2 groups x (1 common + 8 channels)
        self._streams = len(GROUPS) * (1 + CHANNELS)
        #: samples of activation-independent noise generated at a time (0.25 s)
        self._block = max(1, int(round(NOISE_BLOCK_S * self.rate)))
        self.invalid_inputs = 0
        fp = self.fatigue_params
        mp = np.zeros(emg_kernels.MIX_PARAMS)
        mp[emg_kernels.M_RATE], mp[emg_kernels.M_MAINS] = self.rate, self.mains
        mp[emg_kernels.M_NORM_LO], mp[emg_kernels.M_NORM_HI] = self._norm_lo, self._norm_hi
        mp[emg_kernels.M_ROOT_C] = math.sqrt(subject.common_share)
        mp[emg_kernels.M_ROOT_I] = math.sqrt(1.0 - subject.common_share)
        mp[emg_kernels.M_T_FATIGUE], mp[emg_kernels.M_T_RECOVER] = fp.time, fp.recovery
        mp[emg_kernels.M_AMP_GAIN] = fp.amplitude_gain
        mp[emg_kernels.M_BETA0], mp[emg_kernels.M_BETA1] = fp.low_share
        self._mix_params = mp
        self._held = np.zeros((1, len(GROUPS)))  # the held activation row of a tick
        self._start_session(float(session_shift))

    # -- sessions -------------------------------------------------------------
    def _start_session(self, shift: float) -> None:
        self.shift = shift
        s = self.subject
        phi = 2.0 * math.pi * np.arange(CHANNELS) / CHANNELS + shift
        w = np.empty((CHANNELS, len(GROUPS)))
        for g, (psi, gain) in enumerate(
            ((s.flexor_angle, s.flexor_gain), (s.extensor_angle, s.extensor_gain))
        ):
            spatial = np.exp(s.concentration * (np.cos(phi - psi) - 1.0))
            w[:, g] = gain * (s.crosstalk + (1.0 - s.crosstalk) * spatial)
        self._mixing = w
        # filter states, streams first and time last (sosfilt's fast layout)
        self._zi_lo = np.zeros((self._sos_lo.shape[0], self._streams, 2))
        self._zi_hi = np.zeros((self._sos_hi.shape[0], self._streams, 2))
        self._fatigue = np.zeros(len(GROUPS))
        self._drift = s.drift_rms * self._rng.standard_normal(CHANNELS)  # stationary start
        self._k = 0  # samples since the session started
        #: the prefetched noise block, rows: lo, hi (streams each), sensor, drift (8 each)
        self._blk: np.ndarray | None = None
        self._blk_i = 0
        # hum: per-channel amplitude and phase of this session
        self._hum_amp = s.hum_amplitude * self._rng.uniform(0.5, 1.5, CHANNELS)
        self._hum_phase = self._rng.uniform(0.0, 2.0 * math.pi, CHANNELS)
        # per channel: mixing W (one column per group), hum amplitude, hum phase
        self._channels = np.ascontiguousarray(np.column_stack([w, self._hum_amp, self._hum_phase]))
        self._warm_up()

    def _warm_up(self) -> None:
        """Run the filters from rest for a second so the first block has no start-up
        transient (the draws come from the same generator)."""
        n = int(self.rate)
        noise = self._rng.standard_normal((n, self._streams * 2))
        _, self._zi_lo = signal.sosfilt(
            self._sos_lo, np.ascontiguousarray(noise[:, : self._streams].T), zi=self._zi_lo
        )
        _, self._zi_hi = signal.sosfilt(
            self._sos_hi, np.ascontiguousarray(noise[:, self._streams :].T), zi=self._zi_hi
        )

    def new_session(self, shift: float | None = None) -> float:
        """Start a new recording session: electrodes rotated by ``shift`` rad (drawn
        ~ N(0, shift_sd) if None), fatigue recovered, drift and hum re-drawn.
        Returns the shift."""
        if shift is None:
            shift = float(self._rng.normal(0.0, self.shift_sd))
        if not math.isfinite(shift):
            raise ValueError("electrode shift must be finite")
        self._start_session(float(shift))
        return self.shift

    # -- read-out -------------------------------------------------------------
    @property
    def mixing(self) -> np.ndarray:
        """W of (S2), shape (8, 2): counts RMS per channel at full activation."""
        return self._mixing.copy()

    @property
    def fatigue(self) -> np.ndarray:
        """F_g of (S5) for (flexor, extensor), each in [0, 1]."""
        return self._fatigue.copy()

    @property
    def time(self) -> float:
        """Seconds since the session started (samples generated / rate)."""
        return self._k / self.rate

    # -- generation -----------------------------------------------------------
    def _refill(self) -> None:
        """The next block of the activation-independent streams: filtered muscle
        noise (lo, hi), sensor noise and baseline drift (S3, S6), from one block of
        standard normals. Blocks have a fixed length from the session start, so the
        signal does not depend on how generate() calls split the samples."""
        b = self._block
        s = self.subject
        st = self._streams
        draws = self._rng.standard_normal((b, 2 * st + 2 * CHANNELS)).T.copy()
        lo, self._zi_lo = signal.sosfilt(self._sos_lo, draws[:st], zi=self._zi_lo)
        hi, self._zi_hi = signal.sosfilt(self._sos_hi, draws[st : 2 * st], zi=self._zi_hi)
        sensor = s.noise_rms * draws[2 * st : 2 * st + CHANNELS]
        rho_b = math.exp(-1.0 / (self.rate * s.drift_time))
        kick = (s.drift_rms * math.sqrt(1.0 - rho_b * rho_b)) * draws[2 * st + CHANNELS :]
        drift, _zf = signal.lfilter([1.0], [1.0, -rho_b], kick, zi=(rho_b * self._drift)[:, None])
        self._drift = drift[:, -1].copy()
        self._blk = np.ascontiguousarray(np.vstack([lo, hi, sensor, drift]))
        self._blk_i = 0

    def _activations(self, activations: np.ndarray | tuple[float, float], n: int) -> np.ndarray:
        """Activations as a (1, 2) (held) or (n, 2) array in [0, 1]; values outside are
        clipped and NaN is rest, both counted in ``invalid_inputs``."""
        if type(activations) is tuple and len(activations) == len(GROUPS):
            f, e = activations  # the per-tick path: a held pair of floats
            if 0.0 <= f <= 1.0 and 0.0 <= e <= 1.0:
                held = self._held
                held[0, 0], held[0, 1] = f, e
                return held
        a = np.asarray(activations, dtype=float)
        if a.shape == (len(GROUPS),):
            a = a[None, :]
        elif a.shape != (n, len(GROUPS)):
            raise ValueError(
                f"activations must have shape (2,) or ({n}, 2) (flexor, extensor), got {a.shape}"
            )
        bad = ~np.isfinite(a) | (a < 0.0) | (a > 1.0)
        if bad.any():  # counted, never fatal: NaN is rest, the rest clipped to [0, 1]
            self.invalid_inputs += int(bad.sum()) * (n if a.shape[0] == 1 else 1)
            a = np.clip(np.nan_to_num(a, nan=0.0, posinf=1.0, neginf=0.0), 0.0, 1.0)
        return np.ascontiguousarray(a)

    def generate(self, activations: np.ndarray | tuple[float, float], n_samples: int) -> np.ndarray:
        """The next ``n_samples`` samples, shape (n_samples, 8), in counts.

        ``activations``: (flexor, extensor) in [0, 1], either one pair held for
        the block or one pair per sample, shape (n_samples, 2). Values outside
        [0, 1] are clipped and NaN is taken as 0 (rest); both are counted in
        ``invalid_inputs`` (once per sample they apply to). The mixing (S1)-(S5)
        runs in :func:`devices.emg_kernels.mix_samples`.
        """
        n = int(n_samples)
        if n < 0 or n != n_samples:
            raise ValueError(f"n_samples must be a non-negative integer, got {n_samples}")
        if n == 0:
            return np.zeros((0, CHANNELS))
        a = self._activations(activations, n)
        x = np.empty((n, CHANNELS))
        done = 0
        while done < n:
            if self._blk is None or self._blk_i >= self._block:
                self._refill()
            i = self._blk_i
            k = min(n - done, self._block - i)
            mix_samples(
                self._mix_params,
                self._channels,
                self._blk,
                i,
                a if a.shape[0] == 1 else a[done : done + k],
                self._fatigue,
                self._k,
                x if k == n else x[done : done + k],
            )
            self._blk_i = i + k
            self._k += k
            done += k
        if self.quantize:
            x = np.clip(np.round(x), *MYO_RANGE)
        return x
