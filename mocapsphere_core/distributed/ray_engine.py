"""The Ray engine: indexing as Ray tasks, and queries through one stateful actor per shard.

The only module of the package that imports Ray, and only when called (``--engine ray``): the
single-process path never loads it. Without Ray installed every entry point raises one
``MocapError`` saying how to install it.

Indexing (:class:`RayEngine`): the files still to read are cut into batches (``BATCH_FILES`` files,
large files first); each batch is one Ray task running the one-process reader ``index._extract`` on
files read where they are (a shared filesystem on a real cluster). Its frame arrays stay in the
object store; the driver sees only the entries, assigns motions to shards, and one Ray task per
changed shard writes it (:func:`shards.build_sharded_index` writes the catalogue last). A task
whose worker dies is retried by Ray, and a lost array object is recomputed from its task.

Queries: :class:`RayLibrary` starts one :class:`ShardActor` per shard. An actor loads its shard
(memory-mapped, checksums verified against the catalogue) and runs the one-process matcher on it,
keeping the result, so a new delta or radius scale is a threshold pass on every actor; the driver
merges the per-shard ranked lists exactly (:mod:`.merge`). An actor that dies (or was restarted and
lost its kept distances) is replaced by a new actor that repeats the query, up to ``retries`` times;
after that the query fails with one line naming the shard. A partial result is never returned.
"""

from __future__ import annotations

import logging
import os
import resource
import time
import uuid
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from ..errors import MocapError
from . import RAY_INSTALL_HINT
from .shard_query import clip_owner, clip_payload, merge_answers, ranked_rows, run_on_shard
from .shards import ShardInfo, load_catalogue, load_shard, load_shard_at

if TYPE_CHECKING:
    from ..methods.base import CoverResult

#: Files per indexing task: enough to amortise a task's ~ms overhead, small enough to balance.
BATCH_FILES = 8
#: Seconds one actor call may take before it counts as failed (a hung worker never hangs a query).
CALL_TIMEOUT = 600.0


def import_ray():
    """The ``ray`` module, or a one-line MocapError saying how to install it."""
    try:
        import ray
    except ImportError:
        raise MocapError(RAY_INSTALL_HINT) from None
    return ray


class RayCluster:
    """Connect to a Ray cluster for the ``with`` block: ``address`` (``auto``, ``ray://host:port``,
    ``host:port``), else a local one of ``num_cpus`` CPUs started here and shut down at the end."""

    def __init__(self, address: str | None = None, num_cpus: int | None = None):
        self.address = address
        self.num_cpus = num_cpus
        self.owned = False

    def __enter__(self):
        ray = import_ray()
        if not ray.is_initialized():
            kwargs = dict(log_to_driver=False, include_dashboard=False, logging_level=logging.WARNING)
            if self.address:
                _check_reachable(self.address)
                kwargs["address"] = self.address
            else:
                kwargs["num_cpus"] = self.num_cpus
            try:
                ray.init(**kwargs)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                raise MocapError(f"cannot start or reach the Ray cluster: {exc}".splitlines()[0],
                                 self.address) from None
            self.owned = True
        return self

    def __exit__(self, *exc):
        if self.owned:
            import_ray().shutdown()
            self.owned = False


def _check_reachable(address: str, timeout: float = 5.0) -> None:
    """A one-line MocapError unless ``host:port`` (or ``ray://host:port``) accepts a TCP connection
    within ``timeout`` s: Ray itself keeps retrying an unreachable address for minutes."""
    import socket

    target = address.split("://", 1)[-1]
    host, _, port = target.rpartition(":")
    if not host or not port.isdigit():
        return  # "auto" and other forms: left to Ray
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as exc:
        raise MocapError(f"cannot reach the Ray cluster at {address}: {exc.strerror or exc}") from None


# -- indexing ---------------------------------------------------------------------------------------

_REMOTE: dict = {}


