"""Start the real browser window under Xvfb (starting Xvfb when DISPLAY is unset), drive it with a
script (and xdotool when installed), take a screenshot. Used by tests/test_app_window.py and by hand:

    python tests/window_smoke.py DATA_DIR OUT.png
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SCRIPT = [
    {"select": "bvh/07_01.bvh"},
    {"range": [1, 140]},
    {"frames": 5},
    {"seek": 26}, {"mark": None}, {"seek": 68}, {"mark": None},
    {"seek": 88}, {"mark": None}, {"seek": 129}, {"mark": None},
    {"delta": 0.6},
    {"run_query": None},
    {"frames": 40},
]


def start_xvfb(display: str | None = None) -> tuple[subprocess.Popen, str]:
    """A private Xvfb (1280x800x24) on a free display that Xvfb picks itself (``-displayfd``), so
    parallel sessions never share one. Returns (process, ":N")."""
    if not shutil.which("Xvfb"):
        raise RuntimeError("Xvfb not installed (apt-get install xvfb xauth)")
    read, write = os.pipe()
    # -noreset: without it the server resets when its last client closes, and a second window opened
    # right after (the browser benchmark runs two sessions) can find no display during the reset.
    args = ["Xvfb", "-displayfd", str(write), "-screen", "0", "1280x800x24", "-nolisten", "tcp", "-noreset"]
    if display:
        args.insert(1, display)
    proc = subprocess.Popen(args, pass_fds=(write,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write)
    with os.fdopen(read) as fh:
        number = fh.readline().strip()
    if not number:
        proc.kill()
        raise RuntimeError("Xvfb did not start")
    return proc, f":{number}"


def _session(script: list, cache: str | None) -> tuple[subprocess.Popen | None, dict, str]:
    """What a browser subprocess needs: a display (a private Xvfb when DISPLAY is unset), a cache
    folder, and the script written to a temporary JSON file. Returns (xvfb or None, env, script path)."""
    env = dict(os.environ)
    xvfb = None
    if not env.get("DISPLAY"):
        xvfb, env["DISPLAY"] = start_xvfb()
    env["MOCAPSPHERE_CACHE"] = cache or tempfile.mkdtemp(prefix="mocapsphere-cache-")
    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as fh:
        json.dump(script, fh)
    return xvfb, env, fh.name


def run(data_dir: str, out_png: str, cache: str | None = None, timeout: float = 240) -> subprocess.CompletedProcess:
    return run_script(data_dir, SCRIPT, out_png, cache, timeout, frames=10)


def run_script(data_dir: str, script: list, out_png: str, cache: str | None = None,
               timeout: float = 240, frames: int = 5) -> subprocess.CompletedProcess:
    """The window on ``data_dir`` running ``script`` (a list of actions), then a screenshot."""
    xvfb, env, path = _session(script, cache)
    try:
        return subprocess.run([sys.executable, "-m", "app", data_dir, "--script", path, "--screenshot", out_png,
                               "--frames", str(frames), "--no-restore"], env=env, capture_output=True, text=True,
                              timeout=timeout)
    finally:
        os.unlink(path)
        if xvfb is not None:
            xvfb.terminate()
            xvfb.wait(10)


def run_with_xdotool(data_dir: str, out_png: str, cache: str | None = None, timeout: float = 240) -> tuple[int, str]:
    """Run the scripted session, then leave the window open until xdotool presses Ctrl+Q in it.

    Returns (exit status, stderr). The script takes the screenshot and then waits "forever", so only
    the real key press through X can end the process: proof that input reaches the window.
    """
    xvfb, env, script = _session(SCRIPT + [{"screenshot": out_png}, {"frames": 10 ** 7}], cache)
    proc = subprocess.Popen([sys.executable, "-m", "app", data_dir, "--script", script, "--no-restore"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        t0 = time.time()
        while not Path(out_png).exists() and proc.poll() is None and time.time() - t0 < timeout:
            time.sleep(0.2)
        time.sleep(0.5)
        for _attempt in range(3):  # a busy machine may drop the first press before the window maps
            found = subprocess.run(["xdotool", "search", "--name", "MocapSphere browser"], env=env,
                                   capture_output=True, text=True, timeout=20).stdout.split()
            if found:  # no window manager: give the window the keyboard focus ourselves
                subprocess.run(["xdotool", "windowfocus", "--sync", found[0]], env=env, timeout=20)
            subprocess.run(["xdotool", "mousemove", "640", "300"], env=env, timeout=20)
            time.sleep(1.0)  # let the window take the focus-in before the keys arrive
            subprocess.run(["xdotool", "key", "--delay", "80", "ctrl+q"], env=env, timeout=20)
            try:
                _, err = proc.communicate(timeout=20)
                break
            except subprocess.TimeoutExpired:
                continue
        else:
            proc.kill()
            _, err = proc.communicate()
            return -9, err
        return proc.returncode, err
    finally:
        os.unlink(script)
        if proc.poll() is None:
            proc.kill()
        if xvfb is not None:
            xvfb.terminate()
            xvfb.wait(10)


if __name__ == "__main__":
    r = run(sys.argv[1], sys.argv[2])
    print(r.stdout, r.stderr, sep="\n")
    sys.exit(r.returncode)
