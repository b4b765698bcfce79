"""The one way this package opens, reads and writes user-named files, and prints their names.

Why one module: every hang (a FIFO opened for reading waits for a writer forever), every unbounded
read (``/dev/zero``), every raw ``OSError`` traceback and every name that breaks a terminal line came
from a different call site doing its own ``open``. Here:

- :func:`open_regular` opens with ``O_NONBLOCK`` (a FIFO opens at once instead of blocking) and
  refuses anything ``fstat`` does not call a regular file, on the open handle (no check-then-open race);
- :func:`read_bytes` / :func:`read_text` / :func:`load_json` cap the size read;
- :func:`load_json` refuses nesting deeper than a limit *before* parsing (no ``RecursionError``)
  and integers with more digits than a limit (Python's int-string limit is a ``ValueError``);
- :func:`write_output` writes a user-named output (``--json``, sweep CSVs, query files) through a
  temporary and a rename, after refusing a target that is not a regular file (writing into a FIFO
  blocks until a reader appears; into a device or folder makes no sense);
- :func:`os_reason` turns an ``OSError`` into a short reason ("broken symlink", "symlink loop",
  "file name too long", "no space left on /mnt (needed ~12 MB)", "read-only file system");
- :func:`printable` escapes undecodable bytes and control characters in any printed name, so a
  file name can neither raise ``UnicodeEncodeError`` nor fake extra output lines.
"""

from __future__ import annotations

import errno
import json
import os
import re
import stat
from pathlib import Path

import numpy as np

from .errors import MocapError
from .printable import printable  # noqa: F401 - re-exported: safe_io.printable is the documented name

JSON_LIMIT = 64 << 20          # query files, skeleton tables: real ones are a few KB
MANIFEST_LIMIT = 1 << 30       # a manifest names every motion: ~250 bytes each
CSV_LIMIT = 256 << 20          # labels
JSON_MAX_DEPTH = 64            # real files nest 4 deep
JSON_MAX_DIGITS = 40           # beyond any frame number or size; Python refuses > 4300 anyway
NAME_MAX = 255                 # bytes per path component (ext4, xfs, tmpfs, btrfs)
_READ_BLOCK = 64 << 20


# --- diagnosing OSErrors ---------------------------------------------------------------------------

def _mount_point(path: Path) -> Path:
    """The mount point holding ``path`` (the highest ancestor on the same device)."""
    path = Path(os.path.abspath(path))
    while not path.exists() and path != path.parent:
        path = path.parent
    try:
        dev = path.stat().st_dev
        while path != path.parent and path.parent.stat().st_dev == dev:
            path = path.parent
    except OSError:
        pass
    return path


def free_bytes(folder: str | Path) -> int | None:
    """Bytes an unprivileged writer may still use below ``folder`` (None when unknown)."""
    try:
        info = os.statvfs(folder)
    except OSError:
        return None
    return info.f_bavail * info.f_frsize


def no_space_reason(folder: str | Path, needed: int | None) -> str:
    """``no space left on /mount (needed ~N MB, M MB free)``."""
    free = free_bytes(folder)
    parts = []
    if needed is not None:
        parts.append(f"needed ~{max(1, round(needed / 1e6))} MB")
    if free is not None:
        parts.append(f"{free / 1e6:.0f} MB free")
    more = f" ({', '.join(parts)})" if parts else ""
    return f"no space left on {printable(_mount_point(Path(folder)))}{more}"


def os_reason(exc: BaseException, path: str | Path | None = None, *, needed: int | None = None) -> str:
    """A one-line reason for ``exc``: names the case a user can act on."""
    code = getattr(exc, "errno", None)
    target = path if path is not None else getattr(exc, "filename", None)
    if code == errno.ENOENT and target is not None and os.path.islink(target):
        try:
            dest = os.readlink(target)
        except OSError:
            dest = "?"
        return f"broken symlink (points to {printable(dest)}, which does not exist)"
    if code == errno.ELOOP:
        return "symlink loop (the link points back at itself)"
    if code == errno.ENAMETOOLONG:
        return f"file name too long (at most {NAME_MAX} bytes per name)"
    if code in (errno.ENOSPC, errno.EDQUOT):
        return no_space_reason(Path(target).parent if target is not None else ".", needed)
    if code == errno.EROFS:
        return "read-only file system"
    if code in (errno.EACCES, errno.EPERM):
        return "permission denied"
    if code == errno.ENOENT:
        return "no such file or folder"
    if code == errno.ENOTDIR:
        return "a part of the path is not a folder"
    if code == errno.EISDIR:
        return "is a folder"
    if code == errno.EEXIST:
        return "already exists"
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror[0].lower() + exc.strerror[1:]
    text = str(exc) or type(exc).__name__
    if re.search(r"\d+ requested and \d+ written", text):  # numpy's short write: a full disk
        return no_space_reason(Path(target).parent if target is not None else ".", needed)
    return text