def _remote(kind: str):
    """The Ray tasks of indexing (defined once, on first use): ``extract`` reads one batch of files and
    returns ``(per-file metadata, per-file frame arrays)`` as two objects, so the driver fetches only
    the first; ``write`` writes one shard, fetching its members' arrays from the object store."""
    if not _REMOTE:
        ray = import_ray()

        @ray.remote(num_returns=2, max_retries=3)
        def extract_batch(tasks):
            from ..index import _extract

            items = [_extract(task) for task in tasks]
            return [(rel, fields, error) for rel, fields, _, error in items], [arrays for _, _, arrays, _ in items]

        @ray.remote(max_retries=2)
        def write_shard_task(out, name, data_dir, settings, members):
            from .shards import write_shard

            refs = list({src[1] for _, src in members if src[0] == "ray"})
            fetched = dict(zip(refs, ray.get(refs)))
            members = [(e, ("arrays", fetched[src[1]][src[2]]) if src[0] == "ray" else src) for e, src in members]
            return write_shard(out, name, data_dir, settings, members)

        _REMOTE.update(extract=extract_batch, write=write_shard_task)
    return _REMOTE[kind]


class RayEngine:
    """The engine of :func:`shards.build_sharded_index` on a Ray cluster: files read by Ray tasks
    (``batch_files`` per task, large files first), their frame arrays left in the cluster's object
    store (source ``("ray", ref, position)``) and read there by one shard-writing task per changed
    shard. The driver holds only the entries. ``cluster`` is entered only when there is work."""

    def __init__(self, cluster: RayCluster | None = None, batch_files: int = BATCH_FILES):
        self.cluster = cluster
        self.batch_files = max(1, batch_files)

    def _start(self):
        if self.cluster is not None:
            self.cluster.__enter__()
        return import_ray()

    def extract(self, tasks, progress, done, total) -> dict:
        if not tasks:
            return {}
        ray = self._start()
        remote = _remote("extract")
        tasks = sorted(tasks, key=lambda t: -_size(t[0]))  # large files first: no long tail
        pending = {}
        for i in range(0, len(tasks), self.batch_files):
            batch = tasks[i:i + self.batch_files]
            meta, arrays = remote.remote(batch)
            pending[meta] = (batch, arrays)
        results = {}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                batch, arrays = pending.pop(ref)
                try:
                    items = ray.get(ref)
                except ray.exceptions.RayError as exc:  # retries spent: these files failed, others go on
                    items = [(rel, None, f"{path}: Ray task failed: {type(exc).__name__}") for path, rel, _ in batch]
                for pos, (rel, fields, error) in enumerate(items):
                    results[rel] = (fields, ("ray", arrays, pos)) if error is None else (None, error)
                    done += 1
                    if progress is not None:
                        progress(done, total, rel)
        return results

    def write_shards(self, jobs: list[tuple]) -> list:
        if not jobs:
            return []
        ray = self._start()
        remote = _remote("write")
        refs = [remote.remote(*job) for job in jobs]
        infos = []
        for ref, job in zip(refs, jobs):
            try:
                infos.append(ray.get(ref))
            except ray.exceptions.RayTaskError as exc:
                cause = getattr(exc, "cause", None)
                reason = cause.reason if isinstance(cause, MocapError) else f"{type(cause).__name__}: {cause}"
                raise MocapError(f"shard {job[1]}: writing failed: {reason}".splitlines()[0]) from None
            except ray.exceptions.RayError as exc:
                raise MocapError(f"shard {job[1]}: writing failed ({type(exc).__name__}); the previous "
                                 "index is intact") from None
        return infos


def _size(path: str) -> int:
    try:
        return os.stat(path).st_size
    except OSError:
        return 0


def build_with_ray(data_dir, out=None, *, address=None, num_cpus=None, **kwargs):
    """``mocapsphere index DATA --engine ray``: :func:`shards.build_sharded_index` on a Ray cluster
    (started, or connected to, only when a file must be read or a shard written)."""
    from .shards import build_sharded_index

    import_ray()  # fail in one line before anything is read when Ray is missing
    cluster = RayCluster(address, num_cpus)
    try:
        return build_sharded_index(data_dir, out, engine=RayEngine(cluster), **kwargs)
    finally:
        cluster.__exit__(None, None, None)


# -- queries ----------------------------------------------------------------------------------------

