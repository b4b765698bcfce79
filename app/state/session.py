"""The query session: the query being edited, as a part with its own data (no index, no GL, no other
part), testable alone. :class:`~app.state.browser.BrowserState` holds one as ``state.session``; undo
snapshots are copies of it.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

from app.state.keyposes import KeyPose
from mocapsphere_core.methods import DEFAULT_METHOD
from mocapsphere_core.methods import METHODS as REGISTRY


def slider_scales(method: str) -> bool:
    """True when ``method``'s slider scales its automatic thresholds (the query file's
    ``radius_scale``); False when the slider is its delta itself (the paper's method)."""
    m = REGISTRY.get(method)
    return m is not None and m.slider == "scale"


@dataclass
class QuerySession:
    """Key poses (Remark-Sequence order) on the clip ``query_clip`` (library entry ``query_entry``), its
    range ``query_range`` (inclusive frames, kept while another clip is open), and the threshold:
    ``delta`` (the value results are read at), ``method``, ``radius_scale`` (a scaling method's factor of
    its automatic thresholds), ``robust_delta`` (a query file's fixed threshold under a scaling method).
    ``auto_delta`` / ``paper_delta`` are derived (the last run's automatic value; the paper's delta kept
    while another method is on) and do not make two sessions differ."""

    key_poses: list[KeyPose] = field(default_factory=list)
    query_entry: int | None = None
    query_clip: str | None = None
    query_range: tuple[int, int] | None = None
    delta: float = 0.6
    method: str = DEFAULT_METHOD
    radius_scale: float = 1.0
    robust_delta: float | None = None
    auto_delta: float | None = field(default=None, compare=False)
    paper_delta: float | None = field(default=None, compare=False)

    def copy(self) -> "QuerySession":
        """An independent copy (its key poses are its own lists)."""
        return copy.deepcopy(self)

    def owner(self, frame: int) -> int | None:
        """The pose (0-based) that has ``frame`` as an example, or None."""
        return next((k for k, kp in enumerate(self.key_poses) if frame in kp.frames), None)

    def key_frames(self) -> list[tuple[int, int]]:
        """(frame, pose k 1-based) for every example frame, for ticks on the timeline."""
        return [(f, k + 1) for k, kp in enumerate(self.key_poses) for f in kp.frames]

    def threshold_kind(self) -> str:
        """"scale" (x the automatic thresholds) or "delta" (one threshold; also a file's fixed delta)."""
        return "scale" if slider_scales(self.method) and self.robust_delta is None else "delta"

    def threshold_value(self) -> float:
        """What the slider shows: the scale (the same before and after a run) or delta."""
        if self.threshold_kind() == "scale":
            return self.delta / self.auto_delta if self.auto_delta else self.radius_scale
        return self.delta

    def file_fields(self) -> dict:
        """The query file's threshold fields for this session (``delta`` or ``radius_scale`` or none)."""
        if not slider_scales(self.method):
            return {"delta": self.delta}
        if self.robust_delta is not None:
            return {"delta": self.robust_delta}
        return {"radius_scale": self.radius_scale} if self.radius_scale != 1.0 else {}

    def summary(self) -> str:
        n = len(self.key_poses)
        if not n:
            return "no key poses"
        return f"{n} key pose{'s' * (n != 1)}" + (f" on {self.query_clip}" if self.query_clip else "")
