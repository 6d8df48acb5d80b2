"""Parameters of the tunnels-and-coins game (docs/tunnels.md).

Units used throughout the game:

- joint angles in rad (flexion positive), joint torques in N·m;
- the tracking error ``e = y − y_d`` is measured minus desired SEA torque, N·m;
- "distance" along a tunnel is measured in seconds of travel (the tunnels
  scroll at a constant speed), so widths narrow in N·m per second survived;
- the adaptation law's windowed mean squared error ``ē`` is in (N·m)².
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from levels.params import param

PROTOCOLS: tuple[str, ...] = ("training", "evaluation")
DIRECTIONS: tuple[str, ...] = ("augment-when-struggling", "guide-when-struggling")
JOINTS: tuple[str, ...] = ("mcp", "pip")
#: Hz: game rules, adaptation and recording; the simulated device integrates at 600 Hz inside
CONTROL_HZ = 300


@dataclass(frozen=True)
class TunnelsConfig:
    """Tunnels parameters; see the module docstring for units."""

    # -- protocol --------------------------------------------------------
    training_s: float = param(
        900.0, min=10.0, max=7200.0, unit="s", help="training protocol length (runs repeat)"
    )
    eval_trials: int = param(10, min=1, max=100, help="evaluation protocol: number of trials")
    trial_max_s: float = param(
        300.0,
        min=2.0,
        max=3600.0,
        unit="s",
        help="evaluation trial length if no wall is hit (a safety net: walls end trials)",
    )
    rest_s: float = param(1.5, min=0.0, max=30.0, unit="s", help="pause between runs")
    grace_s: float = param(
        1.0, min=0.0, max=10.0, unit="s", help="start of a run in which walls do not count"
    )
    # -- tunnel geometry and coins --------------------------------------
    width0: float = param(
        0.08, min=0.005, max=0.5, unit="N·m", live=True, help="tunnel half-width at run start"
    )
    width_min: float = param(
        0.015, min=0.001, max=0.5, unit="N·m", live=True, help="narrowest half-width"
    )
    narrowing: float = param(
        0.001,
        min=0.0,
        max=0.1,
        unit="N·m/s",
        live=True,
        help="half-width lost per second travelled (linear narrowing)",
    )
    coin_spacing_s: float = param(
        2.0, min=0.2, max=30.0, unit="s", help="distance between coins on one tunnel"
    )
    coin_radius: float = param(
        0.6,
        min=0.05,
        max=1.0,
        help="a coin is collected within this fraction of the current half-width",
    )
    scroll_px_s: float = param(
        160.0,
        min=20.0,
        max=1000.0,
        unit="px/s",
        help="view: tunnel scroll speed in a 1280 px wide window (scaled with the width)",
    )
    torque_valid_max: float = param(
        2.0, min=0.1, max=20.0, unit="N·m", help="|torque| above this is an invalid sample"
    )
    # -- task model (oscillator + learned trajectory) -----------------------
    demo_path: str = param(
        "",
        help="joint-angle demonstration CSV (t_s, mcp_rad|deg, pip_rad|deg); "
        "empty = the shipped demonstration",
    )
    n_kernels: int = param(30, min=5, max=200, help="Gaussian phase kernels per joint")
    kernel_width: float = param(
        1.0, min=0.2, max=5.0, help="kernel width σ in units of the kernel spacing"
    )
    beta: float = param(2.0, min=0.0, max=50.0, unit="1/s", help="output attractor gain β")
    mu: float = param(2.0, min=0.01, max=50.0, unit="1/s", help="oscillator energy gain μ")
    kappa_x2: float = param(
        50.0,
        min=0.0,
        max=1e5,
        unit="1/(N·m)²",
        help="output feedback: the phase slows by 1/(1+κ‖y−y_d‖²)",
    )
    kappa_y: float = param(
        0.0,
        min=0.0,
        max=100.0,
        unit="1/s",
        help="output coupling of the source's eq. 2: y_d is pulled towards y at this rate "
        "(0: off, the tunnel does not follow the cursor)",
    )
    pipeline_periods: int = param(
        6, min=3, max=40, help="periods of the exoskeleton run that records the torque task"
    )
    pipeline_stiffness: float = param(
        4.0, min=0.5, max=4.8, unit="N·m/rad", help="impedance stiffness of the recording run"
    )
    pipeline_damping: float = param(
        0.04, min=0.0, max=0.1, unit="N·m·s/rad", help="impedance damping of the recording run"
    )
    # -- device impedance during the game ---------------------------------
    hold_stiffness: float = param(
        4.0, min=0.0, max=4.8, unit="N·m/rad", help="impedance stiffness about the rest posture"
    )
    hold_damping: float = param(0.04, min=0.0, max=0.1, unit="N·m·s/rad", help="impedance damping")
    sensor_noise: float = param(
        0.001, min=0.0, max=0.05, unit="N·m", help="simulated torque sensor noise (1 σ)"
    )
    # -- adaptation (law 1, docs/adaptation.md section 2) ------------------
    window_s: float = param(2.0, min=0.1, max=60.0, unit="s", help="error window")
    kappa_r: float = param(
        150.0, min=0.0, max=1e5, unit="1/(N·m)²", help="amplitude law r0 = exp(−κ_r ē)"
    )
    kappa_k: float = param(
        80.0, min=0.0, max=1e5, unit="1/(N·m)²", help="frequency law k = k0 exp(−κ_k ē)"
    )
    k0: float = param(3.6, min=0.3, max=12.0, unit="rad/s", help="maximum task frequency k0")
    g_guide: float = param(1.0, min=0.01, max=1.0, help="largest guidance gain k_ff")
    g_aug: float = param(0.5, min=0.01, max=1.0, help="largest error-augmentation gain |k_ff|")
    # e0, kappa_m, kappa_t are derived from a calibration cohort's unassisted errors, never
    # from a study's own subjects (docs/tunnels.md, "Deriving e0, κ_m and κ_t";
    # bench/tunnels_calibration.py --errors)
    e0: float = param(
        3.5e-4,
        min=0.0,
        max=1.0,
        unit="(N·m)²",
        help="mean squared error where k_ff = 0 (the calibration cohort's median window)",
    )
    kappa_m: float = param(
        640.0, min=1e-3, max=1e6, unit="1/(N·m)²", help="slope of the k_ff law (mtanh)"
    )
    kappa_t: float = param(
        3.3, min=0.0, max=1e4, unit="1/(N·m)²", help="visibility t = k_t (1 − exp(−κ_t Σe²))"
    )
    k_t: float = param(1.0, min=0.0, max=1.0, help="largest visibility")
    direction: str = param(
        "augment-when-struggling",
        choices=DIRECTIONS,
        help="k_ff law: guide at small error and augment at large (source), or the reverse",
    )
    eval_error_scale: float = param(
        0.008,
        min=1e-5,
        max=10.0,
        unit="(N·m)²",
        help="evaluation: χ1, χ2 = 1 stand for this mean squared error (χ·scale in eq. 2.2–2.4)",
    )
    eval_gain_scale: float = param(
        0.003,
        min=1e-6,
        max=1.0,
        unit="(N·m)²",
        help="evaluation: χ2 = 1 stands for this error above e0 (k_ff resistive, in [−g_aug, 0])",
    )
    eval_kappa_t: float = param(
        3.0, min=0.0, max=100.0, help="evaluation: visibility t = k_t (1 − exp(−κ χ3))"
    )
    # -- inputs ----------------------------------------------------------
    max_effort: float = param(
        0.3, min=0.01, max=2.0, unit="N·m", help="effort of a full gamepad stick deflection"
    )
    key_rate: float = param(
        0.4, min=0.01, max=5.0, unit="N·m/s", help="effort change per second of a held key"
    )

    def validate(self) -> None:
        """Cross-field checks; a set ``demo_path`` must load (else DemonstrationError)."""
        if self.width_min > self.width0:
            raise ValueError(
                f"width_min ({self.width_min:g} N·m) must not exceed width0 ({self.width0:g} N·m)"
            )
        if self.demo_path:
            from levels.tunnels.demonstration import load_demonstration

            load_demonstration(Path(self.demo_path))  # DemonstrationError names file and line