def os_error(exc: BaseException, path: str | Path | None = None, what: str = "", *,
             needed: int | None = None) -> MocapError:
    """``exc`` as a :class:`MocapError` naming ``path`` (``what``: "cannot read query", ...)."""
    target = path if path is not None else getattr(exc, "filename", None)
    reason = os_reason(exc, target, needed=needed)
    return MocapError(f"{what}: {reason}" if what else reason, target)


def check_name(path: str | Path) -> None:
    """Raise a MocapError when a component of ``path`` is longer than the file system allows."""
    for part in Path(path).parts:
        size = len(os.fsencode(part))
        if size > NAME_MAX:
            raise MocapError(f"file name too long ({size} bytes, at most {NAME_MAX} per name)", path)


def probe_file(path: str | Path) -> str | None:
    """None when ``path`` names an existing regular file, else why not (never raises)."""
    try:
        check_name(path)
        info = os.stat(path)
    except MocapError as exc:
        return exc.reason
    except (OSError, ValueError) as exc:  # ValueError: an embedded NUL byte
        return os_reason(exc, path)
    if not stat.S_ISREG(info.st_mode):
        return f"is {_kind(info.st_mode)}, not a regular file"
    return None


# --- writing ------------------------------------------------------------------------------------

def write_output(path: str | Path, data: str | bytes, what: str = "output file") -> None:
    """Write ``data`` (text as UTF-8) to ``path``: refused unless ``path`` is missing or a regular file
    (through symlinks), written to a temporary beside it and renamed over it, so no reader ever sees
    half a file and a failed write leaves the previous file and no temporary.

    Raises:
        MocapError: ``"cannot write <what>: is a FIFO, not a regular file"``, "no such file or folder"
        (the folder is missing), "no space left on ...", "permission denied", ...
    """
    check_name(path)
    path = Path(path)
    try:
        target = Path(os.path.realpath(path)) if os.path.islink(path) else path
        info = os.stat(target)
    except FileNotFoundError:
        info = None
    except (OSError, ValueError) as exc:
        raise os_error(exc, path, f"cannot write {what}") from None
    if info is not None and not stat.S_ISREG(info.st_mode):
        raise MocapError(f"cannot write {what}: is {_kind(info.st_mode)}, not a regular file", path)
    raw = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "xb") as handle:
            handle.write(raw)
        os.replace(tmp, target)
    except OSError as exc:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise os_error(exc, path, f"cannot write {what}", needed=len(raw)) from None


# --- opening and reading ------------------------------------------------------------------------

def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    return "not a plain file"


def open_regular(path: str | Path, what: str = "file") -> tuple[int, os.stat_result]:
    """Open ``path`` read-only without ever blocking; return ``(fd, fstat)`` of a regular file.

    Raises:
        MocapError: ``"cannot read <what>: is a FIFO, not a regular file"``, "broken symlink", ...
    """
    check_name(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise os_error(exc, path, f"cannot read {what}") from None
    info = os.fstat(fd)
    if not stat.S_ISREG(info.st_mode):
        os.close(fd)
        raise MocapError(f"cannot read {what}: is {_kind(info.st_mode)}, not a regular file", path)
    return fd, info


def _size_text(size: float) -> str:
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("KB", 1e3)):
        if size >= scale:
            return f"{size / scale:.1f} {unit}"
    return f"{int(size)} bytes"


