"""Persistence: query files (save, load) and the autosave of the current query."""

from __future__ import annotations

import json
import os
from pathlib import Path

from app.state.keyposes import KeyPose
from app.state.messages import describe
from app.state.query import DEFAULT_METHOD, METHODS, slider_scales
from app.state.suggestions import suggest_delta_from_poses


class PersistenceActions:
    """Mixin of :class:`~app.state.browser.BrowserState`: ``autosave_path`` and the dirty flag."""

    def query_dict(self) -> dict:
        d = {"clip": self.query_clip, "key_poses": [list(kp.frames) for kp in self.key_poses],
             "method": self.method}
        if not slider_scales(self.method):
            d["delta"] = self.delta
        elif self.robust_delta is not None:
            d["delta"] = self.robust_delta
        elif self.radius_scale != 1.0:
            d["radius_scale"] = self.radius_scale
        if self.selection:
            d["frame_range"] = list(self.selection)
        return d

    def save_query(self, path: str | Path) -> bool:
        try:
            q = self.build_query()
            if self.core.save_query is not None:
                self.core.save_query(q, path)
            else:
                Path(path).write_text(json.dumps(self.query_dict(), indent=2))
        except Exception as exc:
            self.error(f"{path}: query not saved: {describe(exc)}")
            return False
        self.info(f"query saved to {path}")
        return True

    def load_query(self, path: str | Path, *, run: bool = True) -> bool:
        """Load a query JSON (the core schema); a malformed file is reported, the state kept."""
        try:
            q = self.core.load_query(path)
            clip, poses = q.clip, [list(map(int, k)) for k in q.key_poses]
            delta = None if q.delta is None else float(q.delta)  # None: the core's default, from the poses
            method = str(getattr(q, "method", None) or DEFAULT_METHOD)  # absent: the default, as in the CLI
            scale = getattr(q, "radius_scale", None)
        except Exception as exc:
            self.error(f"{path}: {describe(exc)}")
            return False
        return self._apply_query(clip, poses, delta, method, run=run, source=str(path), radius_scale=scale)

    def _apply_query(self, clip, poses, delta, method, *, run: bool, source: str, radius_scale=None) -> bool:
        if self.index is None:
            self.error(f"{source}: open a library first")
            return False
        e = self.find_entry(clip)
        if e is None and self.data_dir is not None:
            try:
                e = self.find_entry(str(Path(clip).resolve().relative_to(self.data_dir)))
            except Exception:
                e = None
        if e is None:
            self.error(f"{source}: clip {clip} is not in this library")
            return False
        if not self.select(e):
            return False
        self.query_entry, self.query_clip = e, self.index.entries[e].path
        self.key_poses = [KeyPose(p) for p in poses if p]
        self.method = method if method in METHODS else DEFAULT_METHOD
        self._auto_delta = self._paper_delta = None
        if slider_scales(self.method):  # no delta: automatic thresholds x radius_scale, the slider set by the run
            self.robust_delta, self.radius_scale = delta, float(radius_scale or 1.0)
            if delta is not None:
                self.delta = delta
        else:
            self.robust_delta, self.radius_scale = None, 1.0
            if delta is None:  # the schema's default: from the query's own poses (the core's default_delta)
                delta = suggest_delta_from_poses(self.pose_centres()) or self.delta
            self.delta = delta
        allf = [f for p in poses for f in p]
        if allf:
            pad = 10
            self.set_selection(max(0, min(allf) - pad), min(self.clock.frames - 1, max(allf) + pad))
            self.clock.seek(allf[0])
        self.result, self.rows = None, []
        self._dirty = True
        if run:
            self.run_query()
        return True

    # -- autosave ----------------------------------------------------------------------------

    def _query_changed(self) -> None:
        self._dirty = True
        if self.result is not None:
            self.result, self.rows, self.pr_curve = None, [], None  # stale: poses changed

    def autosave(self, force: bool = False) -> None:
        """Write the current query (plus library folder) atomically when it changed."""
        if not (self._dirty or force) or self.autosave_path is None:
            return
        self._dirty = False
        data = dict(self.query_dict(), data_dir=str(self.data_dir) if self.data_dir else None)
        data["selection"] = list(self.selection) if self.selection else None
        try:
            self.autosave_path.parent.mkdir(parents=True, exist_ok=True)
            tmp = self.autosave_path.with_suffix(".tmp")
            tmp.write_text(json.dumps(data, indent=2))
            os.replace(tmp, self.autosave_path)
        except Exception as exc:
            self.warn(f"autosave failed: {describe(exc)}")

    def restore_autosave(self) -> bool:
        """Bring back the last session's query when it belongs to the open library."""
        p = self.autosave_path
        if p is None or not p.is_file() or self.index is None:
            return False
        try:
            d = json.loads(p.read_text())
            if d.get("data_dir") != str(self.data_dir) or not d.get("clip") or not d.get("key_poses"):
                return False
            delta = None if d.get("delta") is None else float(d["delta"])
            ok = self._apply_query(d["clip"], d["key_poses"], delta, d.get("method") or DEFAULT_METHOD, run=False,
                                   source=str(p), radius_scale=d.get("radius_scale"))
            if ok and d.get("selection"):
                self.set_selection(*d["selection"])
            if ok:
                self.info("restored the last session's query (autosave)")
            return ok
        except Exception as exc:
            self.warn(f"{p}: autosave not restored: {describe(exc)}")
            return False