class ShardActor:
    """One shard's state on a Ray worker: the shard index (memory-mapped) and the last query's result
    (its per-frame distances), so a new delta is a threshold pass. Wrapped by ``ray.remote``."""

    def __init__(self, root: str, shard: dict):
        info = ShardInfo(**shard)  # the version the driver opened, checksum included
        self.name = info.name
        self.index = load_shard_at(root, info)
        self.query_id: str | None = None
        self.result: CoverResult | None = None
        # method -> seconds of its last call's own work (benchmarks: cluster overhead)
        self.seconds: dict[str, float] = {}

    def pid(self) -> int:
        return os.getpid()

    def clip_payload(self, query: dict, source: str | None) -> dict:
        """The query clip's arrays from this shard's rows (the driver asks the shard holding it)."""
        from ..query import Query

        return clip_payload(self.index, Query.from_dict(query, source=source))

    def start(self, query_id: str, query: dict, source: str | None, payload: dict) -> dict:
        """Run the query on this shard with the shipped clip and keep its result (the previous one
        is dropped: one query's distances per actor bound its memory)."""
        from ..query import Query

        began = time.perf_counter()
        self.result, self.query_id = None, None
        self.result = run_on_shard(self.index, Query.from_dict(query, source=source), payload)
        self.query_id = query_id
        self.seconds["start"] = time.perf_counter() - began
        r = self.result
        return {"motions": len(self.index.entries), "delta": r.delta, "auto_delta": r.auto_delta, "poses": r.poses,
                "ranked_by": r.ranked_by}

    def answer(self, query_id: str, delta):
        """``(header, [(rank key, row)])`` of the kept result at ``delta``; None when this actor does
        not hold that query (it was restarted, or another query replaced it)."""
        if self.query_id != query_id or self.result is None:
            return None
        began = time.perf_counter()
        answer = ranked_rows(self.result, delta)
        self.seconds["answer"] = time.perf_counter() - began
        return answer

    def last_seconds(self) -> dict:
        return dict(self.seconds)

    def matches(self, query_id: str, delta):
        """``[(rank key, Match fields)]`` of the kept result at ``delta`` (unrounded), or None."""
        from dataclasses import asdict

        if self.query_id != query_id or self.result is None:
            return None
        matches = self.result.at_delta(delta)
        return [(key, asdict(m)) for key, m in zip(self.result.sort_keys(matches), matches)]

    def labels_for(self, query_id: str, path: str, delta):
        """``(frames,)`` int16 cover labels of the motion ``path`` at ``delta``, or None."""
        if self.query_id != query_id or self.result is None:
            return None
        entry = cast(int, self.index.find(path))  # the driver asks the shard that holds the path
        return self.result.labels_for(entry, delta)

    def peak_rss_mb(self) -> float:
        """This worker process's peak resident memory (MiB)."""
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