def available_memory() -> int | None:
    """Bytes of memory this process could still allocate: MemAvailable, or the address-space
    limit when lower (None when neither is known)."""
    avail = None
    try:
        with open("/proc/meminfo", "rb") as fh:
            for line in fh:
                if line.startswith(b"MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError, IndexError):
        pass
    try:
        import resource
        soft = resource.getrlimit(resource.RLIMIT_AS)[0]
        if soft != resource.RLIM_INFINITY:
            avail = soft if avail is None else min(avail, soft)
    except (ImportError, OSError, ValueError):
        pass
    return avail


def check_memory(needed: int, path, what: str) -> None:
    """Raise a one-line MocapError when ``needed`` bytes cannot fit in the memory left."""
    avail = available_memory()
    if avail is not None and needed > avail:
        raise MocapError(f"{what} needs ~{_size_text(needed)} of memory, only {_size_text(avail)} is "
                         f"available", path)


def read_bytes(path: str | Path, what: str = "file", limit: int | None = None, *,
               memory_factor: float = 0.0, reject_nul: str | None = None) -> tuple[bytearray, os.stat_result]:
    """The contents of a regular file, read in blocks into one buffer (no second copy).

    Args:
        limit: refuse files larger than this many bytes (checked on the size and while reading,
            since ``/proc`` files and growing files report sizes they do not keep).
        memory_factor: refuse a file when ``memory_factor x size`` exceeds the memory available
            (what its reader will allocate in all, the buffer included).
        reject_nul: the reason to raise at the first block holding a NUL byte (binary data, or a
            sparse file whose gigabytes of zeros are not worth reading); None reads NULs too.
    """
    fd, info = open_regular(path, what)
    with os.fdopen(fd, "rb", buffering=0) as handle:
        size = info.st_size
        if limit is not None and size > limit:
            raise MocapError(f"{what} is {_size_text(size)}, more than the {_size_text(limit)} limit", path)
        if memory_factor:
            check_memory(int(memory_factor * size), path, f"reading this {_size_text(size)} {what}")
        try:
            # The first block is checked before the whole buffer is allocated: a sparse file of
            # zeros is refused after 1 MB, not after gigabytes.
            first = handle.read(min(size + 1, 1 << 20) if size else 1 << 16) or b""
            if reject_nul and b"\x00" in first:
                raise MocapError(reject_nul, path)
            buf = bytearray(max(size + 1, len(first)))  # a spare byte: growth since fstat fills it
            buf[:len(first)] = first
            filled = len(first)
            view = memoryview(buf)
            try:
                while True:
                    if filled == len(buf):
                        if limit is not None and filled > limit:
                            raise MocapError(f"{what} is more than the {_size_text(limit)} limit", path)
                        view.release()
                        buf.extend(bytes(min(max(len(buf), 1 << 16), _READ_BLOCK)))
                        view = memoryview(buf)
                    got = handle.readinto(view[filled:filled + _READ_BLOCK])
                    if not got:
                        break
                    if reject_nul and buf.find(b"\x00", filled, filled + got) >= 0:
                        raise MocapError(reject_nul, path)
                    filled += got
            finally:
                view.release()
        except OSError as exc:
            raise os_error(exc, path, f"cannot read {what}") from None
        if limit is not None and filled > limit:
            raise MocapError(f"{what} is more than the {_size_text(limit)} limit", path)
    del buf[filled:]
    return buf, info


def read_text(path: str | Path, what: str = "file", limit: int | None = JSON_LIMIT) -> str:
    """A regular file's UTF-8 text (a leading BOM dropped); MocapError naming the line otherwise."""
    raw, _ = read_bytes(path, what, limit)
    return decode_utf8(raw, path)


def decode_utf8(raw: bytes | bytearray, path) -> str:
    if raw.startswith(b"\xef\xbb\xbf"):
        raw = raw[3:]
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise MocapError(f"invalid UTF-8 (byte 0x{raw[exc.start]:02x})", path, line) from None


# --- JSON --------------------------------------------------------------------------------------

_ESCAPE = re.compile(rb"\\.", re.DOTALL)
_SPECIAL = np.zeros(256, dtype=bool)
_SPECIAL[[ord('"'), ord("["), ord("]"), ord("{"), ord("}")]] = True
_STEP = np.zeros(256, dtype=np.int8)
_STEP[[ord("["), ord("{")]] = 1
_STEP[[ord("]"), ord("}")]] = -1


def json_depth(raw: bytes | bytearray | str) -> int:
    """How deep the arrays and objects of JSON text nest (brackets inside strings ignored).

    Vectorised: escapes are dropped, then only quotes and brackets are looked at; a bracket counts
    when an even number of quotes precede it."""
    if isinstance(raw, str):
        raw = raw.encode("utf-8", "surrogatepass")
    if b"\\" in raw:
        raw = _ESCAPE.sub(b"", raw)
    codes = np.frombuffer(raw, dtype=np.uint8)
    where = np.flatnonzero(_SPECIAL[codes])
    if where.size == 0:
        return 0
    chars = codes[where]
    quote = chars == ord('"')
    outside = (np.cumsum(quote, dtype=np.int64) & 1) == 0
    steps = np.where(outside & ~quote, _STEP[chars], 0).astype(np.int32)
    return int(np.cumsum(steps, dtype=np.int64).max(initial=0))


class _LongInt(Exception):
    pass


def _parse_int(text: str) -> int:
    if len(text.lstrip("-")) > JSON_MAX_DIGITS:
        raise _LongInt(len(text.lstrip("-")))
    return int(text)


def parse_json(text: str | bytes | bytearray, path=None, *, max_depth: int = JSON_MAX_DEPTH):
    """``json.loads`` with a nesting limit and a digit limit: every problem is a one-line MocapError."""
    depth = json_depth(text)
    if depth > max_depth:
        raise MocapError(f"JSON nested {depth} levels deep (at most {max_depth})", path)
    if not isinstance(text, str):
        text = decode_utf8(text, path)
    try:
        return json.loads(text, parse_int=_parse_int)
    except _LongInt as exc:
        raise MocapError(f"an integer with {exc.args[0]} digits (at most {JSON_MAX_DIGITS})", path) from None
    except json.JSONDecodeError as exc:
        raise MocapError(f"malformed JSON: {exc.msg} (column {exc.colno})", path, exc.lineno) from None
    except (RecursionError, ValueError) as exc:  # belt and braces: the depth check should prevent these
        raise MocapError(f"malformed JSON: {type(exc).__name__}", path) from None


def load_json(path: str | Path, what: str = "JSON file", limit: int = JSON_LIMIT,
              max_depth: int = JSON_MAX_DEPTH):
    """Read and parse a JSON file through :func:`read_bytes` and :func:`parse_json`."""
    raw, _ = read_bytes(path, what, limit)
    return parse_json(raw, path, max_depth=max_depth)


# --- numpy arrays --------------------------------------------------------------------------------

def load_npy(path: str | Path, *, mmap: bool = True, what: str = "array file") -> np.ndarray:
    """``np.load`` of a regular ``.npy`` file, never pickles, never blocks on a FIFO.

    The file is opened (non-blocking) and checked first; a memory map then opens
    ``/proc/self/fd/N``, the very file checked, so nothing can be swapped in between."""
    fd, _ = open_regular(path, what)
    try:
        if mmap:
            proc = f"/proc/self/fd/{fd}"
            return np.load(proc if os.path.exists(proc) else path, mmap_mode="r", allow_pickle=False)
        with os.fdopen(os.dup(fd), "rb") as handle:
            return np.load(handle, allow_pickle=False)
    finally:
        os.close(fd)


# --- writing ---------------------------------------------------------------------------------------

def open_lock_file(path: Path) -> int:
    """Open (creating) a lock file read-write without following a symlink or blocking; refuse a
    folder, FIFO or device in its place. Returns the fd."""
    flags = os.O_RDWR | os.O_CREAT | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_NOFOLLOW", 0)
    try:
        fd = os.open(path, flags, 0o644)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise MocapError("is a symlink, not a lock file: remove it", path) from None
        if exc.errno == errno.EISDIR:
            raise MocapError("is a folder, not a lock file: remove it", path) from None
        raise os_error(exc, path, "cannot create the lock file") from None
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        raise MocapError(f"is {_kind(mode)}, not a lock file: remove it", path)
    return fd
