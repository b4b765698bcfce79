"""A known 15-joint stick figure (1.7 units tall, Y up) for tests, benchmarks and demos."""

from __future__ import annotations

import numpy as np

NAMES = ("hips", "spine", "neck", "head",
         "r_shoulder", "r_elbow", "r_hand", "l_shoulder", "l_elbow", "l_hand",
         "r_hip", "r_knee", "r_foot", "l_hip", "l_knee", "l_foot")
PARENTS = np.array([-1, 0, 1, 2, 2, 4, 5, 2, 7, 8, 0, 10, 11, 0, 13, 14])
SIDE = np.array([0, 0, 0, 0, -1, -1, -1, 1, 1, 1, -1, -1, -1, 1, 1, 1], np.int8)
# Standing pose, facing +Z, so its left (+1) is at +X.
REST = np.array([
    [0.0, 0.95, 0.0], [0.0, 1.25, 0.0], [0.0, 1.50, 0.0], [0.0, 1.70, 0.0],
    [-0.20, 1.48, 0.0], [-0.28, 1.20, 0.0], [-0.32, 0.95, 0.05],
    [0.20, 1.48, 0.0], [0.28, 1.20, 0.0], [0.32, 0.95, 0.05],
    [-0.10, 0.92, 0.0], [-0.12, 0.50, 0.02], [-0.12, 0.05, 0.0],
    [0.10, 0.92, 0.0], [0.12, 0.50, 0.02], [0.12, 0.05, 0.0],
])


def walk_clip(frames: int = 60, speed: float = 0.012) -> np.ndarray:
    """``(frames, 16, 3)`` a crude walk along +Z: legs and arms swing, root advances."""
    t = np.arange(frames)[:, None]
    phase = np.sin(2 * np.pi * t / 30.0)
    pos = np.repeat(REST[None], frames, 0).copy()
    swing = 0.25 * phase
    for knee, foot, sign in ((11, 12, 1), (14, 15, -1)):
        pos[:, knee, 2] += sign * swing[:, 0] * 0.45
        pos[:, foot, 2] += sign * swing[:, 0]
    for elbow, hand, sign in ((5, 6, -1), (8, 9, 1)):
        pos[:, elbow, 2] += sign * swing[:, 0] * 0.4
        pos[:, hand, 2] += sign * swing[:, 0] * 0.8
    pos[..., 2] += speed * t
    return pos
