"""Parameters of the mirror-square game.

Units used throughout the game:

- positions of each handle in its own frame, origin at the centre of its
  square, x to the subject's right, y away from the subject: m on the device
  (``Sample``), mm in the game's displays and metrics;
- speeds in mm/s (the adaptation law's unit), forces in N;
- damping ``K`` in N·s/mm (force in N per speed in mm/s), the source robot's
  unit; 0.001..0.015 N·s/mm is 1..15 N·s/m.
"""

from __future__ import annotations

from dataclasses import dataclass

from levels.params import param

CONDITIONS: tuple[str, ...] = ("unassisted", "fixed-step", "bls", "sweep")
K_MIN = 0.001  # N·s/mm, device damping range (source robot)
K_MAX = 0.015


@dataclass(frozen=True)
class MirrorSquareConfig:
    """Mirror-square parameters (see the module docstring for units)."""

    condition: str = param(
        "bls",
        choices=CONDITIONS,
        help="impaired-side damping: unassisted (fixed), fixed-step rule, bls, "
        "or sweep (pre-train sweep that records training data and trains a model)",
    )
    healthy_damping: float = param(
        0.008,
        min=K_MIN,
        max=K_MAX,
        unit="N·s/mm",
        live=True,
        help="damping of the healthy (master) handle: the challenge level",
    )
    impaired_damping: float = param(
        0.008, min=K_MIN, max=K_MAX, unit="N·s/mm", help="impaired damping at the start"
    )
    mass_kg: float = param(0.5, min=0.05, max=5.0, unit="kg", help="moving mass M per handle")
    side_mm: float = param(200.0, min=50.0, max=400.0, unit="mm", help="side of the square")
    duration_s: float = param(
        900.0, min=5.0, max=7200.0, unit="s", help="session length: 15 min (the sweep sets its own)"
    )
    window_s: float = param(
        1.0, min=0.25, max=5.0, unit="s", help="feature window and adaptation period"
    )
    fixed_step: float = param(
        0.0005, min=0.00001, max=0.003, unit="N·s/mm", help="step of the fixed-step rule"
    )
    dk_limit: float = param(
        0.003, min=0.0001, max=0.014, unit="N·s/mm", help="saturation of one damping step"
    )
    decay: float = param(
        0.001, min=0.0, max=1.0, help="decay of the step while the dissimilarity is small"
    )
    # the source's 0.015 is on another scale: on our z-scored features a pair of sides that
    # move alike has a median L of about 0.5 (docs/mirror-square.md, departures table)
    threshold: float = param(
        0.5, min=0.0, max=100.0, help="dissimilarity below which the step decays"
    )
    num_substeps: int = param(
        10, min=1, max=240, help="log-interpolated damping sub-steps spread over one window"
    )
    speed_filter_hz: float = param(
        5.0,
        min=0.0,
        max=60.0,
        unit="Hz",
        help="low-pass (2 cascaded 1-pole) of the handle speeds before features; 0: off",
    )
    symmetry_tol_mm: float = param(
        60.0, min=1.0, max=200.0, unit="mm", help="mirror error counted as 'in symmetry'"
    )
    sweep_start: float = param(K_MIN, min=K_MIN, max=K_MAX, unit="N·s/mm", help="sweep start")
    sweep_stop: float = param(K_MAX, min=K_MIN, max=K_MAX, unit="N·s/mm", help="sweep end")
    sweep_step: float = param(0.0002, min=0.00005, max=0.014, unit="N·s/mm", help="sweep increment")
    sweep_hold_s: float = param(5.0, min=1.0, max=60.0, unit="s", help="hold per sweep step")
    mouse_stiffness: float = param(
        60.0, min=0.0, max=500.0, unit="N/m", help="virtual spring pointer -> impaired handle"
    )
    mouse_force_cap: float = param(
        1.5, min=0.0, max=10.0, unit="N", help="cap of the mouse spring force (weak arm: low)"
    )
    stick_force: float = param(
        2.0, min=0.0, max=10.0, unit="N", help="hand force at full gamepad stick deflection"
    )
    key_force: float = param(2.0, min=0.0, max=10.0, unit="N", help="hand force of a held key")
    camera_healthy: str = param(
        "left",
        choices=("left", "right"),
        help="camera input: the hand (marker 1 left, marker 0 right) that moves the healthy "
        "handle; the other moves the impaired one",
    )
    camera_centre_x_mm: float = param(
        150.0,
        min=0.0,
        max=400.0,
        unit="mm",
        help="camera input: the left hand's square is centred this far left of the table "
        "marker, the right hand's this far right (table frame)",
    )
    camera_centre_y_mm: float = param(
        160.0,
        min=-400.0,
        max=600.0,
        unit="mm",
        help="camera input: the squares' centres lie this far beyond the table marker "
        "(away from the subject), table frame",
    )
    model_path: str = param("", help="BLS model (.npz) to use; empty: the shipped default model")
    model_out: str = param(
        "", help="sweep condition: where to save the trained model (.npz); empty: not saved"
    )
    trajectory_file: str = param(
        "", help="recorded healthy trajectory (CSV t_s,x_mm,y_mm); empty: the shipped one"
    )

    def validate(self) -> None:
        if self.sweep_stop < self.sweep_start:
            raise ValueError(
                f"sweep_stop ({self.sweep_stop:g}) must be >= sweep_start ({self.sweep_start:g})"
            )
        # the sweep trains on the windows of a hold after its first (the first one mixes
        # the previous damping in), so a hold shorter than two windows trains nothing
        if self.condition == "sweep" and self.sweep_hold_s < 2.0 * self.window_s:
            raise ValueError(
                f"sweep_hold_s ({self.sweep_hold_s:g} s) must be at least twice window_s "
                f"({self.window_s:g} s): each hold keeps only its windows after the first, so "
                f"a shorter hold gives the sweep nothing to train on"
            )

    @property
    def half_side_m(self) -> float:
        return self.side_mm / 2000.0
