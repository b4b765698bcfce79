"""Headless EGL render tests: pixels of a known synthetic pose, viewports, shaders, sheet."""

import math
import shutil

import numpy as np
import pytest

from app.render import synthetic as syn
from app.render.camera import OrbitCamera
from app.render.context import OffscreenTarget, standalone_context
from app.render.headless import headless_renderer, render_views
from app.render.skeleton_renderer import BACKGROUND, JOINT_RADIUS, Figure, SkeletonRenderer, View
from app.render.shaders import SHADER_DIR, ShaderError, load_program
from app.render.sheet import SheetTile, render_sheet
from app.render.skeleton import Skeleton, normalise, skeleton_color
from app.render.tracks import Track
from app.render.viewports import grid_rects

pytestmark = pytest.mark.gl

BG = np.round(np.array(BACKGROUND) * 255)
SIZE = (320, 240)


@pytest.fixture(scope="module")
def pose():
    """The synthetic standing pose in drawing units and its skeleton."""
    pos = normalise(syn.REST[None])[0]
    return pos, Skeleton.build(syn.PARENTS, syn.SIDE, syn.REST)


def camera_for(pos, rect):
    cam = OrbitCamera(yaw=0.0, pitch=0.0, distance=3.0)
    cam.frame_figure(pos[0], rect[2] / rect[3])
    return cam


def hue_pixels(img, color):
    """How many pixels are saturated and point the way of ``color`` in chroma space."""
    chroma = img - img.mean(-1, keepdims=True)
    want = np.asarray(color) - np.mean(color)
    norm = np.linalg.norm(chroma, axis=-1)
    cos = (chroma @ want) / (norm * np.linalg.norm(want) + 1e-9)
    return int(((norm > 25) & (cos > 0.9)).sum())


def figure_mask(img):
    return np.abs(img.astype(int) - BG).sum(-1) > 30


def test_context_is_gl33_core_and_shaders_link():
    ctx = standalone_context()
    assert ctx.version_code >= 330
    r = SkeletonRenderer(ctx)
    assert r.figure_prog is not None and r.grid_prog is not None


def test_silhouette_bbox_matches_projected_joints(pose):
    pos, sk = pose
    rect = (0, 0, *SIZE)
    cam = camera_for(pos, rect)
    img = np.asarray(render_views([View(rect, cam, [Figure(pos, sk, skeleton_color(0), shadow=False)],
                                        grid=False)], SIZE))
    ys, xs = np.nonzero(figure_mask(img))
    px = cam.project(pos, rect, SIZE[1])
    # Sphere radius in pixels at the figure's distance: f * r / d.
    f = SIZE[1] / 2 / math.tan(cam.fov_y / 2)
    r = f * JOINT_RADIUS / cam.distance
    tol = r + 3
    assert abs(xs.min() - px[:, 0].min()) <= tol and abs(xs.max() - px[:, 0].max()) <= tol
    assert abs(ys.min() - px[:, 1].min()) <= tol and abs(ys.max() - px[:, 1].max()) <= tol


def test_background_bone_and_joint_colours(pose):
    pos, sk = pose
    rect = (0, 0, *SIZE)
    cam = camera_for(pos, rect)
    img = np.asarray(render_views([View(rect, cam, [Figure(pos, sk, skeleton_color(0), shadow=False)],
                                        grid=False)], SIZE)).astype(int)
    assert np.abs(img[2, 2] - BG).max() <= 1 and np.abs(img[-3, -3] - BG).max() <= 1
    px = np.round(cam.project(pos, rect, SIZE[1])).astype(int)

    def at(p):
        return img[p[1], p[0]]

    head = at(px[3])                                # a centre joint: the base blue, lit
    assert head[2] > head[0] + 40 and head[2] > 80
    spine = at(np.round((px[1] + px[2]) / 2).astype(int))
    assert spine[2] > spine[0] + 40
    # Upper arms: left (+1, screen right when facing the camera) lighter than right (-1).
    left_arm = at(np.round((px[7] + px[8]) / 2).astype(int))
    right_arm = at(np.round((px[4] + px[5]) / 2).astype(int))
    assert left_arm.sum() > right_arm.sum() + 60
    # Beside the arm there is background again.
    assert np.abs(at(px[6] + [-15, 0]) - BG).max() <= 1


