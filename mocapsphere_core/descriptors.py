"""Richer per-frame descriptors beside the paper's 24-D feature, computed at index time.

``hands``: where the two hands are relative to the body, ``(frames, 6)`` float32 columns
``left.x, left.y, left.z, right.x, right.y, right.z``: each wrist's position minus the root, in the
paper's body frame (OX, OY = up the spine, OZ = facing), divided by the skeleton's leg length.

Why positions and not only bone directions: the 24-D feature holds each arm bone's direction, so
"the left hand is up at the shoulder" and "the left hand is at the hip" differ only through two
bones that a large ball forgives; the hand's position is one 3-D point that moves by about one leg
length between those poses, whatever the arm's bend. Dividing by the leg length (the median over
frames of hip-knee plus knee-ankle, both legs) makes the values independent of the skeleton's size
and units (a child's wave and an adult's match). The body frame makes them independent of where
the body stands and which way it faces, and keeps left and right apart (a left-hand wave has
``left.y`` high, a right-hand wave ``right.y``).
"""

from __future__ import annotations

import numpy as np

from .features import body_frames, leg_length

HANDS_COLUMNS = ("left.x", "left.y", "left.z", "right.x", "right.y", "right.z")
HANDS_VERSION = 1


def hand_positions(positions: np.ndarray, roles, path: str | None = None) -> np.ndarray:
    """The ``hands`` descriptor of one motion.

    Args:
        positions: ``(frames, joints, 3)`` world positions (Y up), indexed like ``roles``
            (root, spine top, hips, knees, ankles, wrists are used).
        roles: the skeleton's roles (``skeletons.SkeletonRoles``).
    Returns:
        ``(frames, 6)`` float32: left then right wrist minus root, in the body frame, in leg lengths.
    """
    origin, axes = body_frames(positions, roles, path)
    j = roles.joints
    wrists = positions[:, [j["wrist_left"], j["wrist_right"]]] - origin[:, None, :]  # (frames, 2, 3)
    local = np.einsum("fij,fwj->fwi", axes, wrists) / leg_length(positions, roles, "hand positions")
    return np.ascontiguousarray(local.reshape(len(positions), 6), dtype=np.float32)
