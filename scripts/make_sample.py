"""Build the bundled sample (mocapsphere_core/sample_data/) from ../shared/data/cmu.

Twelve CMU cgspeed clips chosen so that a first query is interesting (walks, runs, a jump,
dribbles, a dance, a climb), long ones trimmed to a window (frame 0, cgspeed's synthetic T-pose,
is kept in front so the files stay in their dialect), gzip-compressed, renamed ``ACTIVITY_SS_TT``;
``labels.csv``'s ``label`` column is the activity (walk, run, jump, dribble, dance, climb).
Run from the repository root: ``python scripts/make_sample.py``.
"""

from __future__ import annotations

import csv
import gzip
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CMU = ROOT / ".." / "shared" / "data" / "cmu"
OUT = ROOT / "mocapsphere_core" / "sample_data"
# (trial, first frame of the kept window, frames kept or None for all)
CLIPS = [("02_01", 1, None), ("07_01", 1, None), ("03_02", 1, None), ("09_01", 1, None),
         ("09_05", 1, None), ("02_03", 1, None), ("02_04", 1, None), ("06_04", 1, None),
         ("06_02", 1, 400), ("05_02", 300, 480), ("01_02", 1500, 480), ("05_06", 100, 360)]


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    for old in OUT.glob("*.bvh.gz"):
        old.unlink()
    rows = {r["file"]: r for r in csv.DictReader(open(CMU / "labels.csv", newline="", encoding="utf-8"))}
    out_rows, notes = [], []
    for trial, start, count in CLIPS:
        row = rows[f"{trial}.bvh"]
        text = (CMU / "bvh" / f"{trial}.bvh").read_text(encoding="utf-8")
        head, motion = text.split("MOTION\n", 1)
        lines = motion.rstrip("\n").split("\n")
        frame_time, frames = lines[1], lines[2:]
        kept = [frames[0]] + frames[start:start + count if count else None]
        name = f"{row['activity']}_{trial}.bvh.gz"
        body = f"{head}MOTION\nFrames: {len(kept)}\n{frame_time}\n" + "\n".join(kept) + "\n"
        (OUT / name).write_bytes(gzip.compress(body.encode("utf-8"), 9, mtime=0))
        out_rows.append({**row, "file": name, "label": row["activity"]})  # the browser shows `label`
        span = "all frames" if not count and start == 1 else f"frame 0 + frames {start}-{start + len(kept) - 2}"
        notes.append(f"| `{name}` | {trial} | {row['description']} | {span} ({len(kept)} frames) |")
    with open(OUT / "labels.csv", "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(out_rows[0]))
        writer.writeheader()
        writer.writerows(out_rows)
    total = sum(p.stat().st_size for p in OUT.glob("*.bvh.gz"))
    print(f"{len(out_rows)} clips, {total} bytes")
    print("\n".join(notes))


if __name__ == "__main__":
    main()