def test_two_skeletons_land_in_their_own_viewports(pose):
    pos, sk = pose
    size = (400, 200)
    rects = grid_rects(2, size, cols=2, gap=0)
    blue, red = skeleton_color(0), skeleton_color(3)
    views = [View(rects[0], camera_for(pos, rects[0]), [Figure(pos, sk, blue, shadow=False)], grid=False),
             View(rects[1], camera_for(pos, rects[1]), [Figure(pos, sk, red, shadow=False)], grid=False)]
    img = np.asarray(render_views(views, size)).astype(int)
    left, right = img[:, :200], img[:, 200:]
    def bluish(a):
        return ((a[..., 2] - a[..., 0]) > 40).sum()

    def reddish(a):
        return ((a[..., 0] - a[..., 2]) > 40).sum()

    assert bluish(left) > 200 and reddish(left) == 0
    assert reddish(right) > 200 and bluish(right) == 0


def test_grid_and_shadow_drawn_under_figure(pose):
    pos, sk = pose
    rect = (0, 0, *SIZE)
    cam = OrbitCamera(yaw=0.5, pitch=math.radians(25))
    cam.frame_figure(pos[0], SIZE[0] / SIZE[1])
    with_shadow = np.asarray(render_views([View(rect, cam, [Figure(pos, sk, skeleton_color(0))])], SIZE)).astype(int)
    without = np.asarray(render_views([View(rect, cam, [Figure(pos, sk, skeleton_color(0), shadow=False)])],
                                      SIZE)).astype(int)
    darker = (without.sum(-1) - with_shadow.sum(-1)) > 30
    assert darker.sum() > 100                      # the shadow darkens the ground
    bottom = with_shadow[-20:]
    assert np.abs(bottom - BG).sum(-1).max() > 20  # the ground/grid is not plain background


def test_instances_one_row_per_bone_and_joint(pose):
    pos, sk = pose
    figs = [Figure(pos, sk, skeleton_color(i)) for i in range(3)]
    bones, joints = SkeletonRenderer.instances(figs, BACKGROUND)
    assert bones.shape == (3 * len(sk.bones), 12) and joints.shape == (3 * len(sk.joints), 12)


def test_renderer_works_on_the_bound_framebuffer_of_any_context(pose):
    """The browser's path: draw into whatever framebuffer is bound, with several views."""
    pos, sk = pose
    ctx = standalone_context()
    target = OffscreenTarget(ctx, (200, 100), samples=0)
    target.use()
    r = headless_renderer()
    rects = grid_rects(2, (200, 100), cols=2)
    r.draw([View(rc, camera_for(pos, rc), [Figure(pos, sk, skeleton_color(i))]) for i, rc in enumerate(rects)])
    img = target.read()
    target.release()
    assert figure_mask(img[:, :98]).sum() > 50 and figure_mask(img[:, 102:]).sum() > 50


def test_missing_shader_file_names_it(tmp_path):
    with pytest.raises(ShaderError) as exc:
        load_program(standalone_context(), "nope.vert", "figure.frag", tmp_path)
    assert "nope.vert" in str(exc.value)


def test_broken_shader_names_file_and_compiler_message(tmp_path):
    for f in SHADER_DIR.iterdir():
        shutil.copy(f, tmp_path / f.name)
    src = (tmp_path / "figure.frag").read_text()
    (tmp_path / "figure.frag").write_text(src.replace("float diffuse =", "flot diffuse ="))
    with pytest.raises(ShaderError) as exc:
        SkeletonRenderer(standalone_context(), shader_dir=tmp_path)
    msg = str(exc.value)
    assert "figure.frag" in msg and "error" in msg.lower() and "flot" in msg


