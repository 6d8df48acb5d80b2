"""Camera intrinsics: the pinhole model with OpenCV's five distortion terms, and its JSON file.

The file holds one object::

    {"width": 640, "height": 480, "fx": 600.0, "fy": 600.0, "cx": 319.5, "cy": 239.5,
     "dist": [k1, k2, p1, p2, k3]}

``width``/``height`` in pixels (the image size it was calibrated at), the
focal lengths ``fx``/``fy`` and the principal point ``cx``/``cy`` in pixels
(pixel centres at integer coordinates, OpenCV's convention), ``dist`` the
radial (k1, k2, k3) and tangential (p1, p2) terms of OpenCV's model
(``cv2.projectPoints``; dimensionless, in normalised image coordinates).
Anything else in the object is ignored, so a file may carry notes such as
the reprojection error of its calibration.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeGuard

import numpy as np


class CameraError(ValueError):
    """A camera set-up problem (file, source, option), with a one-line message."""


KEYS = ("width", "height", "fx", "fy", "cx", "cy", "dist")


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels plus distortion ``(k1, k2, p1, p2, k3)``."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    dist: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        problems = check_values(self.__dict__)
        if problems:
            raise CameraError(f"intrinsics: {problems[0]}")

    @property
    def matrix(self) -> np.ndarray:
        """The 3x3 camera matrix K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def dist_coeffs(self) -> np.ndarray:
        return np.array(self.dist, dtype=np.float64)

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) in pixels."""
        return self.width, self.height

    def scaled(self, factor: float) -> Intrinsics:
        """The same camera sampled ``factor`` times finer (pixel centres kept aligned).

        A pixel of the fine image covers 1/factor of a coarse one, so its
        centre ``u'`` maps to the coarse ``u = (u' + 0.5)/factor − 0.5``:
        ``fx' = factor·fx``, ``cx' = factor·(cx + 0.5) − 0.5``.
        """
        f = float(factor)
        return Intrinsics(
            width=round(self.width * f),
            height=round(self.height * f),
            fx=self.fx * f,
            fy=self.fy * f,
            cx=f * (self.cx + 0.5) - 0.5,
            cy=f * (self.cy + 0.5) - 0.5,
            dist=self.dist,
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "dist": list(self.dist),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "intrinsics") -> Intrinsics:
        """Checked construction; :class:`CameraError` names the first bad or missing key."""
        if not isinstance(data, Mapping):
            raise CameraError(f"{where}: expected a JSON object, got {type(data).__name__}")
        missing = [k for k in KEYS if k not in data]
        if missing:
            raise CameraError(
                f"{where}: missing {', '.join(repr(k) for k in missing)} (needs {', '.join(KEYS)})"
            )
        problems = check_values(data)
        if problems:
            raise CameraError(f"{where}: {problems[0]}")
        return cls(
            width=int(data["width"]),
            height=int(data["height"]),
            fx=float(data["fx"]),
            fy=float(data["fy"]),
            cx=float(data["cx"]),
            cy=float(data["cy"]),
            dist=tuple(float(v) for v in data["dist"]),  # type: ignore[arg-type]
        )


def _number(v: Any) -> TypeGuard[float]:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def check_values(data: Mapping[str, Any]) -> list[str]:
    """Problems with the values of an intrinsics mapping, one short line each."""
    out: list[str] = []
    for k in ("width", "height"):
        v = data.get(k)
        if not (_number(v) and float(v) == int(v) and 16 <= int(v) <= 16384):
            out.append(f"{k} must be a whole number of pixels in [16, 16384], got {v!r}")
    for k in ("fx", "fy"):
        v = data.get(k)
        if not (_number(v) and 1.0 <= float(v) <= 1e5):
            out.append(f"{k} must be a focal length in pixels in [1, 1e5], got {v!r}")
    for k, size_key in (("cx", "width"), ("cy", "height")):
        v, size = data.get(k), data.get(size_key)
        if not _number(v):
            out.append(f"{k} must be a finite number of pixels, got {v!r}")
        elif _number(size) and not (-0.5 <= float(v) <= float(size) - 0.5):
            out.append(f"{k} = {v} lies outside the image (0..{size_key} - 1)")
    dist = data.get("dist")
    if not (
        isinstance(dist, (list, tuple))
        and len(dist) == 5
        and all(_number(v) and abs(float(v)) < 100.0 for v in dist)
    ):
        out.append(f"dist must be 5 finite numbers [k1, k2, p1, p2, k3], got {dist!r}")
    return out


def load_intrinsics(path: str | Path) -> Intrinsics:
    """Read and check an intrinsics JSON file; :class:`CameraError` says what is wrong."""
    p = Path(path)
    where = f"intrinsics {str(p)!r}"
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise CameraError(f"{where}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CameraError(f"{where}: cannot be read ({exc.__class__.__name__})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise CameraError(
            f"{where}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})"
        ) from None
    return Intrinsics.from_dict(data, where)


def save_intrinsics(intrinsics: Intrinsics, path: str | Path, **notes: Any) -> None:
    """Write ``intrinsics`` (plus JSON-able ``notes`` such as ``rms_px``) to ``path``."""
    data = {**intrinsics.to_dict(), **notes}
    Path(path).write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
