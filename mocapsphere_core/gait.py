"""How the feet carry the body: the ``feet`` frame array, and whether a window runs (has flight).

Why: a styled walk and a styled run overlap in root speed (bandai1: walks 0.5-2.4 legs/s, runs
2.0-4.1), in cadence (1.0-2.3 and 1.9-2.9 steps/s) and, on uneven ground, in how far the knees bend
(CMU subject 3's walks over rough terrain bend them like a run), and time warping absorbs tempo. What
tells them apart is the gait itself: walking, one foot always stands on the ground (double support,
never flight); running, both feet are in the air between steps. A standing foot does not move
horizontally, whatever the ground's height, so the slower foot's horizontal speed is near 0 on
every frame of a walk, and as fast as the body on the frames of a run's flight phase.

Measured over each whole file, the share of frames where the slower foot moves faster than
``FLIGHT_SPEED``: walks of every set median 0.00 (bandai1 0-0.17, bandai2 0-0.11, CMU 0-0.09, its
terrain walks included; CMU dribbles 0-0.25), runs 0.52 / 0.61 / 0.63 (0.13-0.75), bandai1 dashes
0.71 (0.56-0.90).
"""

from __future__ import annotations

import numpy as np

FEET_COLUMNS = ("slower_foot_speed",)
FEET_VERSION = 1
#: Central-difference span of the foot speeds: a run's stance lasts about 0.2 s, so the speed is
#: taken over 0.1 s (about one 30 Hz frame each side), not the channels' 0.3 s.
FOOT_SMOOTH_SECONDS = 0.1
#: A slower foot faster than this (leg lengths per second) is in the air: a run's flight phase.
FLIGHT_SPEED = 1.0
#: A window runs when at least this share of its rows are in flight (walks <= 0.17, runs >= 0.13,
#: median 0.00 against 0.52-0.63 over whole files).
FLIGHT_FRACTION = 0.25


def slower_foot_speed(positions: np.ndarray, roles, frame_time: float) -> np.ndarray:
    """The ``feet`` array of one motion.

    Args:
        positions: ``(frames, joints, 3)`` world positions (Y up), indexed as ``roles`` (ankles,
            hips, knees are used).
        roles: the skeleton roles (``skeletons.SkeletonRoles``).
        frame_time: seconds per frame.
    Returns:
        ``(frames, 1)`` float32: the smaller of the two ankles' horizontal speeds, in leg lengths per
        second.
    """
    from .channels import central_difference
    from .features import leg_length

    j = roles.joints
    ankles = positions[:, [j["ankle_left"], j["ankle_right"]]][:, :, [0, 2]]  # (frames, 2, 2) floor plane
    span = max(1, int(round(FOOT_SMOOTH_SECONDS / 2 / frame_time)))
    velocity = central_difference(ankles, span, frame_time)  # (frames, 2, 2)
    speed = np.hypot(velocity[..., 0], velocity[..., 1]).min(axis=1)
    return (speed / leg_length(positions, roles, "foot speed"))[:, None].astype(np.float32)


def in_flight(feet: np.ndarray) -> np.ndarray:
    """``(n,)`` bool: the rows of ``feet`` ``(n, 1)`` whose slower foot moves faster than ``FLIGHT_SPEED``."""
    return np.asarray(feet)[:, 0] > FLIGHT_SPEED
