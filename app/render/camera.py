"""Orbit camera (yaw/pitch/distance about a target) with zoom, follow-root and framing.

World units are skeleton heights with Y up and the ground at y = 0 (see ``skeleton.py``).
Matrices are row-major numpy ``(4, 4)`` float32 acting on column vectors; upload with ``.T``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


def perspective(fov_y: float, aspect: float, near: float, far: float) -> np.ndarray:
    f = 1.0 / math.tan(fov_y / 2)
    m = np.zeros((4, 4), np.float32)
    m[0, 0], m[1, 1] = f / aspect, f
    m[2, 2], m[2, 3] = (far + near) / (near - far), 2 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


def _cross(a, b) -> tuple[float, float, float]:
    # np.cross costs ~10 us a call; this is called per view per frame.
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def look_at(eye: np.ndarray, target: np.ndarray, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    f = np.asarray(target, float) - np.asarray(eye, float)
    f = f / math.sqrt(f @ f)
    s = np.array(_cross(f, up))
    s = s / math.sqrt(s @ s)
    u = _cross(s, f)
    m = np.eye(4, dtype=np.float32)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ np.asarray(eye, np.float32)
    return m


@dataclass
class OrbitCamera:
    """Looks at ``target`` from ``distance`` away; yaw 0 looks down -Z (X to the right)."""

    target: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.5, 0.0]))
    yaw: float = math.radians(30)
    pitch: float = math.radians(12)
    distance: float = 3.2
    fov_y: float = math.radians(35)

    def eye(self) -> np.ndarray:
        cp = math.cos(self.pitch)
        d = np.array([cp * math.sin(self.yaw), math.sin(self.pitch), cp * math.cos(self.yaw)])
        return np.asarray(self.target, float) + self.distance * d

    def view(self) -> np.ndarray:
        return look_at(self.eye(), np.asarray(self.target, float))

    @property
    def near(self) -> float:
        return max(self.distance * 0.02, 1e-3)

    def projection(self, aspect: float) -> np.ndarray:
        return perspective(self.fov_y, aspect, self.near, self.distance * 20 + 20)

    def view_projection(self, aspect: float) -> np.ndarray:
        return self.projection(aspect) @ self.view()

    # --- interaction -------------------------------------------------------------------
    def orbit(self, d_yaw: float, d_pitch: float) -> None:
        """Drag: rotate by radians; pitch stays between -5 and 85 degrees."""
        self.yaw += d_yaw
        self.pitch = min(max(self.pitch + d_pitch, math.radians(-5)), math.radians(85))

    def zoom(self, factor: float) -> None:
        """Scroll: multiply the distance (factor < 1 moves closer)."""
        self.distance = min(max(self.distance * factor, 0.2), 200.0)

    def follow(self, point: np.ndarray) -> None:
        """Follow-root: move the target's X/Z to ``point`` (3,), keep its height."""
        self.target = np.array([point[0], self.target[1], point[2]], float)

    def frame_bounds(self, lo: np.ndarray, hi: np.ndarray, aspect: float, margin: float = 1.08) -> None:
        """Reset view: aim at the box centre and back off until all 8 corners fit the view
        (keeps yaw and pitch; ``margin`` > 1 leaves a border)."""
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        self.target = (lo + hi) / 2
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        self.distance = 1.0
        rot = self.view()[:3, :3].astype(float)          # rows: right, up, back (towards the eye)
        local = (corners - self.target) @ rot.T
        tan_v = math.tan(self.fov_y / 2) / margin
        tan_h = tan_v * aspect
        need = np.maximum(np.abs(local[:, 0]) / tan_h, np.abs(local[:, 1]) / tan_v) + local[:, 2]
        self.distance = max(float(need.max()), 0.3)

    def frame_figure(self, root: np.ndarray, aspect: float) -> None:
        """Frame one standing figure by its height (1 unit) so every motion fills its view alike."""
        self.frame_bounds(np.array([root[0] - 0.35, 0.0, root[2] - 0.35]),
                          np.array([root[0] + 0.35, 1.05, root[2] + 0.35]), aspect, margin=1.02)

    def project(self, points: np.ndarray, rect: tuple[int, int, int, int], image_height: int) -> np.ndarray:
        """Pixel coordinates ``(n, 2)`` (x right, y down from the image top) of world ``points`` (n, 3)."""
        x, y, w, h = rect
        p = np.c_[np.asarray(points, float), np.ones(len(points))] @ self.view_projection(w / h).T
        ndc = p[:, :2] / p[:, 3:4]
        px = x + (ndc[:, 0] + 1) * 0.5 * w
        py = image_height - (y + (ndc[:, 1] + 1) * 0.5 * h)
        return np.c_[px, py]
