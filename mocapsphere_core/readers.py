"""Reading any motion file MocapSphere supports into a :class:`~.bvh.BvhMotion`.

``.bvh`` and ``.amc`` (with its ``.asf``), each optionally gzip-compressed (``.bvh.gz``); the
format comes from the name (:func:`.discover.motion_format`). AMC files find their skeleton by
:func:`find_asf`. Decompression is capped so a small hostile ``.gz`` cannot fill memory.
"""

from __future__ import annotations

import zlib
from pathlib import Path

from .asf import AsfSkeleton, parse_asf, read_asf_amc
from .bvh import BvhMotion, parse_bvh
from .discover import motion_format
from .errors import MocapError

#: largest decompressed size of one ``.gz`` file (1 GiB: a BVH of two hours of 120 Hz capture)
MAX_DECOMPRESSED = 1 << 30


def read_file_bytes(path: str | Path) -> bytearray:
    """The file's bytes as stored (no decompression), through ``safe_io.read_bytes``: FIFOs,
    devices and folders are refused without blocking, a file that cannot fit in memory before
    it is read."""
    from .safe_io import read_bytes

    return read_bytes(path, "motion file", memory_factor=2.0)[0]


def decompressed(raw: bytes | bytearray, path: str | Path) -> bytes | bytearray:
    """``raw`` itself, or its gzip content when the name ends in ``.gz``."""
    if not str(path).lower().endswith(".gz"):
        return raw
    if not raw.startswith(b"\x1f\x8b"):
        raise MocapError("named .gz but not gzip data", path)
    inflater = zlib.decompressobj(16 + zlib.MAX_WBITS)
    try:
        out = inflater.decompress(raw, MAX_DECOMPRESSED)
        if inflater.unconsumed_tail:
            raise MocapError(f"decompresses to more than {MAX_DECOMPRESSED >> 20} MiB", path)
        out += inflater.flush()
    except zlib.error as exc:
        raise MocapError(f"corrupt gzip data ({exc})", path) from None
    if not inflater.eof:
        raise MocapError("truncated gzip data", path)
    return out


def find_asf(amc: str | Path, explicit: str | Path | None = None) -> Path:
    """The skeleton of an AMC file: ``SS.asf`` beside ``SS_TT.amc``, else the only ``.asf`` in
    its folder, else ``explicit`` (``--asf FILE``). Names match without regard to case."""
    amc = Path(amc)
    name = amc.name.lower().removesuffix(".gz").removesuffix(".amc")
    subject = name.split("_", 1)[0]
    try:
        listing = sorted(p for p in amc.parent.iterdir() if p.name.lower().endswith((".asf", ".asf.gz")))
    except OSError:
        listing = []
    for candidate in listing:
        if candidate.name.lower().removesuffix(".gz").removesuffix(".asf") in (subject, name):
            return candidate
    if len(listing) == 1:
        return listing[0]
    if explicit:
        return Path(explicit)
    found = f"{len(listing)} .asf files there" if listing else "no .asf file there"
    raise MocapError(f"no skeleton for this AMC: looked for {subject}.asf beside it ({found}); "
                     "pass --asf FILE", amc)


_ASF_CACHE: dict[tuple[str, int, int], AsfSkeleton] = {}


def load_asf(path: str | Path) -> AsfSkeleton:
    """A parsed ASF, cached per process by path, size and mtime (one subject, many trials)."""
    path = Path(path)
    try:
        info = path.stat()
    except OSError as exc:
        raise MocapError(f"cannot read skeleton: {exc.strerror or exc}", path) from None
    key = (str(path.resolve()), info.st_size, info.st_mtime_ns)
    if key not in _ASF_CACHE:
        _ASF_CACHE[key] = parse_asf(bytes(decompressed(read_file_bytes(path), path)), path)
    return _ASF_CACHE[key]


def read_motion_file(path: str | Path, *, frame_time: float | None = None, asf: str | Path | None = None,
                     allow_truncated: bool = False) -> tuple[bytes | bytearray, BvhMotion]:
    """Read one motion file.

    Args:
        frame_time: seconds per frame overriding the file's (BVH) or the 120 Hz default (AMC).
        asf: the ``--asf`` skeleton, used when the AMC's folder does not settle it.
    Returns:
        the file's bytes as stored (for hashing) and the parsed motion.
    """
    fmt = motion_format(path)
    raw = read_file_bytes(path)
    data = decompressed(raw, path)
    if fmt == "amc":
        skeleton = load_asf(find_asf(path, asf))
        return raw, read_asf_amc(bytes(data), skeleton, str(path), frame_time=frame_time)  # AMC: small
    if fmt == "bvh" or fmt is None:  # unknown names are tried as BVH (a query's clip, say)
        return raw, parse_bvh(data, path, frame_time=frame_time, allow_truncated=allow_truncated)
    raise MocapError(f"format {fmt!r} not supported", path)
