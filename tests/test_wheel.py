"""The wheel a user installs: build it, install it into a fresh venv outside the tree, and from
there render a frame headless, index the bundled sample and open the browser headless with a
screenshot. Offline: the wheel is built without build isolation (setuptools comes with the test
extras) and installed with --no-deps; the fresh venv sees the dependencies of this one through a
path entry (not its .pth files, so this tree's editable install stays invisible to it)."""

from __future__ import annotations

import ast
import json
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tomllib
import zipfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]
pytestmark = [pytest.mark.wheel, pytest.mark.gl]


def _run(args, **kwargs):
    out = subprocess.run(args, capture_output=True, text=True, timeout=600, **kwargs)
    assert out.returncode == 0, f"{args}\n{out.stdout[-2000:]}\n{out.stderr[-3000:]}"
    return out


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    base = tmp_path_factory.mktemp("wheel")
    dist = base / "dist"
    # Build from a copy, so no build/ or egg-info is left in the source tree.
    src = base / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        ".venv", ".git", "build", "dist", "*.egg-info", "__pycache__", ".pytest_cache", ".hypothesis",
        "docs", "bench", "tests", "examples"))
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index",
          "--disable-pip-version-check", "-q", "-w", str(dist), str(src)], cwd=base)
    wheel = next(dist.glob("mocapsphere-*.whl"))
    venv = base / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)])
    py = venv / "bin" / "python"
    _run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "--no-index",
          "--disable-pip-version-check", "-q", str(wheel)], cwd=base)
    site = Path(_run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"]).stdout.strip())
    (site / "_deps_from_test_venv.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["MOCAPSPHERE_CACHE"] = str(base / "cache")
    env.pop("MOCAPSPHERE_SHADERS", None)
    work = base / "elsewhere"
    work.mkdir()
    return {"wheel": wheel, "bin": venv / "bin", "py": py, "env": env, "cwd": work, "site": site}


def test_wheel_holds_shaders_and_sample(installed):
    names = zipfile.ZipFile(installed["wheel"]).namelist()
    assert "mocapsphere_shaders/figure.vert" in names and "mocapsphere_shaders/figure.frag" in names
    assert sum(n.startswith("mocapsphere_core/sample_data/") and n.endswith(".bvh.gz") for n in names) == 12
    assert "mocapsphere_core/sample_data/labels.csv" in names
    meta = next(n for n in names if n.endswith("METADATA"))
    text = zipfile.ZipFile(installed["wheel"]).read(meta).decode()
    requires = re.findall(r"^Requires-Dist: ([A-Za-z0-9_-]+)(.*)$", text, re.M)
    runtime = {name.lower() for name, rest in requires if "extra ==" not in rest}
    assert runtime == {"numpy", "moderngl", "glfw", "imgui-bundle", "pillow"}


def test_installed_code_comes_from_the_venv(installed):
    out = _run([str(installed["py"]), "-c", "import mocapsphere_core, app, mocapsphere_shaders; "
                "print(mocapsphere_core.__file__); print(app.__file__); print(mocapsphere_shaders.__file__)"],
               env=installed["env"], cwd=installed["cwd"])
    for line in out.stdout.split():
        assert line.startswith(str(installed["site"])), line


def test_render_index_and_browser_from_the_installed_wheel(installed):
    env, cwd, bin_ = installed["env"], installed["cwd"], installed["bin"]
    sample = Path(_run([str(bin_ / "mocapsphere"), "sample"], env=env, cwd=cwd).stdout.strip())
    assert sample.is_relative_to(installed["site"])
    out = _run([str(bin_ / "mocapsphere"), "index", str(sample), "--quiet"], env=env, cwd=cwd)
    assert out.stdout.startswith("12 motions, 4099 frames indexed")
    png = cwd / "frame.png"
    _run([str(bin_ / "mocapsphere-render"), "frame", str(sample / "walk_02_01.bvh.gz"), "--frame", "100",
          "--out", str(png), "--size", "320x240"], env=env, cwd=cwd)
    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    assert img.shape == (240, 320, 3) and img.std() > 10
    assert (np.abs(img - [31, 100, 170]).sum(-1) < 120).sum() > 100  # the blue figure is drawn
    script = cwd / "s.json"
    script.write_text(json.dumps([{"select": "walk_02_01.bvh.gz"}, {"suggest_poses": 4}, {"run_query": None},
                                  {"view": "grid"}]))
    shot = cwd / "browser.png"
    out = _run([str(bin_ / "mocapsphere-browser"), "--headless", "--script", str(script), "--screenshot", str(shot),
                "--frames", "10", "--no-restore"], env=env, cwd=cwd)
    assert "ShaderError" not in out.stdout + out.stderr and "unavailable" not in out.stdout + out.stderr
    img = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    assert img.shape == (800, 1280, 3)
    assert img[60:540, 310:910].mean() > 150  # the light 3D scene, not a "3D view unavailable" panel
    assert (np.abs(img[60:540, 310:910] - [31, 100, 170]).sum(-1) < 120).sum() > 500
    assert img[100:400, 10:290].mean() < 90  # the library panel


def test_runtime_dependencies_are_what_runtime_code_imports():
    """Third-party modules imported by mocapsphere_core/ and app/ equal the declared dependencies (plus the
    optional extra "video", imported only inside a try for MP4 export)."""
    dist_name = {"PIL": "pillow", "imgui_bundle": "imgui-bundle", "numpy": "numpy", "moderngl": "moderngl",
                 "glfw": "glfw", "imageio_ffmpeg": "imageio-ffmpeg"}
    local = {"mocapsphere_core", "app", "mocapsphere_shaders"}
    found = set()
    for folder in ("mocapsphere_core", "app"):
        for path in (ROOT / folder).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                    [node.module] if isinstance(node, ast.ImportFrom) and node.module and not node.level else []
                for name in names:
                    top = name.split(".")[0]
                    if top not in sys.stdlib_module_names and top not in local:
                        found.add(dist_name.get(top, top))
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    # Optional extras, imported only where they are used: [video] inside a try, [ray] lazily by
    # mocapsphere_core/distributed/ray_engine.py.
    extras = project["optional-dependencies"]
    declared = project["dependencies"] + extras["video"] + extras["ray"]
    assert found == {re.split(r"[<>=!~ ]", d)[0].lower() for d in declared}
