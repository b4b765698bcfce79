"""Camera, skeleton and layout maths of the renderer (no GL)."""

import math

import numpy as np

from app.render import synthetic as syn
from app.render.camera import OrbitCamera
from app.render.filmstrip import sample_frames
from app.render.skeleton import Skeleton, heading_rotation, normalise, shade, skeleton_height
from app.render.tracks import Track
from app.render.viewports import frame_motion, grid_rects


def test_target_projects_to_viewport_centre():
    cam = OrbitCamera(target=np.array([1.0, 0.5, -2.0]), yaw=0.7, pitch=0.3, distance=4)
    px = cam.project(cam.target[None], (100, 50, 400, 300), 600)
    assert np.allclose(px, [[300, 600 - 200]], atol=1e-6)


def test_orbit_clamps_pitch_and_zoom_keeps_positive_distance():
    cam = OrbitCamera()
    cam.orbit(0.1, 10.0)
    assert cam.pitch <= math.radians(85) + 1e-9
    cam.zoom(1e-9)
    assert cam.distance > 0


def test_frame_bounds_fits_every_corner():
    cam = OrbitCamera(yaw=0.4, pitch=0.2)
    lo, hi = np.array([-3.0, 0, -0.5]), np.array([3.0, 1.0, 0.5])
    cam.frame_bounds(lo, hi, 2.0, margin=1.0)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    px = cam.project(corners, (0, 0, 200, 100), 100)
    assert px.min() >= -1e-3 and px[:, 0].max() <= 200 + 1e-3 and px[:, 1].max() <= 100 + 1e-3
    # and it is tight: some corner touches an edge
    assert min(px[:, 0].min(), px[:, 1].min(), 200 - px[:, 0].max(), 100 - px[:, 1].max()) < 1.0


def test_follow_root_moves_target_horizontally_only():
    cam = OrbitCamera(target=np.array([0.0, 0.5, 0.0]))
    cam.follow(np.array([2.0, 9.0, 3.0]))
    assert np.allclose(cam.target, [2.0, 0.5, 3.0])


def test_zero_length_bones_are_skipped():
    parents = np.array([-1, 0, 1, 2])
    rest = np.array([[0, 1, 0], [0, 1, 0], [0, 2, 0], [0, 3, 0]], float)  # joint 1 sits on joint 0
    sk = Skeleton.build(parents, None, rest)
    assert sk.bones.tolist() == [[2, 1], [3, 2]]
    assert sk.joints.tolist() == [0, 2, 3]


def test_units_normalised_by_height_cm_and_inches_look_the_same():
    clip = syn.walk_clip(30)
    a = normalise(clip * 100.0)            # centimetres
    b = normalise(clip / 2.54 / 0.45)      # cgspeed "inches/0.45"
    assert np.allclose(a, b, atol=1e-5)
    assert abs(a[..., 1].min()) < 1e-6 and 0.9 < skeleton_height(a) < 1.1


def test_left_lighter_right_darker():
    c = np.array([0.2, 0.4, 0.6])
    left, centre, right = shade(c, np.array([1, 0, -1]))
    assert left.sum() > centre.sum() > right.sum()
    assert np.allclose(centre, c)


def test_heading_rotation_points_travel_along_x():
    clip = normalise(syn.walk_clip(60))     # walks along +Z
    rot = heading_rotation(clip)
    d = rot[-1, 0] - rot[0, 0]
    assert d[0] > 0 and abs(d[2]) < 1e-5


def test_grid_rects_tile_the_frame_top_left_first():
    rects = grid_rects(4, (800, 400), cols=2, gap=0)
    assert rects == [(0, 200, 400, 200), (400, 200, 400, 200), (0, 0, 400, 200), (400, 0, 400, 200)]
    assert len(grid_rects(9, (1280, 800))) == 9


def test_shared_clock_loops_each_segment():
    tr = Track.from_positions(syn.walk_clip(90), syn.PARENTS, syn.SIDE, frame_time=0.1, segment=(10, 19))
    assert [tr.frame_at(t) for t in (0.0, 0.05, 0.1, 0.95, 1.0)] == [10, 10, 11, 19, 10]


def test_sample_frames():
    assert sample_frames(0, 3, 7) == [0, 1, 2, 3]
    s = sample_frames(10, 100, 5)
    assert s[0] == 10 and s[-1] == 100 and len(s) == 5


def test_frame_motion_fits_the_whole_trajectory():
    tr = Track.from_positions(syn.walk_clip(120), syn.PARENTS, syn.SIDE)
    rect = (0, 0, 320, 200)
    cam = frame_motion(tr, rect)
    px = cam.project(tr.positions.reshape(-1, 3), rect, 200)
    assert px.min() >= 0 and px[:, 0].max() <= 320 and px[:, 1].max() <= 200
