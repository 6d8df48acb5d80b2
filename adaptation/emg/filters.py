"""sEMG pre-filtering, chosen from the sample rate, stateful across batches.

Surface EMG carries its power between about 20 and 450 Hz. A band-pass with
those edges needs a sample rate above 2 × 450 Hz; the Myo armband samples at
200 Hz (Nyquist 100 Hz), where only the low edge can be applied. So:

- rate >= 1 kHz (``450 Hz <= 0.9 × Nyquist``): Butterworth band-pass
  ``highpass_hz``–``lowpass_hz`` plus a notch at the mains frequency;
- below that: Butterworth high-pass at ``highpass_hz`` plus the notch (when
  the mains frequency is below Nyquist).

The filter is one second-order-section cascade (designed by ``scipy.signal``)
with its state carried from batch to batch, so filtering a recording in
pieces gives the same output as filtering it at once. It runs in
:func:`adaptation.emg.kernels.sos_cascade`, the recursion of
``scipy.signal.sosfilt`` compiled (same operations in the same order, so the
same output to the last bit) without sosfilt's per-call overhead: a 50 ms batch
at 1200 Hz costs ~3 µs instead of ~30 µs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from adaptation.emg.kernels import sos_cascade


@dataclass(frozen=True)
class FilterSpec:
    """Design parameters of the pre-filter.

    Attributes:
        rate_hz: sample rate, Hz (> 0).
        highpass_hz: low cut-off, Hz (removes motion artefacts and drift).
        lowpass_hz: high cut-off of the band-pass, Hz (used only when the rate allows).
        mains_hz: notch frequency, Hz (50 or 60); 0 disables the notch.
        notch_q: quality factor of the notch (centre / -3 dB width).
        order: Butterworth order of the high-pass or of each band-pass edge.
    """

    rate_hz: float
    highpass_hz: float = 20.0
    lowpass_hz: float = 450.0
    mains_hz: float = 50.0
    notch_q: float = 30.0
    order: int = 4

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"rate_hz must be > 0, got {self.rate_hz}")
        nyquist = self.rate_hz / 2
        if not 0 < self.highpass_hz < nyquist:
            raise ValueError(
                f"highpass_hz must be in (0, {nyquist:g}) Hz at {self.rate_hz:g} Hz, "
                f"got {self.highpass_hz}"
            )
        if self.lowpass_hz <= self.highpass_hz:
            raise ValueError("lowpass_hz must be above highpass_hz")
        if self.mains_hz < 0 or self.notch_q <= 0 or self.order < 1:
            raise ValueError("mains_hz >= 0, notch_q > 0 and order >= 1 are required")

    @property
    def band_pass(self) -> bool:
        """True when the rate allows the band-pass (``lowpass_hz <= 0.9 × Nyquist``)."""
        return self.lowpass_hz <= 0.9 * self.rate_hz / 2

    @property
    def notch(self) -> bool:
        return 0 < self.mains_hz < 0.95 * self.rate_hz / 2

    def describe(self) -> str:
        core = (
            f"band-pass {self.highpass_hz:g}-{self.lowpass_hz:g} Hz"
            if self.band_pass
            else f"high-pass {self.highpass_hz:g} Hz"
        )
        notch = f" + notch {self.mains_hz:g} Hz (Q {self.notch_q:g})" if self.notch else ""
        return f"Butterworth order {self.order} {core}{notch} at {self.rate_hz:g} Hz"


def design_sos(spec: FilterSpec) -> np.ndarray:
    """The second-order sections of ``spec``: (sections, 6)."""
    if spec.band_pass:
        core = signal.butter(
            spec.order,
            [spec.highpass_hz, spec.lowpass_hz],
            btype="bandpass",
            fs=spec.rate_hz,
            output="sos",
        )
    else:
        core = signal.butter(
            spec.order, spec.highpass_hz, btype="highpass", fs=spec.rate_hz, output="sos"
        )
    if not spec.notch:
        return np.ascontiguousarray(core)
    b, a = signal.iirnotch(spec.mains_hz, spec.notch_q, fs=spec.rate_hz)
    return np.ascontiguousarray(np.vstack([core, signal.tf2sos(b, a)]))


class EmgFilter:
    """Stateful multi-channel pre-filter.

    Non-finite input values are replaced by 0 before filtering (and counted
    in ``nonfinite_count``) so that one bad sample cannot poison the filter
    state; detecting a bad channel is the safety gate's job.
    """

    def __init__(self, spec: FilterSpec, n_channels: int) -> None:
        if n_channels < 1:
            raise ValueError("n_channels must be >= 1")
        self.spec = spec
        self.n_channels = n_channels
        self.sos = design_sos(spec)
        self._zi_unit = signal.sosfilt_zi(self.sos)  # steady state for a unit step
        self._zi: np.ndarray | None = None
        self.nonfinite_count = 0

    def reset(self) -> None:
        """Forget the state: the next batch starts as a new recording."""
        self._zi = None
        self.nonfinite_count = 0

    def process(self, batch: np.ndarray) -> np.ndarray:
        """Filter a batch (n, channels) -> (n, channels), continuing the last batch.

        The first batch after construction or :meth:`reset` starts from the
        steady state for its first sample (no start-up transient from a DC offset).
        """
        x = np.asarray(batch, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self.n_channels:
            raise ValueError(f"expected (n, {self.n_channels}) samples, got shape {x.shape}")
        y = np.empty(x.shape)
        if x.shape[0] == 0:
            return y
        zi = self._zi
        if zi is None:
            first = np.where(np.isfinite(x[0]), x[0], 0.0)
            # (sections, 2) x (channels,) -> (sections, 2, channels)
            zi = self._zi_unit[:, :, None] * first[None, None, :]
        elif zi.shape != self._zi_unit.shape + (self.n_channels,):
            # the kernel does not check bounds: a state of another shape must not reach it
            raise ValueError(f"filter state of shape {zi.shape} does not fit this filter")
        elif zi.dtype != np.float64 or not zi.flags.c_contiguous:
            zi = np.ascontiguousarray(zi, dtype=np.float64)
        self._zi = zi
        self.nonfinite_count += sos_cascade(self.sos, zi, x, y)
        return y


def filter_recording(samples: np.ndarray, spec: FilterSpec) -> np.ndarray:
    """Filter a whole recording at once (same result as batch by batch)."""
    return EmgFilter(spec, int(np.asarray(samples).shape[1])).process(samples)
