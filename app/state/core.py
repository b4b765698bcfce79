"""The core adapter: the ``mocapsphere_core`` functions the state calls, injected so tests can fake them."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable


@dataclass
class Core:
    """The core functions the state uses; tests swap in fakes."""

    build_index: Callable | None = None
    load_motion: Callable | None = None
    run_query: Callable | None = None
    make_query: Callable | None = None
    load_query: Callable | None = None
    save_query: Callable | None = None

    @classmethod
    def real(cls) -> "Core":
        from mocapsphere_core import index as _index
        from mocapsphere_core import motion as _motion
        from mocapsphere_core import query as _query

        return cls(
            build_index=_index.build_index,
            load_motion=_motion.load_motion,
            run_query=_query.run_query,
            make_query=_query.Query,
            load_query=_query.load_query,
            save_query=_query.save_query,
        )
