"""Key poses: the Remark Sequence the user marks on the query clip (:class:`KeyPose`) and its actions."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.state.messages import USER_ERRORS, describe
from app.state.suggestions import suggest_key_poses


@dataclass
class KeyPose:
    """Pose k of the Remark Sequence: one or more example frames (each gives a centre M_j,k)."""

    frames: list[int]



class KeyPoseActions:
    """Mixin of :class:`~app.state.browser.BrowserState`: ``key_poses``, ``query_entry``, ``query_clip``."""

    def _ensure_query_clip(self) -> bool:
        """Key poses belong to one clip; marking on another clip starts a new query."""
        if self.motion is None or self.selected is None:
            self.warn("open a motion first")
            return False
        rel = self.index.entries[self.selected].path
        if self.query_entry is not None and self.query_entry != self.selected and self.key_poses:
            old = self.query_clip
            with self.change(f"new query on {rel}"):  # undoable: Ctrl+Z brings the old query back
                self.key_poses = []
                self.result, self.rows, self.pr_curve = None, [], None
                self.query_entry, self.query_clip = self.selected, rel
            self.info(f"new query on {rel}; the query on {old} is kept in the undo history (Ctrl+Z)")
        self.query_entry = self.selected
        self.query_clip = rel
        return True

    def mark_new_pose(self, frame: int | None = None) -> None:
        """Mark ``frame`` (default: the current frame) as a new key pose at the end of the sequence."""
        if not self._ensure_query_clip():
            return
        f = self.clock.frame if frame is None else int(frame)
        if self._owner(f) is not None:
            self.warn(f"frame {f} is already pose {self._owner(f) + 1}")
            return
        with self.change(f"mark pose {len(self.key_poses) + 1} at frame {f}"):
            self.key_poses.append(KeyPose([f]))
            self._query_changed()

    def _owner(self, frame: int) -> int | None:
        return self.session.owner(frame)

    def mark_example(self, k: int, frame: int | None = None) -> None:
        """Mark ``frame`` as another example (another centre) of pose ``k`` (0-based)."""
        if not self._ensure_query_clip() or not 0 <= k < len(self.key_poses):
            return
        f = self.clock.frame if frame is None else int(frame)
        owner = self._owner(f)
        if owner is not None and owner != k:
            self.warn(f"frame {f} is already pose {owner + 1}")
            return
        if f not in self.key_poses[k].frames:
            with self.change(f"mark frame {f} as an example of pose {k + 1}"):
                self.key_poses[k].frames.append(f)
                self._query_changed()

    def delete_pose(self, k: int) -> None:
        if 0 <= k < len(self.key_poses):
            with self.change(f"delete pose {k + 1}"):
                del self.key_poses[k]
                self._query_changed()

    def delete_example(self, k: int, j: int) -> None:
        if 0 <= k < len(self.key_poses) and 0 <= j < len(self.key_poses[k].frames):
            with self.change(f"remove frame {self.key_poses[k].frames[j]} from pose {k + 1}"):
                del self.key_poses[k].frames[j]
                if not self.key_poses[k].frames:
                    del self.key_poses[k]
                self._query_changed()

    def move_pose(self, k: int, to: int) -> None:
        """Reorder: move pose ``k`` to position ``to`` in the Remark Sequence."""
        if 0 <= k < len(self.key_poses) and 0 <= to < len(self.key_poses) and k != to:
            with self.change(f"move pose {k + 1} to position {to + 1}"):
                kp = self.key_poses.pop(k)
                self.key_poses.insert(to, kp)
                self._query_changed()

    def jump_to_pose(self, k: int, j: int = 0) -> None:
        if not 0 <= k < len(self.key_poses):
            return
        if self.query_entry is not None and self.selected != self.query_entry:
            self.select(self.query_entry)
        self.clock.playing = False
        self.clock.seek(self.key_poses[k].frames[min(j, len(self.key_poses[k].frames) - 1)])

    def clear_poses(self) -> None:
        if not self.key_poses:
            return
        with self.change(f"clear {len(self.key_poses)} key poses"):
            self.key_poses = []
            self._query_changed()

    def key_frames(self) -> list[tuple[int, int]]:
        """(frame, pose k 1-based) for every example frame, for ticks on the timeline."""
        return self.session.key_frames()

    def suggest_poses(self, p: int = 4) -> list[int]:
        """Replace the key poses by ``p`` suggested ones over the selected range (or the whole clip)."""
        if self.motion is None:
            self.warn("open a motion first")
            return []
        a, b = self.selection or (int(getattr(self.motion, "first_frame", 0)), self.clock.frames - 1)
        poses = suggest_key_poses(np.asarray(self.motion.features), a, b, p,
                                  frame_time=float(self.motion.frame_time),
                                  first_frame=int(getattr(self.motion, "first_frame", 0)))
        with self.change(f"Suggest {len(poses)} key poses"):
            if not self._ensure_query_clip():
                return []
            self.key_poses = [KeyPose(list(fs)) for fs in poses]
            self._query_changed()
        self.info(f"suggested {len(poses)} key poses in frames {a}-{b}: {[fs[0] for fs in poses]}"
                  + (f" ({sum(map(len, poses))} example frames)" if sum(map(len, poses)) > len(poses) else "")
                  + " (Ctrl+Z restores the previous poses)")
        return [fs[0] for fs in poses]

    def pose_centres(self) -> list[np.ndarray]:
        feats = self._query_features()
        if feats is None:
            return []
        return [np.asarray(feats[kp.frames], dtype=np.float64) for kp in self.key_poses]

    def _query_features(self):
        if self.query_entry is None:
            return None
        if self.selected == self.query_entry and self.motion is not None:
            return np.asarray(self.motion.features)
        try:
            return np.asarray(self.motions.load_now(self.entry_abs(self.query_entry)).features)
        except USER_ERRORS as exc:
            self.error(describe(exc))
            return None
