"""Retrieval methods behind one interface (see ``registry.py`` for the registry, ``base.py`` for the
result every method returns).

Imports flow one way: ``query`` (schema, ``run_query``) -> ``methods`` -> ``cover``, ``sequence``,
``radii``, ``frame_arrays``. No method imports ``query``.

Adding a method: write ``methods/<name>.py`` with a ``run(index, query, clip)`` returning a
``CoverResult`` subclass, call ``register_method(Method(...))`` there, and import it below.
"""

from .registry import DEFAULT_METHOD, METHODS, SLIDERS, Method, get_method, register_method
from .base import SIMILAR, MAIN_SIMILAR, CoverResult, Match, QueryClip
from . import paper, robust  # noqa: F401,E402  (registers the built-in methods)

__all__ = ["DEFAULT_METHOD", "METHODS", "SLIDERS", "Method", "get_method", "register_method", "SIMILAR",
           "MAIN_SIMILAR", "CoverResult", "Match", "QueryClip"]