class RayLibrary:
    """A sharded index served by one actor per shard. Use inside a :class:`RayCluster`.

    Args:
        path: the sharded index folder (or its library folder).
        retries: new actors tried per shard and call after an actor failure.
        timeout: seconds an actor call may take.
    """

    def __init__(self, path, *, retries: int = 1, timeout: float = CALL_TIMEOUT):
        self.ray = import_ray()
        self.catalogue = load_catalogue(path)
        if not self.catalogue.shards:
            raise MocapError("the sharded index has no motions", self.catalogue.path)
        # A bad shard is named here, before any actor starts; the entries find the query clip's shard.
        self.shards = [load_shard(self.catalogue, shard, verify=False) for shard in self.catalogue.shards]
        self.retries = retries
        self.timeout = timeout
        # Replacement is ours (a new actor repeats the query), not Ray's; SPREAD puts the actors on
        # as many nodes as there are, so the shards' pages and the work are spread too.
        self._actor_class = self.ray.remote(max_restarts=0, max_task_retries=0,
                                            scheduling_strategy="SPREAD")(ShardActor)
        self.names = [s.name for s in self.catalogue.shards]
        self.actors = [self._new_actor(n) for n in self.names]
        # (query id, query dict, source, clip features ref) to repeat on a new actor
        self._query: tuple[str, dict, str | None, Any] | None = None

    @property
    def data_dir(self) -> Path:
        return self.catalogue.data_dir

    def _new_actor(self, name: str):
        shard = next(s for s in self.catalogue.shards if s.name == name)
        return self._actor_class.remote(str(self.catalogue.path), asdict(shard))

    def close(self) -> None:
        for actor in self.actors:
            self.ray.kill(actor)
        self.actors = []

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def pids(self) -> list[int]:
        """The worker process of each shard's actor (tests kill them)."""
        return self._all("pid")

    def peak_rss_mb(self) -> list[float]:
        return self._all("peak_rss_mb")

    def last_seconds(self) -> list[dict]:
        """Per shard, the seconds its actor's last ``start`` and ``answer`` took inside the actor."""
        return self._all("last_seconds")

    def query(self, query) -> "RayResult":
        """Run a checked ``query.Query`` on every shard; the distances stay on the actors."""
        from ..methods import get_method
        from ..query import check_radius_scale

        get_method(query.method, source=query.source)
        check_radius_scale(query.radius_scale, query.method, query.delta,
                           lambda reason: MocapError(reason, path=query.source))
        # The clip's arrays once, as one process sees them: the rows of the shard holding the clip
        # (asked of its actor, which has verified them), else read from the clip file here.
        owner = clip_owner(self.shards, query)
        if owner is None:
            payload = clip_payload(self.shards[0], query)
        else:
            ref = self.actors[owner].clip_payload.remote(query.to_dict(), query.source)
            payload = self._get(owner, ref, "clip_payload", (query.to_dict(), query.source))
        self._query = (uuid.uuid4().hex, query.to_dict(), query.source, self.ray.put(payload))
        summary = self._all("start", *self._query)
        return RayResult(self, self._query[0], summary[0])

    def answer(self, query_id: str, delta) -> dict:
        """The merged JSON result of the kept query at ``delta``."""
        if self._query is None or self._query[0] != query_id:
            raise MocapError("this result belongs to an earlier query: run it again")
        answers = self._all("answer", query_id, delta)
        return merge_answers(answers, self.names)

    def _all(self, method: str, *args) -> list:
        """Call ``method`` on every actor at once; a failed shard is retried on a new actor."""
        refs = [getattr(a, method).remote(*args) for a in self.actors]
        return [self._get(i, ref, method, args) for i, ref in enumerate(refs)]

    def _get(self, i: int, ref, method: str, args):
        ray = self.ray
        failures = []
        for attempt in range(self.retries + 1):
            try:
                value = ray.get(ref, timeout=self.timeout)
                if value is not None or method not in _KEPT:
                    return value
                failures.append("lost its kept query")  # a restarted actor: repeat the query
            except ray.exceptions.RayTaskError as exc:
                cause = getattr(exc, "cause", None)
                if isinstance(cause, MocapError):
                    raise MocapError(f"shard {self.names[i]}: {cause.reason}", cause.path, cause.line) from None
                raise MocapError(f"shard {self.names[i]}: {type(cause).__name__}: {cause}".splitlines()[0]) from None
            except (ray.exceptions.RayActorError, ray.exceptions.WorkerCrashedError,
                    ray.exceptions.ObjectLostError, ray.exceptions.GetTimeoutError) as exc:
                created = _creation_error(exc)
                if created is not None:  # the shard itself is bad: a new actor would fail the same way
                    raise MocapError(created) from None
                failures.append(type(exc).__name__)
            if attempt == self.retries:
                break
            ray.kill(self.actors[i])
            self.actors[i] = self._new_actor(self.names[i])
            if self._query is not None and method in _KEPT:
                ref = self.actors[i].start.remote(*self._query)
                try:
                    ray.get(ref, timeout=self.timeout)
                except ray.exceptions.RayError as exc:
                    failures.append(type(exc).__name__)
                    continue
            ref = getattr(self.actors[i], method).remote(*args)
        raise MocapError(f"shard {self.names[i]}: its actor failed ({', '.join(failures)}) "
                         f"after {self.retries} retr{'y' if self.retries == 1 else 'ies'}; no result returned")


def _creation_error(exc) -> str | None:
    """The MocapError message of an actor that died in its constructor (its shard failed to load,
    e.g. a checksum), from Ray's error text; None for any other death."""
    text = getattr(exc, "error_msg", None) or str(exc)
    if "creation task" not in text:
        return None
    for line in reversed(text.splitlines()):
        if "MocapError: " in line:
            return line.split("MocapError: ", 1)[1].strip()
    return None


