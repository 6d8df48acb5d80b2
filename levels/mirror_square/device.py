"""Simulated bilateral device: two uncoupled planar handles.

Each handle is a point mass ``M`` moving in the horizontal plane under the
hand force ``F_h`` and a viscous damping ``K`` per axis::

    M q̈ + K q̇ = F_h                                   (handle model)

DOF layout (4 DOFs): ``[H_x, H_y, I_x, I_y]``: handle H (healthy, master)
then handle I (impaired, slave), each in its own frame with the origin at
the centre of its square. ``Sample`` units are SI (m, m/s, N); damping is
commanded per DOF in N·s/mm (the source robot's unit, 1 N·s/mm = 1000 N·s/m)
within ``profile.damping_range`` (0.001..0.015 N·s/mm by default).

The velocity update over one step is the exact solution of the linear ODE
for a force held constant over the step,
``v' = v e^{-K dt/M} + (F/K)(1 - e^{-K dt/M})``, so the terminal velocity is
exactly ``F/K`` and the integration is stable for any ``K dt / M``; then the
position moves by ``v' dt`` and stops at the edge of each handle's square
workspace (± ``workspace_m``, the robot's end stops): there the position is
the edge and the velocity along that axis 0. The step runs compiled
(:func:`levels.mirror_square.kernels.handles_advance`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from devices.base import TRANSLATIONAL, Command, DeviceProfile, DeviceStatus, Sample
from levels.mirror_square import kernels as K

N_DOF = 4
DOF_NAMES = ("H_x", "H_y", "I_x", "I_y")
MM = 1000.0  # N·s/mm -> N·s/m


def default_profile() -> DeviceProfile:
    """Limits of the simulated bilateral robot (damping in N·s/mm)."""
    return DeviceProfile(
        n_dof=N_DOF,
        max_force=10.0,
        max_force_rate=500.0,
        damping_range=(0.001, 0.015),
        damping_unit="N·s/mm",
        safe_damping=0.015,  # the most resistive damping: a lost link slows both hands
        position_range=(-0.25, 0.25),
        max_stiffness=0.0,
        stale_after_s=0.2,
        resume_ramp_s=1.0,
        dof_kinds=(TRANSLATIONAL,) * N_DOF,  # handle forces in N along x and y
    )


class MirrorHandlesDevice:
    """Two handles driven by hand forces (a :class:`SimulatedDevice`).

    Args:
        mass_kg: moving mass ``M`` of each handle, kg (> 0).
        damping: initial damping per DOF, N·s/mm (4 values, or 1 for all).
        start: initial positions ``[H_x, H_y, I_x, I_y]``, m.
        workspace_m: half width of each handle's square workspace, m.
        profile: device limits; damping commands are clipped to its range.
    """

    name = "mirror-sim"

    def __init__(
        self,
        mass_kg: float = 0.5,
        damping: Sequence[float] | float = 0.006,
        start: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
        workspace_m: float = 0.2,
        profile: DeviceProfile | None = None,
    ) -> None:
        if not mass_kg > 0:
            raise ValueError(f"mass_kg must be > 0, got {mass_kg}")
        self.profile = profile or default_profile()
        self.mass = float(mass_kg)
        d = [float(damping)] * N_DOF if isinstance(damping, (int, float)) else list(damping)
        if len(d) != N_DOF:
            raise ValueError(f"damping needs {N_DOF} values, got {len(d)}")
        lo, hi = self.profile.damping_range
        self._k = [min(max(v, lo), hi) for v in d]  # N·s/mm per DOF
        self._start = [float(v) for v in start]
        if len(self._start) != N_DOF:
            raise ValueError(f"start needs {N_DOF} values, got {len(self._start)}")
        self.workspace = float(workspace_m)
        self._force = np.zeros(N_DOF)  # hand force per DOF, N
        self._t = 0.0
        self._open = False
        self._status = DeviceStatus.CLOSED
        self._decay = np.ones(N_DOF)
        self._gain = np.zeros(N_DOF)
        self._coef_dt = -1.0
        self._state = np.zeros(K.HANDLE_STATE)  # positions then velocities per DOF
        self._latest: Sample | None = None  # the reading, built on the first read after a change
        self._last_cmd: Command | None = None
        self._last_damping: list[float] | None = None  # set_damping's last request

    # -- Device protocol -------------------------------------------------
    def open(self) -> None:
        st = self._state
        st[:] = 0.0
        st[K.S_PX : K.S_PX + N_DOF] = self._start
        self._t = 0.0
        self._latest = None
        self._open = True
        self._status = DeviceStatus.OK

    def close(self) -> None:
        self._open = False
        self._latest = None
        self._status = DeviceStatus.CLOSED

    @property
    def status(self) -> DeviceStatus:
        return self._status

    def read(self) -> Sample | None:
        if not self._open:
            return None
        latest = self._latest
        if latest is None:
            # one array for all channels, read-only views per field: cheaper than Sample.make
            arr = np.empty(3 * N_DOF)
            valid = bool(K.handles_reading(self._state, self._force, arr))  # numpy's without JIT
            arr.setflags(write=False)
            latest = self._latest = Sample(self._t, arr[0:4], arr[4:8], arr[8:12], None, {}, valid)
        return latest

    def command(self, cmd: Command) -> None:
        """Apply the requested damping per DOF; a command without damping means safe damping."""
        if cmd is self._last_cmd:
            return  # the same (immutable) command as last tick
        self._last_cmd = cmd
        damping = cmd.damping
        if damping is None:
            safe = self.profile.safe_damping
            if safe is not None:
                self.set_damping([safe] * N_DOF)
            return
        self.set_damping(damping.tolist() if type(damping) is np.ndarray else damping)

    # -- SimulatedDevice -------------------------------------------------
    def drive(self, effort: np.ndarray | Sequence[float]) -> None:
        """Hand force per DOF, N; non-finite entries count as no force."""
        if type(effort) is np.ndarray and effort.dtype == np.float64 and effort.shape == (N_DOF,):
            if math.isfinite(sum(effort.tolist())):  # the usual case: all finite, copy as is
                self._force[:] = effort
                self._latest = None
                return
            vals = effort.tolist()
        else:
            vals = effort
        isfinite = math.isfinite
        f = [0.0] * N_DOF
        for i in range(N_DOF):
            v = float(vals[i])
            f[i] = v if isfinite(v) else 0.0
        self._force[:] = f
        self._latest = None

    def advance(self, dt: float) -> None:
        if not self._open:
            raise RuntimeError("open() the device before advancing it")
        if dt <= 0:
            return
        if dt != self._coef_dt:
            self._coef_dt = dt
            self._refresh_coefficients()
        K.handles_advance(self._decay, self._gain, self._force, self._state, self.workspace, dt)
        self._t += dt
        self._latest = None

    # -- helpers -----------------------------------------------------------
    @property
    def damping(self) -> tuple[float, ...]:
        """Current damping per DOF, N·s/mm."""
        return tuple(self._k)

    @property
    def time(self) -> float:
        return self._t

    def set_damping(self, values: Sequence[float]) -> None:
        """Set damping per DOF (N·s/mm), clipped to the profile range; effective next step.

        Non-finite values leave that DOF's damping as it was.
        """
        request = [float(values[i]) for i in range(N_DOF)]
        if request == self._last_damping:
            return  # the same request as last time: only this method changes the damping
        self._last_damping = request
        lo, hi = self.profile.damping_range
        changed = False
        for i, v in enumerate(request):
            if not math.isfinite(v):
                continue
            v = min(max(v, lo), hi)
            if v != self._k[i]:
                self._k[i] = v
                changed = True
        if changed and self._coef_dt > 0:
            self._refresh_coefficients()

    def _refresh_coefficients(self) -> None:
        dt, m = self._coef_dt, self.mass
        decay, gain = [0.0] * N_DOF, [0.0] * N_DOF
        for i in range(N_DOF):
            k = self._k[i] * MM  # N·s/m
            e = math.exp(-k * dt / m)
            decay[i] = e
            gain[i] = (1.0 - e) / k  # times F: velocity reached over the step
        self._decay[:] = decay
        self._gain[:] = gain
