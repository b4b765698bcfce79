"""The README's browser screenshots, made headless (EGL) with the real UI and the shared data:

    .venv/bin/python scripts/browser_screenshots.py [OUT_DIR]   (default: docs/)

Writes browser-side-by-side.png, browser-clip-view.png, browser-edit-menu.png, browser-bandai.png.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"


def main(out: Path) -> int:
    os.environ.setdefault("MOCAPSPHERE_CACHE", tempfile.mkdtemp(prefix="mocapsphere-shots-"))
    os.environ.setdefault("MOCAPSPHERE_OUTPUT", tempfile.mkdtemp(prefix="mocapsphere-out-"))
    from PIL import Image

    from app.state import BrowserState
    from app.window import HeadlessBrowser

    s = BrowserState(autosave_path=Path(os.environ["MOCAPSPHERE_CACHE"]) / "autosave.json")
    host = HeadlessBrowser(s, (1280, 800))

    def frames(n):
        for _ in range(n):
            host.frame()

    def shot(name):
        Image.fromarray(host.image()).save(out / name)
        print(out / name)

    s.open_library(DATA / "cmu", wait=True)
    s.select_path("bvh/07_01.bvh")
    s.set_selection(1, 140)
    for f in (26, 68, 88, 129):
        s.mark_new_pose(f)
    s.run_query()
    frames(45)
    shot("browser-side-by-side.png")
    s.open_result(1)
    frames(30)
    shot("browser-clip-view.png")
    # a deletion, then the Edit menu that takes it back
    s.select_path("bvh/07_01.bvh")
    s.delete_pose(1)
    frames(3)
    host.click(58, 10)  # the Edit menu in the menu bar
    frames(2)
    shot("browser-edit-menu.png")
    host.key(__import__("imgui_bundle").imgui.Key.escape)
    s.undo()
    host.move(640, 300)  # away from the menu bar
    s.open_library(DATA / "bandai1", wait=True)
    s.load_query(ROOT / "examples" / "bandai" / "walk.json")
    frames(45)
    shot("browser-bandai.png")
    host.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs"))