#: Actor methods that read the kept query: a None answer means "repeat the query on this actor".
_KEPT = ("answer", "matches", "labels_for")


class RayResult:
    """A query kept on the actors: ``to_json(delta)`` is one threshold pass per actor plus the merge;
    ``at_delta(delta)`` the merged ``Match`` objects (``entry`` numbered as in the whole library,
    sorted by path, as ``shards.load_sharded`` and a one-process index number them), so
    ``query.format_results_table`` prints it as it prints a one-process result."""

    def __init__(self, library: RayLibrary, query_id: str, summary: dict | None = None, index=None):
        self.library = library
        self.query_id = query_id
        summary = summary or {}
        self.delta = cast(float, summary.get("delta"))  # every summary has one (the actors' start)
        self.auto_delta = summary.get("auto_delta")
        self.poses = summary.get("poses")
        self.ranked_by = summary.get("ranked_by", "score")  # every actor's summary has one (start)
        if index is None:  # the whole library's entries, by path
            self.entries = sorted((e for shard in library.shards for e in shard.entries), key=lambda e: e.path)
        else:
            self.entries = list(index.entries)
        self._entry = {e.path: i for i, e in enumerate(self.entries)}

    def _delta(self, delta) -> float:
        from ..cover import check_delta

        return self.delta if delta is None else check_delta(delta)

    def to_json(self, delta=None) -> dict:
        from ..cover import check_delta

        return self.library.answer(self.query_id, None if delta is None else check_delta(delta))

    def at_delta(self, delta=None):
        import heapq
        from operator import itemgetter

        from ..methods import Match

        lib = self.library
        if lib._query is None or lib._query[0] != self.query_id:
            raise MocapError("this result belongs to an earlier query: run it again")
        lists = lib._all("matches", self.query_id, delta)
        out = []
        for _, fields in heapq.merge(*lists, key=itemgetter(0)):
            entry = self._entry.get(fields["file"])
            if entry is None:
                raise MocapError(f"{fields['file']} is in the sharded index but not in this library's index: "
                                 "re-index both", lib.catalogue.path)
            out.append(Match(**{**fields, "entry": entry}))
        return out


class BrowserResult(RayResult):
    """A :class:`RayResult` with the one-process result interface the browser reads: ``at_delta``
    (``Match`` objects whose ``entry`` numbers are those of the caller's own index of the same
    library), ``labels_for(entry, delta)``, ``starts``, ``delta``, ``auto_delta``, ``poses``."""

    def __init__(self, library: RayLibrary, query_id: str, summary: dict, index):
        super().__init__(library, query_id, summary, index)
        self.index = index
        self.starts = index.starts
        self._owner = {e.path: k for k, shard in enumerate(library.shards) for e in shard.entries}

    def labels_for(self, entry_index: int, delta=None):
        path = self.index.entries[entry_index].path
        k = self._owner.get(path)
        if k is None:
            raise MocapError(f"{path} is not in the sharded index", self.library.catalogue.path)
        lib = self.library
        ref = lib.actors[k].labels_for.remote(self.query_id, path, delta)
        return lib._get(k, ref, "labels_for", (self.query_id, path, delta))


def browser_query_function(address: str | None, sharded_path):
    """A ``run_query(index, query, clip_features=None)`` for the browser's ``--ray ADDR``: queries go
    to the actors of the sharded index at ``sharded_path`` on the cluster at ``address`` (``local``:
    start one here); the cluster connection and the actors live until the process exits."""
    import atexit

    cluster = RayCluster(None if address in (None, "", "local") else address)
    state = {}

    def run(index, query, *, clip_features=None):
        if "library" not in state:
            cluster.__enter__()
            atexit.register(cluster.__exit__, None, None, None)
            state["library"] = RayLibrary(sharded_path)
            if state["library"].catalogue.data_dir.resolve() != index.data_dir.resolve():
                raise MocapError(f"the sharded index is of {state['library'].catalogue.data_dir}, "
                                 f"not of {index.data_dir}", sharded_path)
        library = state["library"]
        result = library.query(query)
        summary = {"delta": result.delta, "auto_delta": result.auto_delta, "poses": result.poses,
                   "ranked_by": result.ranked_by}
        return BrowserResult(library, result.query_id, summary, index)

    return run
