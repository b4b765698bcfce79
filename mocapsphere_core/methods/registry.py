"""The method registry: name -> :class:`Method`. The query schema, the CLI, the app and evaluate
read it; nothing else lists method names.

A method is a function ``run(index, query, clip) -> CoverResult`` (``methods/base.py``) plus what
the callers need to know about it: the frame arrays it reads and how the app's slider maps onto
the query file (``slider``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from ..errors import MocapError

#: What every user of the browser and the CLI gets; the one place that names it.
DEFAULT_METHOD = "robust"

#: slider == "delta": the slider value is the method's threshold itself (query field ``delta``).
#: slider == "scale": the slider scales the method's automatic thresholds (query field
#: ``radius_scale`` = slider / automatic value; ``delta`` then fixes every threshold to one value).
SLIDERS = ("delta", "scale")


@dataclass(frozen=True)
class Method:
    """One retrieval method.

    Attributes:
        name: the query file's ``"method"`` value.
        run: ``run(index, query, clip) -> CoverResult``; ``clip`` is a ``methods.base.QueryClip``.
        arrays: the frame arrays (``frame_arrays.FRAME_ARRAYS`` names) it reads from the index.
        slider: ``"delta"`` or ``"scale"`` (see :data:`SLIDERS`).
        label: a short name for the app's method selector.
        description: one line for help texts.
    """

    name: str
    run: Callable
    arrays: tuple[str, ...]
    slider: str
    label: str
    description: str = ""

    def __post_init__(self):
        if self.slider not in SLIDERS:
            raise ValueError(f"method {self.name!r}: slider must be one of {SLIDERS}")


METHODS: dict[str, Method] = {}


def register_method(method: Method) -> Method:
    """Add ``method`` to :data:`METHODS` (a second method of the same name is an error)."""
    if method.name in METHODS and METHODS[method.name] is not method:
        raise ValueError(f"method {method.name!r} is registered twice")
    METHODS[method.name] = method
    return method


def get_method(name: str, source=None) -> Method:
    """The registered method ``name``; a MocapError naming ``source`` lists the known ones."""
    method = METHODS.get(name) if isinstance(name, str) else None
    if method is None:
        raise MocapError(f"unknown method {name!r}; known: {', '.join(sorted(METHODS))}", path=source)
    return method
