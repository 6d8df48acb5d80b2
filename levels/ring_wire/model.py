"""Ring-wire model: the rules, the guidance and the metrics (no pygame).

One repetition (``phase``):

1. ``approach``: the right tool grasps the ring at the right end;
2. ``carry_right``: it carries the ring to the middle. Recording starts when
   the held ring passes the start marker (``recording`` → the orange cube);
3. ``handover``: the left tool grasps it too; when the right lets go the
   left carries it;
4. ``carry_left``: to the end marker, where the repetition ends;
5. ``return``: the left tool lets go; the ring is put back at the start (as
   an attendant would) and the next repetition begins; after repetition
   ``break_after`` a ``break`` of ``break_s`` comes first.

A ring that falls off the wire during a repetition voids it (it is redone).

The world is the level's: each tick it reads both tools' poses, velocities
and jaw closures from the device's sample (the 14-DOF layout of
:mod:`levels.ring_wire.device`, from the simulated tools or any real pair)
and moves the ring, the grasps and the hand-over itself
(:class:`~levels.ring_wire.ring.RingPhysics`, pybullet opened on the first
good sample). Nothing of the ring comes from the device. The ring stays
where it is while the level is not stepped (a pause, a stale device) or
the tool poses cannot be trusted.

Guidance: while a tool carries the ring the active constraint (eq. 2–3,
:mod:`levels.ring_wire.constraint`) pulls that tool towards the pose that
puts the ring on its ideal pose, scaled by the assistance channel's α.

Per repetition (from the start marker to the end marker): completion time
(s), translation error RMS and maximum (mm), rotation error RMS (degrees),
all measured on the ring while it is held, the number of ring–wire contact
onsets and the contact time. Performance (eq. 1.5, Table II corrected):
the mean of the three normalised measures, reported to the laws as the
repetition's ``trial_outcome``. A repetition that times out scores the worst
time (its ``completion_time_s`` is still the time it took).

Effort (``human_effort``, simulated device only): the hand model of
:mod:`levels.ring_wire.hand` turns each hand's intended pose into force and
torque on its tool. The
virtual player gives intended hand poses (14 values, NaN: not played);
otherwise the human inputs move the active hand (module ``INPUT_HELP``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from adaptation.engine import Performance
from adaptation.performance import SteadyHandBounds, repetition_performance
from adaptation.state import AdaptState
from devices.base import Command, Sample
from levels.base import Event, InputState, Level, StepResult
from levels.ring_wire.config import RingWireConfig
from levels.ring_wire.constraint import ActiveConstraint, desired_tool_pose
from levels.ring_wire.device import N_DOF, N_TOOL_DOF, START_POSITIONS
from levels.ring_wire.geometry import (
    IDENTITY,
    IdealPose,
    Quat,
    Vec3,
    Wire,
    default_wire,
    ideal_pose,
    quat_mul,
    quat_normalize,
    quat_to_rotvec_tuple,
    rotvec_to_quat,
)
from levels.ring_wire.hand import HandModel
from levels.ring_wire.ring import RingPhysics

NAN = float("nan")
START_MARKER_S = 0.02  # m of wire from the right end
END_MARKER_GAP_S = 0.02  # m of wire before the left end
RECORDING = ("carry_right", "handover", "carry_left")
HINTS = {
    "approach": "Right tool: grasp the ring at the right end",
    "carry_right": "Carry the ring to the middle without touching the wire",
    "handover": "Left tool: take the ring, then let go with the right",
    "carry_left": "Carry the ring to the left end",
    "return": "Let go of the ring: it goes back to the start",
    "break": "Break - relax your hands",
    "done": "Session complete",
}
WORKSPACE_M = 0.3  # tool space half width, m: a tool beyond it is a bad reading
ORBIT_RATE = 0.5  # rad/s of camera orbit for a held key
ORBIT_YAW = 0.45  # rad: the subject can orbit "slightly"
ORBIT_PITCH = 0.3
_ZERO_FORCE = np.zeros(N_DOF)
_ZERO_FORCE.flags.writeable = False
_ZERO_CMD = Command(force=_ZERO_FORCE)


class _Hand:
    """A hand's intended pose: position in hand space (m), orientation, grip in [0, 1]."""

    __slots__ = ("p", "q", "grip")

    def __init__(self, p: Vec3) -> None:
        self.p = p
        self.q: Quat = IDENTITY
        self.grip = 0.0


