"""kinematics: vectorised FK against a scipy Rotation reference on random synthetic skeletons
(random rotation orders, channel subsets, positions on non-root joints, several roots)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import synthetic as syn
from mocapsphere_core.bvh import parse_bvh
from mocapsphere_core.kinematics import (axis_rotations, end_site_positions, euler_matrices,
                                         forward_kinematics, world_positions)

ORDERS = ["".join(p) for p in itertools.permutations("XYZ")]


def reference_fk(bvh):
    """World rotations ``(frames, joints)`` of scipy Rotations and positions ``(frames, joints, 3)``,
    joint by joint: local rotation = Rotation.from_euler(ORDER, angles, degrees=True) (uppercase:
    intrinsic, in the listed channel order)."""
    hier = bvh.hierarchy
    frames = bvh.num_frames
    rots, pos = [], np.zeros((frames, hier.num_joints, 3))
    for j in range(hier.num_joints):
        start = hier.channel_starts[j]
        order, angles = "", []
        local_t = np.tile(hier.offsets[j], (frames, 1))
        for k, chan in enumerate(hier.channels[j]):
            if chan.endswith("rotation"):
                order += chan[0]
                angles.append(bvh.motion[:, start + k])
            else:
                local_t[:, "XYZ".index(chan[0])] = bvh.motion[:, start + k]
        local_r = (Rotation.from_euler(order, np.stack(angles, axis=1), degrees=True) if order
                   else Rotation.identity(frames))
        p = hier.parents[j]
        if p < 0:
            rots.append(local_r)
            pos[:, j] = local_t
        else:
            rots.append(rots[p] * local_r)
            pos[:, j] = pos[:, p] + rots[p].apply(local_t)
    return rots, pos


def random_skeleton(rng, joints=14, roots=1):
    """A random tree: each joint a random parent among earlier ones, random channel subsets."""
    nodes = []
    for i in range(joints):
        chans = []
        count = int(rng.integers(0, 4))
        axes = list(rng.permutation(list("XYZ")))[:count]
        chans = [a + "rotation" for a in axes]
        if i < roots or rng.random() < 0.3:  # position channels on roots and on some other joints
            pos_axes = [a for a in "XYZ" if i < roots or rng.random() < 0.6] or ["Y"]
            for a in pos_axes:
                chans.insert(int(rng.integers(0, len(chans) + 1)), a + "position")
        offset = rng.uniform(-5, 5, 3)
        nodes.append(syn.joint(f"j{i}", offset, tuple(chans),
                               end_site=rng.uniform(-2, 2, 3) if rng.random() < 0.3 else None))
        if i >= roots:
            nodes[int(rng.integers(0, i))].children.append(nodes[-1])
    return nodes[:roots]


@pytest.mark.parametrize("seed", range(8))
def test_fk_matches_scipy_on_random_skeletons(seed):
    rng = np.random.default_rng(seed)
    roots = random_skeleton(rng, joints=int(rng.integers(5, 25)), roots=1 + seed % 3)
    motion = syn.random_motion(roots, 37, rng)
    bvh = parse_bvh(syn.write_bvh(roots, motion, number_format="%r"))
    ref_r, ref_p = reference_fk(bvh)
    rotations, positions = forward_kinematics(bvh)
    assert positions.shape == (37, bvh.hierarchy.num_joints, 3) and positions.dtype == np.float64
    np.testing.assert_allclose(positions, ref_p, atol=1e-9)
    for j, r in enumerate(ref_r):
        np.testing.assert_allclose(rotations[:, j], r.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(world_positions(bvh), ref_p, atol=1e-9)


@pytest.mark.parametrize("order", ORDERS)
def test_every_rotation_order_is_intrinsic_in_listed_order(order):
    rng = np.random.default_rng(ORDERS.index(order))
    tip = syn.joint("tip", (0, 0, 0), (), end_site=(0, 1, 0))
    arm = syn.joint("arm", (1.0, 2.0, 3.0), tuple(a + "rotation" for a in order), [tip])
    root = syn.joint("root", (0, 0, 0), syn.POS + tuple(a + "rotation" for a in order[::-1]), [arm])
    motion = syn.random_motion(root, 50, rng)
    bvh = parse_bvh(syn.write_bvh(root, motion, number_format="%r"))
    _, ref_p = reference_fk(bvh)
    np.testing.assert_allclose(world_positions(bvh), ref_p, atol=1e-9)
    np.testing.assert_allclose(euler_matrices(bvh, 1),
                               Rotation.from_euler(order, motion[:, 6:9], degrees=True).as_matrix(), atol=1e-12)


def test_known_answer_root_turned_about_z():
    child = syn.joint("child", (1, 0, 0), syn.ROT_ZYX)
    root = syn.joint("root", (0, 0, 0), syn.ROOT6, [child])
    motion = np.array([[5, 0, 0, 90, 0, 0, 0, 0, 0], [0, 0, 0, 0, 90, 0, 0, 0, 0]], dtype=float)
    pos = world_positions(parse_bvh(syn.write_bvh(root, motion)))
    np.testing.assert_allclose(pos[0], [[5, 0, 0], [5, 1, 0]], atol=1e-12)  # Z turn: +X -> +Y
    np.testing.assert_allclose(pos[1], [[0, 0, 0], [0, 0, -1]], atol=1e-12)  # Y turn: +X -> -Z


def test_order_matters_zyx_is_rz_ry_rx():
    child = syn.joint("child", (1, 0, 0), ())
    root = syn.joint("root", (0, 0, 0), syn.ROT_ZYX, [child])
    pos = world_positions(parse_bvh(syn.write_bvh(root, np.array([[90.0, 0.0, 90.0]]))))
    # Rz(90) @ Rx(90) applied to +X: Rx leaves +X alone, Rz takes it to +Y.
    np.testing.assert_allclose(pos[0, 1], [0, 1, 0], atol=1e-12)


def test_position_channels_on_a_child_replace_its_offset_components():
    child = syn.joint("child", (7, 8, 9), ("Yposition", "Zrotation"))
    root = syn.joint("root", (0, 0, 0), ("Xposition", "Zrotation"), [child])
    motion = np.array([[2.0, 90.0, -3.0, 0.0]])
    pos = world_positions(parse_bvh(syn.write_bvh(root, motion)))
    # local translation (7, -3, 9) rotated 90 deg about Z -> (3, 7, 9), plus the root at (2, 0, 0)
    np.testing.assert_allclose(pos[0, 1], [5, 7, 9], atol=1e-12)


def test_joint_subset_and_end_sites_match_reference():
    rng = np.random.default_rng(42)
    roots = random_skeleton(rng, joints=20, roots=2)
    bvh = parse_bvh(syn.write_bvh(roots, syn.random_motion(roots, 11, rng), number_format="%r"))
    ref_r, ref_p = reference_fk(bvh)
    subset = [15, 3, 9]
    np.testing.assert_allclose(world_positions(bvh, subset), ref_p[:, subset], atol=1e-9)
    owners, tips = end_site_positions(bvh)
    ends = bvh.hierarchy.end_sites
    assert owners.tolist() == np.flatnonzero(~np.isnan(ends[:, 0])).tolist()
    for k, j in enumerate(owners):
        np.testing.assert_allclose(tips[:, k], ref_p[:, j] + ref_r[j].apply(ends[j]), atol=1e-9)


def test_axis_rotations_match_scipy():
    angles = np.linspace(-400, 400, 17)
    for axis, name in enumerate("xyz"):
        np.testing.assert_allclose(axis_rotations(axis, angles),
                                   Rotation.from_euler(name, angles[:, None], degrees=True).as_matrix(), atol=1e-12)


@pytest.mark.shared_data
def test_real_cmu_file_matches_scipy(cmu_files):
    from mocapsphere_core.bvh import read_bvh

    bvh = read_bvh(cmu_files[0])
    short = type(bvh)(bvh.path, bvh.hierarchy, bvh.frame_time, bvh.motion[:200])
    np.testing.assert_allclose(world_positions(short), reference_fk(short)[1], atol=1e-8)

