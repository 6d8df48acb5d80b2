"""Parameters of the emg-trigger game (docs/emg-trigger.md, "Game").

Units: angles in rad, times in s, rates in Hz, EMG in device counts.
"""

from __future__ import annotations

from dataclasses import dataclass

from adaptation.emg.classifiers import CLASSIFIERS
from levels.params import param

CONTROLLERS: tuple[str, ...] = ("adaptive", "pd")
#: fixed-step rate of the game: rules, decoder, cues, adaptation and recording. The
#: exoskeleton's joint controllers run their own loop at 600 Hz inside each tick (5 steps
#: a tick, each 4 physics sub-steps: 2.4 kHz; model.py JOINT_HZ, joint.py validates it)
CONTROL_HZ = 120


@dataclass(frozen=True)
class EmgTriggerConfig:
    """Emg-trigger parameters (module docstring for units)."""

    controller: str = param(
        "adaptive", choices=CONTROLLERS, help="joint controller: AFSMC (eq 10-20) or PD"
    )
    amplitude: float = param(
        0.35, min=0.05, max=0.6, unit="rad", help="A of q_d = ±A(1 − cos ωt); the peak is 2A"
    )
    omega: float = param(
        2.0, min=0.5, max=4.0, unit="rad/s", help="ω of the triggered movement (2π/ω s long)"
    )
    gain_scale: float = param(
        1.0, min=0.5, max=1.5, help="controller gains × this (assistance limits: 0.5..1.5)"
    )
    emg_rate: float = param(
        1200.0,
        min=200.0,
        max=2000.0,
        unit="Hz",
        help="EMG sample rate (1200 Hz, as g.tec amplifiers run: 10 samples per 120 Hz tick)",
    )
    classifier: str = param("lda", choices=CLASSIFIERS, help="the decoder's classifier")
    vote_n: int = param(3, min=1, max=9, help="majority vote over this many 50 ms decisions")
    gap_easy_s: float = param(
        4.0, min=1.0, max=20.0, unit="s", help="rest between cues at difficulty 0"
    )
    gap_hard_s: float = param(
        3.4, min=1.0, max=20.0, unit="s", help="rest between cues at difficulty 1"
    )
    hold_easy_s: float = param(
        2.0, min=0.3, max=10.0, unit="s", help="cue (hold) length at difficulty 0"
    )
    hold_hard_s: float = param(
        0.8, min=0.3, max=10.0, unit="s", help="cue (hold) length at difficulty 1"
    )
    cues: int = param(24, min=1, max=500, help="cues per session (a third of them rest)")
    calibrate: str = param(
        "auto",
        choices=("auto", "always"),
        help="auto: calibrate when the subject has no model (recalibration offered); always",
    )
    calib_reps: int = param(3, min=1, max=10, help="calibration repetitions of each class")
    calib_hold_s: float = param(
        3.0, min=1.0, max=10.0, unit="s", help="calibration: hold time of each prompt"
    )
    calib_countdown_s: float = param(
        2.0, min=0.5, max=10.0, unit="s", help="calibration: countdown before each prompt"
    )
    offer_s: float = param(
        4.0, min=0.0, max=30.0, unit="s", help="how long recalibration is offered at the start"
    )
    flat_counts: float = param(
        0.05, min=0.0, max=10.0, unit="counts", help="a channel whose spread is below this is flat"
    )
    saturation_counts: float = param(
        127.0, min=1.0, max=1e6, unit="counts", help="|x| at or above this is saturated"
    )
    model_path: str = param("", help="the subject's trained decoder (.npz); empty: calibrate")
    model_out: str = param("", help="where calibration saves the decoder (.npz); empty: nowhere")

    def validate(self) -> None:
        if self.hold_hard_s > self.hold_easy_s:
            raise ValueError("hold_hard_s must not exceed hold_easy_s (harder = shorter)")
        if self.gap_hard_s > self.gap_easy_s:
            raise ValueError("gap_hard_s must not exceed gap_easy_s (harder = faster pace)")
