"""The camera input of a session: frames to hands, tracking loss to the game's pause.

``--input camera:source=0|FILE,intrinsics=FILE.json,...`` (docs/camera.md)
makes a :class:`CameraLink` around a :class:`devices.camera.CameraInput`.
Each tick of the session, before the level sees the inputs:

1. ``camera.poll(t)``: with ``paced=session`` (a video file in a headless
   run) the frames up to session time ``t`` are decoded now, on the session's
   thread, so the same file gives the same session; with ``paced=thread``
   (a webcam, or windowed play) the capture thread has done it already and
   this is a no-op: the game thread never waits on the camera;
2. ``camera.status(t)``: a capture error stops the session with its message
   (:attr:`Session.stopped`, event ``camera_error``); the end of a video file
   ends it (event ``camera_end``);
3. ``inputs = camera.merge(inputs, t)``: the hands (``InputState.hands``) are
   added to the keyboard and gamepad state;
4. ``gate.update(lost_s, dt)`` (:class:`devices.camera.TrackingGate`): a hand
   the game needs that has been out of sight for 0.5 s pauses the game with a
   plain message (events ``tracking_lost`` and ``pause``); once every hand is
   back, a 3 s countdown (event ``tracking_back``), then play resumes (event
   ``resume``). While it is lost a hand holds its last pose.

Only the games whose levels read ``InputState.hands`` take the camera
(:data:`CAMERA_GAMES`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from game.runtime.options import SessionError

if TYPE_CHECKING:
    from devices.camera import CameraInput, GateState, TrackingGate
    from levels.base import InputState, StepResult


class Ticked(Protocol):
    """What the link needs of :class:`game.runtime.session.Session` (which imports this
    module, so it is not imported back)."""

    done: bool
    ticks: int
    dt: float
    t: float
    input_pause: str | None

    def stop(self, message: str | None, kind: str) -> None: ...

    def _event(self, kind: str, data: Mapping[str, Any] | None = None) -> None: ...

    def _ticks(self, count: int, inputs: InputState) -> StepResult | None: ...


#: the games whose levels read ``InputState.hands``, and the hands each needs in sight
CAMERA_GAMES: dict[str, tuple[str, ...]] = {
    "ring-wire": ("right", "left"),
    "mirror-square": ("right", "left"),
}
#: camera options a game sets unless they are given: ring-wire's wire turns the wrist
#: 90-177 degrees while a flat marker is seen only up to about 60 degrees from facing the
#: camera, so its tool turns twice the marker
CAMERA_DEFAULTS: dict[str, dict[str, Any]] = {"ring-wire": {"rot_gain": 2.0}}


class InputStopped(OSError):
    """A human input failed while the session ran (the camera stopped sending frames);
    the session was finished as ``aborted`` and the message says why."""


class CameraLink:
    """A session's camera: it adds the hands to the inputs and pauses on tracking loss.

    Args:
        camera: the camera input, opened (:meth:`CameraInput.open`).
        needed: the hands the game needs in sight (:data:`CAMERA_GAMES`).
        describe: what the session's config records of the camera options
            (no file names or paths).
    """

    def __init__(
        self, camera: CameraInput, needed: tuple[str, ...], describe: dict[str, Any] | None = None
    ) -> None:
        from devices.camera import TrackingGate

        self.camera = camera
        self.gate: TrackingGate = TrackingGate(needed=needed, labels=camera.labels())
        self.describe = dict(describe or {})
        #: the capture runs on its own clock (a webcam): a headless run must follow the wall
        #: clock, as for real hardware
        self.realtime = camera.options.paced == "thread"
        self.inside = False  # Session._ticks is running one tick on our behalf

    def close(self) -> None:
        self.camera.close()

    def ticks(self, session: Ticked, count: int, inputs: InputState) -> StepResult | None:
        """Run up to ``count`` ticks of ``session``, one at a time, with the camera's hands."""
        cam = self.camera
        gate = self.gate
        dt = session.dt
        result: StepResult | None = None
        for _ in range(count):
            if session.done:
                break
            t = (session.ticks + 1) * dt  # the time of the tick about to run
            session.t = t  # the events below are this tick's (the tick sets the same time)
            cam.poll(t)
            status = cam.status(t)
            if status.error:
                session.stop(f"camera: {status.error}", "camera_error")
                break
            if status.ended:
                session.stop(None, "camera_end")
                break
            merged = cam.merge(inputs, t)
            before = gate.state
            self._follow(session, before, gate.update(status.lost_s, dt))
            self.inside = True
            try:
                result = session._ticks(1, merged)
            finally:
                self.inside = False
        return result

    def _follow(self, session: Ticked, before: GateState, now: GateState) -> None:
        """The session's pause, message and events after the gate moved from ``before``."""
        if now.state == "paused" and (before.state != "paused" or now.lost != before.lost):
            session._event("tracking_lost", {"hands": list(now.lost), "message": now.message})
            if before.state == "playing":
                session._event("pause", {"reason": now.message})
        elif now.state == "countdown" and before.state == "paused":
            session._event("tracking_back", {"countdown_s": now.countdown_s})
        elif now.state == "playing" and before.state != "playing":
            session._event("resume", {"reason": "tracking"})
        session.input_pause = now.message if now.paused else None


def camera_link(
    game: str, text: str, *, headless: bool, size: tuple[int, int] | None = None
) -> CameraLink:
    """Open the camera of ``--input camera:TEXT`` for ``game``.

    ``paced=session`` is the default for a video file in a headless run (the
    session's clock decodes it); otherwise the capture thread runs. Raises
    :class:`SessionError` (one line) for a game that does not read hands, bad
    options, a missing intrinsics or video file, or a webcam that will not open.
    """
    import dataclasses

    from devices.camera import CameraError, CameraInput, CameraOptions
    from devices.camera.capture import parse_source

    needed = CAMERA_GAMES.get(game)
    if needed is None:
        games = ", ".join(CAMERA_GAMES)
        raise SessionError(f"--input camera: {game} does not read tracked hands; it plays {games}")
    try:
        options = CameraOptions.parse(text)
        is_file = isinstance(parse_source(options.source), Path)
        given = {p.partition("=")[0].strip() for p in text.split(",")}
        if headless and is_file and "paced" not in given:
            options = dataclasses.replace(options, paced="session")
        defaults = {k: v for k, v in CAMERA_DEFAULTS.get(game, {}).items() if k not in given}
        if defaults:
            options = dataclasses.replace(options, **defaults)
        camera = CameraInput(options).open()
    except CameraError as exc:
        raise SessionError(f"--input camera: {exc}") from None
    return CameraLink(camera, needed, describe_options(options, is_file))


def describe_options(options: Any, is_file: bool) -> dict[str, Any]:
    """The camera options a session's config keeps: the files as ``{ext, sha256}``
    (a file's name can carry a person's name), a webcam by its index."""
    import dataclasses

    from game.store.privacy import file_reference

    out: dict[str, Any] = {}
    for f in dataclasses.fields(options):
        value = getattr(options, f.name)
        if f.name == "source":
            out[f.name] = file_reference(value) if is_file else value
        elif f.name == "intrinsics":
            out[f.name] = file_reference(value) if value else None
        elif isinstance(value, float) and not math.isfinite(value):
            out[f.name] = None
        else:
            out[f.name] = list(value) if isinstance(value, tuple) else value
    return out


__all__ = ["CAMERA_GAMES", "CameraLink", "InputStopped", "camera_link", "describe_options"]
