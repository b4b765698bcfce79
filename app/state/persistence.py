"""Persistence actions: query files (save, load: all or nothing) and the autosave of the current query.
Functions of the :class:`~app.state.browser.BrowserState` (bound there as its methods)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import TYPE_CHECKING

from app.state.keyposes import KeyPose, pose_centres
from app.state.messages import USER_ERRORS, describe
from app.state.query import DEFAULT_METHOD, METHODS, build_query, slider_scales
from app.state.suggestions import suggest_delta_from_poses
from app.state.validate import checked_query, read_json_object
from mocapsphere_core.errors import MocapError
from mocapsphere_core.query import QUERY_FIELDS, Query
from mocapsphere_core.query import load_query as core_load_query
from mocapsphere_core.query import save_query as core_save_query

if TYPE_CHECKING:
    from app.state.browser import BrowserState


def query_dict(state: BrowserState) -> dict:
    ss = state.session
    d = {"clip": ss.query_clip, "key_poses": [list(kp.frames) for kp in ss.key_poses],
         "method": ss.method, **ss.file_fields()}
    rng = state.query_frame_range()
    if rng:
        d["frame_range"] = list(rng)
    return d


def save_query(state: BrowserState, path: str | Path) -> bool:
    try:
        core_save_query(build_query(state), path)
    except USER_ERRORS as exc:
        state.messages.error(f"{path}: query not saved: {describe(exc)}")
        return False
    state.last_query_file = str(Path(path).expanduser().resolve())
    state.messages.info(f"query saved to {state.last_query_file}")
    return True


def load_query(state: BrowserState, path: str | Path, *, run: bool = True) -> bool:
    """Load a query JSON (the core schema, checked by the core); a bad file is reported, the state kept."""
    try:
        d = core_load_query(path).to_dict()
    except USER_ERRORS as exc:
        state.messages.error(f"{path}: {describe(exc)}")
        return False
    ok = apply_query(state, d, run=run, source=str(path))
    if ok:
        state.last_query_file = str(Path(path).expanduser().resolve())
    return ok


def apply_query(state: BrowserState, d: dict, *, run: bool, source: str) -> bool:
    """Check the query ``d`` completely (the core's schema, then its frames against the clip), then
    apply it in one step: a bad file changes nothing (all or nothing)."""
    lib = state.library
    if lib.index is None:
        state.messages.error(f"{source}: open a library first")
        return False
    try:
        q = checked_query(d, source)
    except MocapError as exc:
        state.messages.error(describe(exc))
        return False
    e = lib.find_entry(q.clip)
    if e is None and lib.data_dir is not None:
        try:
            e = lib.find_entry(str(Path(q.clip).resolve().relative_to(lib.data_dir)))
        except ValueError:
            e = None
    if e is None:
        state.messages.error(f"{source}: clip {q.clip} is not in this library")
        return False
    try:
        motion = lib.motions.load_now(lib.entry_abs(e))
        q.check_frames(int(motion.positions.shape[0]))
    except USER_ERRORS as exc:
        state.messages.error(f"{source}: query not applied: {describe(exc)}")
        return False
    with state.change(f"load query {Path(source).name}"):
        if not state.select(e):
            return False
        _set_query(state, e, q)
    if run:  # on a thread for a large library, like Enter (query.run_soon); a script waits for it
        state.run_query_soon()
    return True


def _set_query(state: BrowserState, e: int, q: Query) -> None:
    """Make the checked query ``q`` (on entry ``e``, the selected clip) the current one."""
    ss = state.session
    ss.query_entry, ss.query_clip = e, state.library.entry_path(e)
    ss.key_poses = [KeyPose(list(p)) for p in q.key_poses]
    ss.method = q.method if q.method in METHODS else DEFAULT_METHOD
    ss.auto_delta = ss.paper_delta = None
    delta = q.delta
    if slider_scales(ss.method):  # no delta: automatic thresholds x radius_scale, the slider set by the run
        ss.robust_delta, ss.radius_scale = delta, float(q.radius_scale or 1.0)
        if delta is not None:
            ss.delta = delta
    else:
        ss.robust_delta, ss.radius_scale = None, 1.0
        if delta is None:  # the schema's default: from the query's own poses (the core's default_delta)
            delta = suggest_delta_from_poses(pose_centres(state)) or ss.delta
        ss.delta = delta
    allf = [f for p in q.key_poses for f in p]
    clock = state.playback.clock
    # The saved range exactly; none when the file has none: the selection is the query's frame range
    # (clips.query_frame_range), so a range made up here would run another query than the CLI on the file.
    if q.frame_range is not None:
        state.set_selection(*q.frame_range)
    else:
        state.set_selection(None)
    if allf:
        clock.seek(allf[0])
    state.results.clear()
    state.evaluation.pr_curve = None
    state.dirty = True


# -- autosave ----------------------------------------------------------------------------------


def autosave(state: BrowserState, force: bool = False) -> None:
    """Write the current query (plus library folder) atomically when it changed."""
    path = state.autosave_path
    if not (state.dirty or force) or path is None:
        return
    state.dirty = False
    data_dir = state.library.data_dir
    data = dict(query_dict(state), data_dir=str(data_dir) if data_dir else None)
    data["selection"] = data.get("frame_range")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(data, indent=2))
        os.replace(tmp, path)
    except (OSError, TypeError, ValueError) as exc:
        state.messages.warn(f"autosave failed: {describe(exc)}")


def restore_autosave(state: BrowserState) -> bool:
    """Bring back the last session's query when it belongs to the open library; checked like a query file."""
    p = state.autosave_path
    if p is None or not p.is_file() or state.library.index is None:
        return False
    try:
        d = read_json_object(p)
    except MocapError as exc:
        state.messages.warn(f"autosave not restored: {describe(exc)}")
        return False
    if d.get("data_dir") != str(state.library.data_dir) or not d.get("clip") or not d.get("key_poses"):
        return False
    q = {k: v for k, v in d.items() if k in QUERY_FIELDS}
    if q.get("frame_range") is None and d.get("selection"):
        q["frame_range"] = d["selection"]
    ok = apply_query(state, q, run=False, source=str(p))
    if ok:
        state.history.clear()  # the restored query is where this session's history starts
        state.messages.info("restored the last session's query (autosave)")
    else:
        state.messages.warn("autosave not restored (see the message before); the query is empty")
    return ok
