"""GLSL programs loaded at run time from ``shaders/``, shipped as the data package ``mocapsphere_shaders``.

A missing file or a compiler/linker failure raises :class:`ShaderError`, which names the
file and carries the GLSL compiler's own message.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import moderngl

def _installed_shaders() -> Path:
    """The GLSL folder: the ``mocapsphere_shaders`` data package (the top-level ``shaders/``,
    installed by the wheel and mapped by editable installs), else the source tree's."""
    try:
        from importlib import resources

        folder = resources.files("mocapsphere_shaders")
        if isinstance(folder, Path) and (folder / "figure.vert").is_file():
            return folder
    except (ImportError, TypeError):  # not installed: running from a source checkout
        pass
    return Path(__file__).resolve().parents[2] / "shaders"


SHADER_DIR = Path(os.environ.get("MOCAPSPHERE_SHADERS") or _installed_shaders())


class ShaderError(Exception):
    """A shader file is missing, unreadable, or fails to compile or link."""

    def __init__(self, path: str | Path, message: str):
        self.path = str(path)
        self.message = message.strip()
        super().__init__(f"{self.path}: {self.message}")


def read_shader(name: str, shader_dir: str | Path | None = None) -> tuple[Path, str]:
    """Return ``(path, source)`` of shader file ``name``; raise ShaderError if absent."""
    path = Path(shader_dir or SHADER_DIR) / name
    try:
        return path, path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ShaderError(path, f"cannot read shader file ({exc.strerror or exc})") from None


def load_program(
    ctx: moderngl.Context, vertex: str, fragment: str, shader_dir: str | Path | None = None
) -> moderngl.Program:
    """Compile and link ``vertex`` + ``fragment`` (file names in the shader folder)."""
    vpath, vsrc = read_shader(vertex, shader_dir)
    fpath, fsrc = read_shader(fragment, shader_dir)
    try:
        return ctx.program(vertex_shader=vsrc, fragment_shader=fsrc)
    except moderngl.Error as exc:
        raise _shader_error(str(exc), vpath, fpath) from None


def _shader_error(message: str, vpath: Path, fpath: Path) -> ShaderError:
    # moderngl reports "GLSL Compiler failed\n\nvertex_shader\n====\n<log>"; keep only the log
    # and name the file of the stage that failed.
    log = re.sub(r"^GLSL (Compiler|Linker) failed\s*", "", message)
    log = re.sub(r"^\w+\n=+\n", "", log).strip()
    for stage, path in (("vertex_shader", vpath), ("fragment_shader", fpath)):
        if stage in message:
            return ShaderError(path, f"GLSL compile error:\n{log}{_quote_lines(log, path)}")
    return ShaderError(f"{vpath} + {fpath.name}", f"GLSL link error:\n{log}")


def _quote_lines(log: str, path: Path) -> str:
    """The source lines a Mesa-style log (``0:LINE(COL): error``) points at, for context."""
    try:
        src = path.read_text(encoding="utf-8").splitlines()
    except OSError:
        return ""
    quoted = []
    for n in sorted({int(m) for m in re.findall(r"^\d+:(\d+)\(", log, re.M)})[:5]:
        if 1 <= n <= len(src):
            quoted.append(f"  line {n}: {src[n - 1].strip()}")
    return ("\n" + "\n".join(quoted)) if quoted else ""
