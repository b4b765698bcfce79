"""The bundled CMU sample (package data ``mocapsphere_core/sample_data``), found with importlib.resources."""

from __future__ import annotations

import shutil
from importlib import resources
from pathlib import Path

from .errors import MocapError


def sample_dir() -> Path:
    """The sample's folder (twelve ``.bvh.gz`` clips, ``labels.csv``, ``README.md``).

    Installed packages keep it as a real folder; from a zip import it is copied to the cache
    once (indexes never go into it either way: they live in the cache folder).
    """
    data = resources.files("mocapsphere_core") / "sample_data"
    if isinstance(data, Path):
        if not data.is_dir():
            raise MocapError("the bundled sample is missing from this installation", data)
        return data
    from .index import cache_root

    target = cache_root() / "sample"
    if not (target / "labels.csv").is_file():
        _copy_tree(data, target)
    return target


def _copy_tree(source, target: Path) -> None:
    target.mkdir(parents=True, exist_ok=True)
    for item in source.iterdir():
        if item.is_file():
            (target / item.name).write_bytes(item.read_bytes())


def copy_sample(dest: str | Path) -> Path:
    """Copy the sample into ``dest`` (created; existing files with the same names are replaced)."""
    dest = Path(dest)
    try:
        dest.mkdir(parents=True, exist_ok=True)
        for item in sample_dir().iterdir():
            if item.is_file():
                shutil.copyfile(item, dest / item.name)
    except OSError as exc:
        raise MocapError(f"cannot copy the sample: {exc.strerror or exc}", dest) from None
    return dest