def test_contact_sheet_one_tile_per_result_not_blank():
    tiles = [SheetTile(Track.from_positions(syn.walk_clip(60), syn.PARENTS, syn.SIDE, color_index=i),
                       (5, 50), f"clip_{i}.bvh  similar  score 0.{i}") for i in range(5)]
    img = np.asarray(render_sheet(tiles, tile_size=(200, 120), cols=3, poses=4, samples=0)).astype(int)
    assert img.shape == (2 * 120 + 4, 3 * 200 + 2 * 4, 3)
    rects = grid_rects(6, (img.shape[1], img.shape[0]), cols=3, gap=4)
    for i, (x, y, w, h) in enumerate(rects):
        tile = img[img.shape[0] - y - h: img.shape[0] - y, x: x + w]
        if i < 5:
            assert tile.std() > 10, f"tile {i} is blank"
            assert hue_pixels(tile, skeleton_color(i)) > 50, f"tile {i} lacks its skeleton colour"
        else:
            assert (tile == 255).all(), "the cell after the last result stays empty"


def test_key_poses_labelled_with_their_pose_number(monkeypatch):
    """Key-pose frames read "P<k>" (frame number small beside it); other poses their frame number."""
    from app.render import headless, labels
    from app.render.filmstrip import filmstrip

    tr = Track.from_positions(syn.walk_clip(60), syn.PARENTS, syn.SIDE)
    rect = (0, 0, 400, 150)
    view, anchors = filmstrip(tr, [0, 10, 20, 30, 40], rect, key_frames=[10, 30])
    written = []
    monkeypatch.setattr(labels, "text", lambda d, xy, s, **kw: written.append((s, kw.get("bold", False))))
    layer, d = labels.overlay(__import__("PIL.Image", fromlist=["Image"]).new("RGB", rect[2:]))
    headless.draw_strip_labels(d, anchors, view.camera, rect, rect[3])
    assert ("P1", True) in written and ("P2", True) in written
    assert {"0", "10", "20", "30", "40"} <= {s for s, _ in written}
    written.clear()
    headless.draw_strip_labels(d, anchors, view.camera, rect, rect[3], poses={30: 1, 10: 3})
    assert [s for s, b in written if b] == ["P3", "P1"]
    assert headless.key_pose_numbers([30, 10, 10]) == {10: 1, 30: 2}


def test_contact_dot_under_the_root(pose):
    """A dark dot on the ground straight below the root, beside the shadow, so height reads."""
    pos, sk = pose
    lifted = pos + [0.0, 0.3, 0.0]                      # jumping: the dot stays on the ground
    rect = (0, 0, *SIZE)
    cam = OrbitCamera(yaw=0.5, pitch=math.radians(25))
    cam.frame_figure(pos[0], SIZE[0] / SIZE[1])
    fig = dict(positions=lifted, skeleton=sk, color=skeleton_color(0), shadow=False)
    rows = SkeletonRenderer.decals(View(rect, cam, [Figure(**fig, contact=True)]))
    assert rows.shape == (1, 12) and np.allclose(rows[0, [0, 1, 2]], [lifted[sk.root, 0], 0, lifted[sk.root, 2]])
    dot = np.asarray(render_views([View(rect, cam, [Figure(**fig, contact=True)])], SIZE)).astype(int)
    none = np.asarray(render_views([View(rect, cam, [Figure(**fig, contact=False)])], SIZE)).astype(int)
    ys, xs = np.nonzero((none.sum(-1) - dot.sum(-1)) > 60)
    assert len(xs) > 10
    (px, py), = cam.project(np.array([[lifted[sk.root, 0], 0.0, lifted[sk.root, 2]]]), rect, SIZE[1])
    assert abs(xs.mean() - px) < 3 and abs(ys.mean() - py) < 3
