"""Key-pose actions: the Remark Sequence the user marks on the query clip (:class:`KeyPose`), marking,
reordering, deleting and suggesting poses. Functions of the :class:`~app.state.browser.BrowserState`
(bound there as its methods); they coordinate the session, the playback and the results."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from app.state.messages import USER_ERRORS, describe
from app.state.suggestions import suggest_key_poses

if TYPE_CHECKING:
    from app.state.browser import BrowserState


@dataclass
class KeyPose:
    """Pose k of the Remark Sequence: one or more example frames (each gives a centre M_j,k)."""

    frames: list[int]


def ensure_query_clip(state: BrowserState) -> bool:
    """Key poses belong to one clip; marking on another clip starts a new query."""
    pb, ss = state.playback, state.session
    if pb.motion is None or pb.selected is None:
        state.messages.warn("open a motion first")
        return False
    rel = state.library.entry_path(pb.selected)
    if ss.query_entry is not None and ss.query_entry != pb.selected and ss.key_poses:
        old = ss.query_clip
        with state.change(f"new query on {rel}"):  # undoable: Ctrl+Z brings the old query back
            ss = state.session
            ss.key_poses = []
            state.results.clear()
            state.evaluation.pr_curve = None
            ss.query_entry, ss.query_clip = pb.selected, rel
        state.messages.info(f"new query on {rel}; the query on {old} is kept in the undo history (Ctrl+Z)")
    state.session.query_entry = pb.selected
    state.session.query_clip = rel
    return True


def query_changed(state: BrowserState) -> None:
    """The poses changed: the results on screen are stale."""
    state.dirty = True
    if state.results.result is not None:
        state.results.clear()
        state.evaluation.pr_curve = None
        state.messages.info("the key poses changed: Enter runs the query again (Ctrl+Z brings the results back)")


def mark_new_pose(state: BrowserState, frame: int | None = None) -> None:
    """Mark ``frame`` (default: the current frame) as a new key pose at the end of the sequence."""
    if not ensure_query_clip(state):
        return
    f = state.playback.clock.frame if frame is None else int(frame)
    owner = state.session.owner(f)
    if owner is not None:
        state.messages.warn(f"frame {f} is already pose {owner + 1}")
        return
    with state.change(f"mark pose {len(state.session.key_poses) + 1} at frame {f}"):
        state.session.key_poses.append(KeyPose([f]))
        query_changed(state)


def mark_example(state: BrowserState, k: int, frame: int | None = None) -> None:
    """Mark ``frame`` as another example (another centre) of pose ``k`` (0-based)."""
    if not ensure_query_clip(state) or not 0 <= k < len(state.session.key_poses):
        return
    f = state.playback.clock.frame if frame is None else int(frame)
    owner = state.session.owner(f)
    if owner is not None and owner != k:
        state.messages.warn(f"frame {f} is already pose {owner + 1}")
        return
    if f not in state.session.key_poses[k].frames:
        with state.change(f"mark frame {f} as an example of pose {k + 1}"):
            state.session.key_poses[k].frames.append(f)
            query_changed(state)


def delete_pose(state: BrowserState, k: int) -> None:
    if 0 <= k < len(state.session.key_poses):
        with state.change(f"delete pose {k + 1}"):
            del state.session.key_poses[k]
            query_changed(state)


def delete_example(state: BrowserState, k: int, j: int) -> None:
    poses = state.session.key_poses
    if 0 <= k < len(poses) and 0 <= j < len(poses[k].frames):
        with state.change(f"remove frame {poses[k].frames[j]} from pose {k + 1}"):
            poses = state.session.key_poses
            del poses[k].frames[j]
            if not poses[k].frames:
                del poses[k]
            query_changed(state)


def move_pose(state: BrowserState, k: int, to: int) -> None:
    """Reorder: move pose ``k`` to position ``to`` in the Remark Sequence."""
    poses = state.session.key_poses
    if 0 <= k < len(poses) and 0 <= to < len(poses) and k != to:
        with state.change(f"move pose {k + 1} to position {to + 1}"):
            poses = state.session.key_poses
            poses.insert(to, poses.pop(k))
            query_changed(state)


def jump_to_pose(state: BrowserState, k: int, j: int = 0) -> None:
    ss, pb = state.session, state.playback
    if not 0 <= k < len(ss.key_poses):
        return
    if ss.query_entry is not None and pb.selected != ss.query_entry:
        state.select(ss.query_entry)
    pb.clock.playing = False
    frames = ss.key_poses[k].frames
    pb.clock.seek(frames[min(j, len(frames) - 1)])


def clear_poses(state: BrowserState) -> None:
    if not state.session.key_poses:
        return
    with state.change(f"clear {len(state.session.key_poses)} key poses"):
        state.session.key_poses = []
        query_changed(state)


def suggest_poses(state: BrowserState, p: int = 4) -> list[int]:
    """Replace the key poses by ``p`` suggested ones over the selected range (or the whole clip)."""
    pb = state.playback
    if pb.motion is None:
        state.messages.warn("open a motion first")
        return []
    a, b = pb.selection or pb.whole_clip()
    poses = suggest_key_poses(np.asarray(pb.motion.features), a, b, p, frame_time=float(pb.motion.frame_time),
                              first_frame=int(pb.motion.first_frame))
    with state.change(f"Suggest {len(poses)} key poses"):
        if not ensure_query_clip(state):
            return []
        state.session.key_poses = [KeyPose(list(fs)) for fs in poses]
        query_changed(state)
    n_examples = sum(map(len, poses))
    state.messages.info(f"suggested {len(poses)} key poses in frames {a}-{b}: {[fs[0] for fs in poses]}"
                        + (f" ({n_examples} example frames)" if n_examples > len(poses) else "")
                        + " (Ctrl+Z restores the previous poses)")
    return [fs[0] for fs in poses]


def pose_centres(state: BrowserState) -> list[np.ndarray]:
    """Per pose its ``(m_k, 24)`` example features."""
    feats = query_features(state)
    if feats is None:
        return []
    return [np.asarray(feats[kp.frames], dtype=np.float64) for kp in state.session.key_poses]


def query_features(state: BrowserState) -> np.ndarray | None:
    """``(frames, 24)`` features of the query clip (open or not)."""
    ss, pb = state.session, state.playback
    if ss.query_entry is None:
        return None
    if pb.selected == ss.query_entry and pb.motion is not None:
        return pb.features()
    try:
        return np.asarray(state.library.motions.load_now(state.library.entry_abs(ss.query_entry)).features)
    except USER_ERRORS as exc:
        state.messages.error(describe(exc))
        return None
