"""Frame sources: a webcam by index or a video file, as grey images with a time stamp.

``parse_source("0")`` is webcam 0; anything else is a file path. A
:class:`FrameSource` opens in :meth:`~FrameSource.open` (never in its
constructor) and says in one line what is wrong: a missing file, a file
opencv cannot decode, a webcam that will not open.

Time stamps: a file's frame ``i`` is at ``i / fps`` s (its own clock, so a
headless run is deterministic); a webcam's frame at ``time.monotonic()``
when it was grabbed.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from devices.camera.intrinsics import CameraError

DEFAULT_FPS = 30.0


def parse_source(source: str | int | Path) -> int | Path:
    """A webcam index (a whole number, 0-99) or a file path."""
    if isinstance(source, int):
        index = source
    elif isinstance(source, Path):
        return source
    else:
        text = str(source).strip()
        if not text:
            raise CameraError("camera source is empty: give a webcam index (0) or a video file")
        if not text.isdigit():
            return Path(text)
        index = int(text)
    if not 0 <= index <= 99:
        raise CameraError(f"webcam index must be in [0, 99], got {index}")
    return index


@contextmanager
def quiet_opencv() -> Iterator[None]:
    """OpenCV's own warnings off (its video backends print one per probe they try), so a
    bad source gives our one line and nothing else."""
    import cv2

    log = getattr(getattr(cv2, "utils", None), "logging", None)
    if log is None:
        yield
        return
    old = log.getLogLevel()
    log.setLogLevel(log.LOG_LEVEL_ERROR)
    try:
        yield
    finally:
        log.setLogLevel(old)


@dataclass(frozen=True)
class Frame:
    """One captured frame: its index (from 0), time (s) and the grey image (uint8 H×W)."""

    index: int
    t: float
    gray: np.ndarray


class FrameSource:
    """Frames from a webcam or a video file.

    Args:
        source: a webcam index or file path (:func:`parse_source`).
        size: (width, height) to ask a webcam for (a file is what it is).
        flip: mirror every frame left-right (a webcam whose driver mirrors
            its picture: a mirrored marker cannot be decoded).
    """

    def __init__(
        self, source: str | int | Path, size: tuple[int, int] | None = None, flip: bool = False
    ) -> None:
        self.source = parse_source(source)
        self.size = size
        self.flip = bool(flip)
        self.fps = DEFAULT_FPS
        self._cap: Any = None
        self._index = 0
        self._first: Frame | None = None

    @property
    def is_open(self) -> bool:
        return self._cap is not None

    @property
    def is_file(self) -> bool:
        return isinstance(self.source, Path)

    @property
    def name(self) -> str:
        return f"video {str(self.source)!r}" if self.is_file else f"webcam {self.source}"

    def open(self) -> FrameSource:
        """Open the source and read its first frame (so that a bad source fails here)."""
        import cv2

        if self.is_file:
            path = self.source
            assert isinstance(path, Path)
            if not path.exists():
                raise CameraError(f"{self.name}: no such file")
            if path.is_dir():
                raise CameraError(f"{self.name}: is a folder, not a video file")
            with quiet_opencv():
                cap = cv2.VideoCapture(str(path))
        else:
            with quiet_opencv():
                cap = cv2.VideoCapture(int(self.source))  # type: ignore[arg-type]
            if cap.isOpened() and self.size is not None:
                cap.set(cv2.CAP_PROP_FRAME_WIDTH, float(self.size[0]))
                cap.set(cv2.CAP_PROP_FRAME_HEIGHT, float(self.size[1]))
        if not cap.isOpened():
            cap.release()
            if self.is_file:
                raise CameraError(f"{self.name}: not a video opencv can read")
            raise CameraError(
                f"{self.name} could not be opened (is it plugged in, or in use by another program?)"
            )
        self._cap = cap
        fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
        self.fps = fps if 1.0 <= fps <= 1000.0 else DEFAULT_FPS
        with quiet_opencv():
            first = self._grab()
        if first is None:
            self.close()
            what = "has no frame opencv can decode" if self.is_file else "gives no picture"
            raise CameraError(f"{self.name}: {what}")
        self._first = first
        return self

    def _grab(self) -> Frame | None:
        import cv2

        try:
            ok, img = self._cap.read()
        except cv2.error:
            return None
        if not ok or img is None or img.size == 0:
            return None
        t = self._index / self.fps if self.is_file else time.monotonic()
        if img.ndim == 3:
            gray = cv2.cvtColor(
                img, cv2.COLOR_BGR2GRAY if img.shape[2] == 3 else cv2.COLOR_BGRA2GRAY
            )
        else:
            gray = img
        if self.flip:
            gray = cv2.flip(gray, 1)
        frame = Frame(self._index, t, np.ascontiguousarray(gray))
        self._index += 1
        return frame

    def read(self) -> Frame | None:
        """The next frame, or None at the end of a file (or when a webcam stops)."""
        if self._cap is None:
            raise CameraError(f"{self.name} is not open")
        if self._first is not None:
            frame, self._first = self._first, None
            return frame
        return self._grab()

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None

    def __enter__(self) -> FrameSource:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __iter__(self):
        while True:
            frame = self.read()
            if frame is None:
                return
            yield frame