class _Repetition:
    """Accumulators of one repetition, from the start marker on."""

    def __init__(self, t0: float, alpha: float) -> None:
        self.t0 = t0
        self.alpha = alpha
        self.n = 0
        self.sum_t2 = 0.0  # mm²
        self.max_t = 0.0  # mm
        self.sum_r2 = 0.0  # deg²
        self.contacts = 0
        self.contact_s = 0.0
        self.in_contact = False


class RingWireLevel(Level):
    """The ring-wire game model (see the module docstring)."""

    name = "ring-wire"

    def __init__(
        self, config: RingWireConfig, protocol: str = "training", wire: Wire | None = None
    ) -> None:
        self.cfg = config
        self.protocol = protocol
        self.wire = wire or default_wire()
        self.s_start = START_MARKER_S
        self.s_end = self.wire.length - END_MARKER_GAP_S
        self.s_middle = self.wire.length / 2.0
        #: the ring, the wire and the jaws (pybullet, opened on the first good sample)
        self.ring = RingPhysics(self.wire)
        self.hand_model = HandModel(config.hand_k, config.hand_b, config.hand_kr, config.hand_br)
        self.bounds = SteadyHandBounds(
            translation_rmse=(config.trans_best_mm, config.trans_worst_mm),
            rotation_rmse=(config.rot_best_deg, config.rot_worst_deg),
            time=(config.time_best_s, config.time_worst_s),
        )
        from adaptation.aan import ConstraintGains

        self.gains = ConstraintGains(
            k_t=config.k_t,
            b_t=config.b_t,
            k_r=config.k_r,
            b_r=config.b_r,
            f_max=config.f_max,
            tau_max=config.tau_max,
        )
        self.reset(None)

    # -- set-up -------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)
        # a new session gets a new pybullet world (opened on its first good sample)
        self.ring.close()
        self.t = 0.0
        self.dt = 1.0 / 480.0
        self.phase = "approach"
        self.rep_index = 0  # repetitions completed
        self.break_left = 0.0
        self.hands = [
            _Hand(tuple(2.0 * v for v in START_POSITIONS[0])),  # type: ignore[arg-type]
            _Hand(tuple(2.0 * v for v in START_POSITIONS[1])),  # type: ignore[arg-type]
        ]
        self.active = 0  # the hand the human inputs move (0 right, 1 left)
        self.camera = (0.0, 0.0)  # view orbit (yaw, pitch) about the scene, rad
        self._prev_buttons: frozenset[str] = frozenset()
        self._prev_keys: frozenset[str] = frozenset()
        self._prev_pointer: tuple[float, float] | None = None
        self._player_seen: Any = None
        self._played = [False, False]
        # tool state as last sampled: p, q, v, w, g per tool
        self.tool_p: list[Vec3] = [START_POSITIONS[0], START_POSITIONS[1]]
        self.tool_q: list[Quat] = [IDENTITY, IDENTITY]
        self.tool_v: list[Vec3] = [(0.0, 0.0, 0.0)] * 2
        self.tool_w: list[Vec3] = [(0.0, 0.0, 0.0)] * 2
        self.tool_g = [0.0, 0.0]
        self.felt = [(0.0,) * 6, (0.0,) * 6]  # assistance wrench applied per tool
        self.ring_p: Vec3 = (0.0, 0.0, 0.0)
        self.ring_q: Quat = IDENTITY
        self.ring_rv: Vec3 = (0.0, 0.0, 0.0)  # ring_q as a rotation vector, rad
        self.distance = NAN
        self.contact = False
        self.held = [False, False]
        self.carrier = -1
        self.ring_resets = 0
        self._new_reset = False
        self.ideal: IdealPose | None = None
        self.desired: tuple[Vec3, Quat] | None = None
        self.trans_err_mm = NAN
        self.rot_err_deg = NAN
        self.alpha = 0.0
        self.constraint = ActiveConstraint(self.gains, self.cfg.filter_tau_s)
        self._constraint_tool = -1
        self._cmd = _ZERO_CMD
        self._rep: _Repetition | None = None
        self.results: list[dict[str, float]] = []
        self.voided = 0
        self.contacts_total = 0
        self._events: list[Event] = []
        self._started = False
        self._done = False
        self.invalid: str | None = None
        self._obs: dict[str, Any] = {"wire": self.wire}

    # -- inputs -------------------------------------------------------------------
    def observation(self) -> Mapping[str, Any]:
        o = self._obs
        o["t"] = self.t
        o["phase"] = self.phase
        o["carrier"] = self.carrier
        o["held"] = self.held
        o["tool_p"] = self.tool_p
        o["tool_q"] = self.tool_q
        o["tool_g"] = self.tool_g
        o["ring_p"] = self.ring_p
        o["ring_q"] = self.ring_q
        o["ideal_s"] = self.ideal.s if self.ideal is not None else NAN
        o["trans_err_mm"] = self.trans_err_mm
        o["rot_err_deg"] = self.rot_err_deg
        o["felt"] = self.felt
        o["alpha"] = self.alpha
        o["s_start"] = self.s_start
        o["s_middle"] = self.s_middle
        o["s_end"] = self.s_end
        o["repetition"] = self.rep_index
        o["ring_radius"] = self.ring.world.ring_radius
        return o

    def _move_active_hand(self, inputs: InputState) -> None:
        """Gamepad, mouse and keys move the active hand (velocity control)."""
        cfg, dt = self.cfg, self.dt
        buttons, keys = inputs.buttons, inputs.keys
        switch = ("y" in buttons and "y" not in self._prev_buttons) or (
            "tab" in keys and "tab" not in self._prev_keys
        )
        self._prev_buttons, self._prev_keys = buttons, keys
        if switch:
            self.active = 1 - self.active
        hand = self.hands[self.active]
        vx = inputs.axis("lx") + inputs.key_axis("d", "a") + inputs.key_axis("right", "left")
        vy = inputs.axis("ly") + inputs.key_axis("w", "s") + inputs.key_axis("up", "down")
        vz = inputs.axis("rt") - inputs.axis("lt") + inputs.key_axis("q", "e")
        vz += inputs.axis("wheel")  # the mouse wheel, where the input hub provides it
        step = cfg.move_speed * dt
        px, py, pz = hand.p
        px += max(-1.0, min(1.0, vx)) * step
        py += max(-1.0, min(1.0, vy)) * step
        pz += max(-1.0, min(1.0, vz)) * step
        ptr = inputs.pointer
        if ptr is not None and self._prev_pointer is not None:
            # relative mouse: the pointer's motion moves the hand in the view plane
            px += (ptr[0] - self._prev_pointer[0]) * cfg.mouse_gain
            py -= (ptr[1] - self._prev_pointer[1]) * cfg.mouse_gain
        self._prev_pointer = ptr
        lim = 0.5  # hand workspace half width, m
        hand.p = (max(-lim, min(lim, px)), max(-lim, min(lim, py)), max(-lim, min(lim, pz)))
        # wrist: right stick (yaw about y, pitch about x), keys j/l, i/k, u/o (roll about z)
        wy = inputs.axis("rx") + inputs.key_axis("l", "j")
        wx = -inputs.axis("ry") + inputs.key_axis("k", "i")
        wz = inputs.key_axis("o", "u")
        if wx or wy or wz:
            turn = cfg.turn_speed * dt
            rv = (
                max(-1.0, min(1.0, wx)) * turn,
                max(-1.0, min(1.0, wy)) * turn,
                max(-1.0, min(1.0, wz)) * turn,
            )
            hand.q = quat_normalize(quat_mul(rotvec_to_quat(rv), hand.q))
        close = "rb" in buttons or "space" in keys or "mouse3" in buttons
        hand.grip = 1.0 if close else 0.0
        # orbit the camera a little: Z/C and R/F, or the d-pad
        oy = (
            inputs.key_axis("c", "z")
            + float("dpad_right" in buttons)
            - float("dpad_left" in buttons)
        )
        op = inputs.key_axis("r", "f") + float("dpad_up" in buttons) - float("dpad_down" in buttons)
        if oy or op:
            yaw, pitch = self.camera
            rate = ORBIT_RATE * dt
            self.camera = (
                max(-ORBIT_YAW, min(ORBIT_YAW, yaw + max(-1.0, min(1.0, oy)) * rate)),
                max(-ORBIT_PITCH, min(ORBIT_PITCH, pitch + max(-1.0, min(1.0, op)) * rate)),
            )

    def _track_hands(self, inputs: InputState, played: list[bool]) -> None:
        """Tracked hands (a camera's markers, ``InputState.hands``) place the hands directly:
        marker 0 the right tool (k = 0), marker 1 the left (k = 1); position (m, tool
        space), orientation (rotation vector, the marker's turn times the camera's
        ``rot_gain``) and grip (0..1). A hand out of sight keeps its last pose; one the
        virtual player plays is left to it."""
        for k, name in ((0, "right"), (1, "left")):
            h = inputs.hand(name)
            if h is None or played[k]:
                continue
            hand = self.hands[k]
            hand.p = h.position
            hand.q = rotvec_to_quat(h.rotvec)
            hand.grip = min(max(float(h.grip), 0.0), 1.0)

    def human_effort(self, inputs: InputState, player: np.ndarray | None) -> np.ndarray:
        """Force and torque of both hands on their tools (N, N·m) plus grip (0..1).

        The virtual player's intended hand poses win for the tools it plays
        (finite entries); the human inputs move the active hand.
        """
        played = [False, False]
        if player is not None and player is self._player_seen:
            played = self._played  # the same intended poses as last tick: already applied
        elif player is not None:
            self._player_seen = player
            arr = np.asarray(player, dtype=float)
            vals = arr.tolist()
            for k in range(2):
                o = k * N_TOOL_DOF
                chunk = vals[o : o + N_TOOL_DOF]
                if all(v == v for v in chunk):  # no NaN: the player plays this hand
                    played[k] = True
                    hand = self.hands[k]
                    hand.p = (chunk[0], chunk[1], chunk[2])
                    hand.q = rotvec_to_quat(chunk[3:6])
                    hand.grip = min(max(chunk[6], 0.0), 1.0)
            self._played = played
        if inputs.hands:
            self._track_hands(inputs, played)
        elif not played[self.active]:
            self._move_active_hand(inputs)
        out: list[float] = []
        hm = self.hand_model
        for k in range(2):
            hand = self.hands[k]
            out.extend(
                hm.effort(
                    hand.p, hand.q, self.tool_p[k], self.tool_q[k], self.tool_v[k], self.tool_w[k]
                )
            )
            out.append(hand.grip)
        return np.array(out)

    # -- the step -----------------------------------------------------------------
    def _read(self, sample: Sample) -> None:
        """Both tools' pose, velocity, closure and the applied wrench from ``sample``."""
        pos = sample.position.tolist()
        vel = sample.velocity.tolist()
        frc = sample.force.tolist()
        for k in range(2):
            o = k * N_TOOL_DOF
            self.tool_p[k] = (pos[o], pos[o + 1], pos[o + 2])
            self.tool_q[k] = rotvec_to_quat(pos[o + 3 : o + 6])
            self.tool_g[k] = pos[o + 6]
            self.tool_v[k] = (vel[o], vel[o + 1], vel[o + 2])
            self.tool_w[k] = (vel[o + 3], vel[o + 4], vel[o + 5])
            self.felt[k] = tuple(frc[o : o + 6])

    def _move_ring(self, dt: float) -> None:
        """One tick of the ring's physics on the tools just read (:mod:`levels.ring_wire.ring`)."""
        ring = self.ring
        if not ring.is_open:
            ring.start(self.tool_p, self.tool_q)
        ring.update(self.tool_p, self.tool_q, self.tool_v, self.tool_w, self.tool_g, dt)
        self.ring_p = ring.ring_p
        # the orientation as the recording holds it (a rotation vector) and back: the
        # same quaternion, in the hemisphere w >= 0, for the rules, the view and a replay
        self.ring_rv = rv = quat_to_rotvec_tuple(ring.ring_q)
        self.ring_q = rotvec_to_quat(rv)
        self.distance = ring.distance
        self.contact = ring.distance <= 0.0
        self.held = [ring.holding[0], ring.holding[1]]
        self.carrier = ring.carrier
        self._new_reset = ring.ring_resets != self.ring_resets
        self.ring_resets = ring.ring_resets

    def close(self) -> None:
        """Free the pybullet world (a later step opens a new one)."""
        self.ring.close()

    def step(
        self, sample: Sample | None, inputs: InputState, adapt: AdaptState, dt: float
    ) -> StepResult:
        self.t += dt
        self.dt = dt
        events = self._events
        self._events = []
        if not self._started:
            self._started = True
            events.append(Event("trial_start", {"repetition": 1, "group": self.cfg.group}))
        a = adapt.assistance
        self.alpha = min(max(float(a[0]), 0.0), 1.0) if a else 0.0
        if sample is None or not sample.valid or self._done:
            self._cmd = _ZERO_CMD
            return StepResult(Performance(valid=False), tuple(events), done=self._done)
        self._read(sample)
        bad = self._invalid_tools()
        if bad is None:
            self._move_ring(dt)
            if not all(math.isfinite(v) for v in (*self.ring_p, *self.ring_q)):
                bad = "ring pose is not a number"
        if bad != self.invalid:
            self.invalid = bad
            events.append(Event("invalid_pose" if bad else "valid_pose", {"reason": bad or ""}))
        if bad:
            # no wrench on a pose we cannot trust; the rules wait for a good one
            self._cmd = _ZERO_CMD
            return StepResult(Performance(valid=False), tuple(events))
        outcome = None
        if self.carrier >= 0:
            self._guide(dt)
        else:
            self.ideal = None
            self.desired = None
            self.trans_err_mm = self.rot_err_deg = NAN
            if self.constraint.engaged:
                self.constraint.release()
            self._constraint_tool = -1
            self._cmd = _ZERO_CMD
        outcome = self._rules(dt, events)
        perf = Performance(
            error=(self.trans_err_mm, self.rot_err_deg),
            trial_outcome=outcome,
            valid=True,
        )
        f, tau = self.constraint.force, self.constraint.torque
        carried = self.carrier >= 0
        rp, rv = self.ring_p, self.ring_rv
        outputs = {
            # errors exist only while a tool carries the ring: 0 otherwise, see "carried"
            "carried": 1.0 if carried else 0.0,
            "translation_error_mm": self.trans_err_mm if carried else 0.0,
            "rotation_error_deg": self.rot_err_deg if carried else 0.0,
            "ring_wire_distance_mm": self.distance * 1000.0,
            "alpha": self.alpha,
            "assist_force_n": math.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]),
            "assist_torque_nm": math.sqrt(tau[0] * tau[0] + tau[1] * tau[1] + tau[2] * tau[2]),
            # the ring as the level moved it (tool space: m, rotation vector in rad)
            "ring_x": rp[0],
            "ring_y": rp[1],
            "ring_z": rp[2],
            "ring_rx": rv[0],
            "ring_ry": rv[1],
            "ring_rz": rv[2],
            "contact": 1.0 if self.contact else 0.0,
            "held_right": 1.0 if self.held[0] else 0.0,
            "held_left": 1.0 if self.held[1] else 0.0,
            "carrier": float(self.carrier + 1),
            "ring_resets": float(self.ring_resets),
        }
        return StepResult(perf, tuple(events), outputs, done=self._done)

    def _invalid_tools(self) -> str | None:
        """Why this tick's tool readings cannot be used (non-finite, out of the workspace),
        or None. The ring does not move on such a reading."""
        for k, name in ((0, "right"), (1, "left")):
            p = self.tool_p[k]
            state = (*p, *self.tool_q[k], *self.tool_v[k], *self.tool_w[k], self.tool_g[k])
            if not all(math.isfinite(v) for v in state):
                return f"{name} tool pose is not a number"
            if max(abs(p[0]), abs(p[1]), abs(p[2])) > WORKSPACE_M:
                return f"{name} tool is out of the workspace: bring it back"
        return None

    def _guide(self, dt: float) -> None:
        """Ideal pose, errors and the active constraint on the carrying tool."""
        k = self.carrier
        hint = self.ideal.s if self.ideal is not None else None
        ideal = ideal_pose(self.wire, self.ring_p, self.ring_q, s_hint=hint)
        self.ideal = ideal
        self.trans_err_mm = ideal.translation_error * 1000.0
        self.rot_err_deg = math.degrees(ideal.rotation_error)
        if self.alpha <= 0.0:
            # no assistance (null group, a baseline repetition, the latch): no wrench, and
            # a later α > 0 starts the grasp filter afresh from the pose it finds then
            self.desired = None
            if self.constraint.engaged:
                self.constraint.release()
            self._constraint_tool = -1
            self._cmd = _ZERO_CMD
            return
        p_tool, q_tool = self.tool_p[k], self.tool_q[k]
        p_d, q_d = desired_tool_pose(p_tool, q_tool, self.ring_p, ideal.position, ideal.correction)
        self.desired = (p_d, q_d)
        c = self.constraint
        if self._constraint_tool != k:
            c.grasp(p_tool, q_tool)  # a new grasp or a hand-over: the filter starts here
            self._constraint_tool = k
        f, tau = c.update(p_tool, q_tool, self.tool_v[k], self.tool_w[k], p_d, q_d, self.alpha, dt)
        force = [0.0] * N_DOF
        o = k * N_TOOL_DOF
        force[o : o + 3] = f
        force[o + 3 : o + 6] = tau
        arr = np.array(force)
        arr.flags.writeable = False
        self._cmd = Command(force=arr)

    def _rules(self, dt: float, events: list[Event]) -> float | None:
        """The phase machine (module docstring); a finished repetition's performance or None."""
        phase = self.phase
        s = self.ideal.s if self.ideal is not None else NAN
        if self._new_reset and phase in RECORDING:
            self.voided += 1
            events.append(Event("repetition_void", {"repetition": self.rep_index + 1}))
            self._rep = None
            self.phase = "approach"
            return None
        if phase == "approach":
            if self.carrier == 0 and s >= self.s_start:
                self.phase = "carry_right"
                self._rep = _Repetition(self.t, self.alpha)
                events.append(Event("recording_start", {"repetition": self.rep_index + 1}))
        elif phase == "carry_right":
            if self.held[1]:
                self.phase = "handover"
                events.append(Event("handover_start", {"s_mm": s * 1000.0}))
        elif phase == "handover":
            if self.carrier == 1 and not self.held[0]:
                self.phase = "carry_left"
            elif not self.held[1] and self.carrier == 0:
                self.phase = "carry_right"  # the left let go again
        elif phase == "carry_left":
            if self.held[0] and self.carrier == 1:
                self.phase = "handover"  # the right took it back
        elif phase == "return":
            if self._new_reset:
                self._next_repetition(events)
        elif phase == "break":
            self.break_left -= dt
            if self.break_left <= 1e-9:  # a sum of ticks: allow its rounding
                self.break_left = 0.0
                self.phase = "approach"
                events.append(Event("break_end", {}))
        rep = self._rep
        if rep is not None and self.phase in RECORDING:
            if self.carrier >= 0:
                te, re = self.trans_err_mm, self.rot_err_deg
                rep.n += 1
                rep.sum_t2 += te * te
                rep.sum_r2 += re * re
                if te > rep.max_t:
                    rep.max_t = te
                if self.contact:
                    if not rep.in_contact:  # an onset: one contact however long it lasts
                        rep.contacts += 1
                        self.contacts_total += 1
                        events.append(Event("collision", {"distance_mm": self.distance * 1000.0}))
                    rep.contact_s += dt
                rep.in_contact = self.contact
            elapsed = self.t - rep.t0
            at_end = self.phase == "carry_left" and s >= self.s_end
            if at_end or elapsed >= self.cfg.repetition_timeout_s:
                return self._finish_repetition(events, timed_out=not at_end)
        return None

    def _finish_repetition(self, events: list[Event], timed_out: bool) -> float:
        rep = self._rep
        assert rep is not None
        n = max(rep.n, 1)
        t_rms = math.sqrt(rep.sum_t2 / n)
        r_rms = math.sqrt(rep.sum_r2 / n)
        time_s = self.t - rep.t0
        # an unfinished repetition scores the worst time however early it was cut
        scored_s = max(time_s, self.cfg.time_worst_s) if timed_out else time_s
        perf = repetition_performance(t_rms, r_rms, scored_s, self.bounds)
        result = {
            "completion_time_s": time_s,
            "translation_rmse_mm": t_rms,
            "translation_max_mm": rep.max_t,
            "rotation_rmse_deg": r_rms,
            "performance": perf,
            "assistance": rep.alpha,
            "contacts": rep.contacts,
            "contact_time_s": rep.contact_s,
            "timed_out": timed_out,
        }
        self.results.append(result)
        self.rep_index += 1
        self._rep = None
        events.append(Event("trial_end", {"repetition": self.rep_index, **result}))
        if self.rep_index >= self.cfg.repetitions:
            self.phase = "done"
            self._done = True
            events.append(Event("protocol_end", {"repetitions": self.rep_index}))
        else:
            self.phase = "return"
        return perf

    def _next_repetition(self, events: list[Event]) -> None:
        if self.cfg.break_after and self.rep_index == self.cfg.break_after and self.cfg.break_s > 0:
            self.phase = "break"
            self.break_left = self.cfg.break_s
            events.append(Event("break_start", {"seconds": self.cfg.break_s}))
        else:
            self.phase = "approach"
        events.append(Event("trial_start", {"repetition": self.rep_index + 1}))

    def device_command(self) -> Command:
        return self._cmd

    # -- outputs --------------------------------------------------------------------
    @property
    def recording(self) -> bool:
        return self._rep is not None and self.phase in RECORDING

    @property
    def score(self) -> float:
        """Mean performance of the repetitions done, × 100 (0 before the first)."""
        if not self.results:
            return 0.0
        return round(100.0 * sum(r["performance"] for r in self.results) / len(self.results), 1)

    def session_index(self) -> int:
        """The subject's session number, 1 for the first (from its stored law state)."""
        return int(self.cfg.session_index)

    def snapshot(self) -> dict[str, Any]:
        rep = self._rep
        ideal = self.ideal
        return {
            "phase": self.phase,
            "hint": HINTS[self.phase],
            "repetition": min(self.rep_index + 1, self.cfg.repetitions),
            "repetitions": self.cfg.repetitions,
            "recording": self.recording,
            "rep_time_s": (self.t - rep.t0) if rep is not None else 0.0,
            "break_left_s": self.break_left,
            "active_hand": "right" if self.active == 0 else "left",
            "camera": list(self.camera),
            "tools": [
                {
                    "p": list(self.tool_p[k]),
                    "q": list(self.tool_q[k]),
                    "g": self.tool_g[k],
                    "holding": self.held[k],
                }
                for k in range(2)
            ],
            "ring": {
                "p": list(self.ring_p),
                "q": list(self.ring_q),
                "distance_mm": self.distance * 1000.0,
                "contact": self.contact,
            },
            "ideal": list(ideal.position) if ideal is not None else None,
            "translation_error_mm": self.trans_err_mm,
            "rotation_error_deg": self.rot_err_deg,
            "alpha": self.alpha,
            "last_performances": [r["performance"] for r in self.results[-4:]],
            "performances": [r["performance"] for r in self.results],
            "alphas": [r["assistance"] for r in self.results],
            "contacts": self.contacts_total,
            "group": self.cfg.group,
            "message": self.invalid,
        }

    def metrics(self) -> dict[str, Any]:
        res = self.results

        def col(key: str) -> list[Any]:
            return [r[key] for r in res]

        perf = col("performance")
        return {
            "repetitions": len(res),
            "completion_time_s": col("completion_time_s"),
            "translation_rmse_mm": col("translation_rmse_mm"),
            "translation_max_mm": col("translation_max_mm"),
            "rotation_rmse_deg": col("rotation_rmse_deg"),
            "performance": perf,
            "assistance": col("assistance"),
            "contacts": col("contacts"),
            "contact_time_s": col("contact_time_s"),
            "timed_out": col("timed_out"),
            "mean_performance": (sum(perf) / len(perf)) if perf else None,
            "session_index": self.session_index(),
            "group": self.cfg.group,
            "protocol": self.protocol,
            "voided_repetitions": self.voided,
            "ring_resets": self.ring_resets,
        }
