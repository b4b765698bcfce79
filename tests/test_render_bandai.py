"""Bandai Namco skeletons: a BVH ROOT (a floor reference) above the pelvis is not drawn or followed."""

from pathlib import Path

import numpy as np
import pytest

from app.render import synthetic as syn
from app.render.skeleton import Skeleton

BANDAI = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "bandai1" / "bvh"
CLIP = BANDAI / "dataset-1_walk_normal_001.bvh"


def ancestors(parents, j):
    out, j = [], int(parents[j])
    while j >= 0:
        out.append(j)
        j = int(parents[j])
    return out


def test_joints_above_the_root_are_not_drawn():
    """A synthetic skeleton hung under a reference joint: with root=1 that joint and its bone go."""
    parents = np.r_[-1, np.asarray(syn.PARENTS) + 1]      # new joint 0 above the old root
    parents[1] = 0
    rest = np.r_[[[0.0, 0.0, 0.0]], syn.REST + [3.0, 0.0, 0.0]]
    whole = Skeleton.build(parents, None, rest)
    body = Skeleton.build(parents, None, rest, root=1)
    assert len(whole.bones) == len(body.bones) + 1
    assert 0 not in body.bones and 0 not in body.joints and body.root == 1
    assert set(body.body) == set(range(1, len(parents)))


@pytest.mark.gl
@pytest.mark.shared_data
@pytest.mark.skipif(not CLIP.is_file(), reason="../shared/data/bandai1 not present")
def test_bandai_frame_draws_the_body_only_and_frames_it():
    from mocapsphere_core.motion import load_motion

    from app.render.headless import render_frame
    from app.render.tracks import Track

    motion = load_motion(CLIP)
    root = int(motion.roles.root)
    parents = motion.bvh.hierarchy.parents
    above = ancestors(parents, root)
    assert above, "the Bandai pelvis hangs under a reference ROOT"
    tr = Track.from_motion(motion)
    assert tr.root == root
    assert not np.isin(tr.skeleton.bones, above).any()
    assert not np.isin(tr.skeleton.joints, above).any()
    # the pelvis walks away from the reference joint by frame 30; the camera must follow it
    assert np.linalg.norm(tr.positions[30, root, [0, 2]] - tr.positions[30, above[-1], [0, 2]]) > 0.5

    size = (400, 300)
    img = np.asarray(render_frame(tr, 30, size)).astype(int)
    chroma = np.abs(img - img.mean(-1, keepdims=True)).sum(-1)
    ys, xs = np.nonzero(chroma > 40)                       # the blue figure; ground and shadow are grey
    assert len(xs) > 500
    x0, x1, y0, y1 = xs.min(), xs.max(), ys.min(), ys.max()
    assert x0 > 5 and y0 > 5 and x1 < size[0] - 5 and y1 < size[1] - 5, (x0, x1, y0, y1)
    assert 0.5 * size[1] < y1 - y0 < 0.98 * size[1], (y0, y1)   # a standing figure fills its view
    assert x1 - x0 < 0.6 * size[0]                               # no long bone to the floor origin
    assert abs((x0 + x1) / 2 - size[0] / 2) < 0.2 * size[0]      # centred on the pelvis
