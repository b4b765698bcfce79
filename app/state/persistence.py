"""Persistence: query files (save, load) and the autosave of the current query."""

from __future__ import annotations

import json
import os
from pathlib import Path

from app.state.keyposes import KeyPose
from app.state.messages import USER_ERRORS, describe
from app.state.query import DEFAULT_METHOD, METHODS, slider_scales
from app.state.suggestions import suggest_delta_from_poses
from app.state.validate import checked_query, read_json_object
from mocapsphere_core.errors import MocapError
from mocapsphere_core.query import QUERY_FIELDS


class PersistenceActions:
    """Mixin of :class:`~app.state.browser.BrowserState`: ``autosave_path`` and the dirty flag."""

    def query_dict(self) -> dict:
        d = {"clip": self.query_clip, "key_poses": [list(kp.frames) for kp in self.key_poses],
             "method": self.method, **self.session.file_fields()}
        if self.query_frame_range():
            d["frame_range"] = list(self.query_frame_range())
        return d

    def save_query(self, path: str | Path) -> bool:
        try:
            q = self.build_query()
            if self.core.save_query is not None:
                self.core.save_query(q, path)
            else:
                Path(path).write_text(json.dumps(self.query_dict(), indent=2))
        except USER_ERRORS as exc:
            self.error(f"{path}: query not saved: {describe(exc)}")
            return False
        self.last_query_file = str(Path(path).expanduser().resolve())
        self.info(f"query saved to {self.last_query_file}")
        return True

    def load_query(self, path: str | Path, *, run: bool = True) -> bool:
        """Load a query JSON (the core schema, checked by the core); a bad file is reported, the state kept."""
        try:
            q = self.core.load_query(path)
            d = q.to_dict() if hasattr(q, "to_dict") else {k: v for k, v in vars(q).items() if v is not None}
        except (*USER_ERRORS, TypeError) as exc:  # TypeError: a test fake's schema
            self.error(f"{path}: {describe(exc)}")
            return False
        ok = self._apply_query(d, run=run, source=str(path))
        if ok:
            self.last_query_file = str(Path(path).expanduser().resolve())
        return ok

    def _apply_query(self, d: dict, *, run: bool, source: str) -> bool:
        """Check the query ``d`` completely (the core's schema, then its frames against the clip), then
        apply it in one step: a bad file changes nothing (all or nothing)."""
        if self.index is None:
            self.error(f"{source}: open a library first")
            return False
        try:
            q = checked_query(d, source)
        except MocapError as exc:
            self.error(describe(exc))
            return False
        e = self.find_entry(q.clip)
        if e is None and self.data_dir is not None:
            try:
                e = self.find_entry(str(Path(q.clip).resolve().relative_to(self.data_dir)))
            except ValueError:
                e = None
        if e is None:
            self.error(f"{source}: clip {q.clip} is not in this library")
            return False
        try:
            motion = self.motions.load_now(self.entry_abs(e))
            q.check_frames(int(motion.positions.shape[0]))
        except USER_ERRORS as exc:
            self.error(f"{source}: query not applied: {describe(exc)}")
            return False
        with self.change(f"load query {Path(source).name}"):
            if not self.select(e):
                return False
            self._set_query(e, q)
        if run:
            self.run_query()
        return True

    def _set_query(self, e: int, q) -> None:
        """Make the checked query ``q`` (on entry ``e``, the selected clip) the current one."""
        self.query_entry, self.query_clip = e, self.index.entries[e].path
        self.key_poses = [KeyPose(list(p)) for p in q.key_poses]
        self.method = q.method if q.method in METHODS else DEFAULT_METHOD
        self._auto_delta = self._paper_delta = None
        delta = q.delta
        if slider_scales(self.method):  # no delta: automatic thresholds x radius_scale, the slider set by the run
            self.robust_delta, self.radius_scale = delta, float(q.radius_scale or 1.0)
            if delta is not None:
                self.delta = delta
        else:
            self.robust_delta, self.radius_scale = None, 1.0
            if delta is None:  # the schema's default: from the query's own poses (the core's default_delta)
                delta = suggest_delta_from_poses(self.pose_centres()) or self.delta
            self.delta = delta
        allf = [f for p in q.key_poses for f in p]
        if q.frame_range is not None:  # the saved range, exactly
            self.set_selection(*q.frame_range)
        elif allf:
            pad = 10
            self.set_selection(max(0, min(allf) - pad), min(self.clock.frames - 1, max(allf) + pad))
        if allf:
            self.clock.seek(allf[0])
        self.result, self.rows, self.pr_curve = None, [], None
        self._dirty = True

    # -- autosave ----------------------------------------------------------------------------

    def _query_changed(self) -> None:
        self._dirty = True
        if self.result is not None:
            self.result, self.rows, self.pr_curve = None, [], None  # stale: poses changed
            self.info("the key poses changed: Enter runs the query again (Ctrl+Z brings the results back)")

    def autosave(self, force: bool = False) -> None:
        """Write the current query (plus library folder) atomically when it changed."""
        if not (self._dirty or force) or self.autosave_path is None:
            return
        self._dirty = False
        data = dict(self.query_dict(), data_dir=str(self.data_dir) if self.data_dir else None)
        data["selection"] = data.get("frame_range")
        try:
            self.autosave_path.parent.mkdir(parents=True, exist_ok=True)
            tmp = self.autosave_path.with_suffix(".tmp")
            tmp.write_text(json.dumps(data, indent=2))
            os.replace(tmp, self.autosave_path)
        except (OSError, TypeError, ValueError) as exc:
            self.warn(f"autosave failed: {describe(exc)}")

    def restore_autosave(self) -> bool:
        """Bring back the last session's query when it belongs to the open library; checked like a query file."""
        p = self.autosave_path
        if p is None or not p.is_file() or self.index is None:
            return False
        try:
            d = read_json_object(p)
        except MocapError as exc:
            self.warn(f"autosave not restored: {describe(exc)}")
            return False
        if d.get("data_dir") != str(self.data_dir) or not d.get("clip") or not d.get("key_poses"):
            return False
        q = {k: v for k, v in d.items() if k in QUERY_FIELDS}
        if q.get("frame_range") is None and d.get("selection"):
            q["frame_range"] = d["selection"]
        ok = self._apply_query(q, run=False, source=str(p))
        if ok:
            self.history.clear()  # the restored query is where this session's history starts
            self.info("restored the last session's query (autosave)")
        else:
            self.warn("autosave not restored (see the message before); the query is empty")
        return ok
