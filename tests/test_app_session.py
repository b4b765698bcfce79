"""The query session alone: no index, no GL, no BrowserState."""

from __future__ import annotations

from app.state.keyposes import KeyPose
from app.state.session import QuerySession


def test_a_session_is_its_own_data_and_copies_are_independent():
    s = QuerySession(key_poses=[KeyPose([5, 9]), KeyPose([18])], query_entry=2, query_clip="bvh/07_01.bvh")
    assert s.owner(9) == 0 and s.owner(18) == 1 and s.owner(3) is None
    assert s.key_frames() == [(5, 1), (9, 1), (18, 2)]
    c = s.copy()
    c.key_poses[0].frames.append(11)
    assert s.key_poses[0].frames == [5, 9] and c != s
    c.key_poses[0].frames.pop()
    c.auto_delta = 3.0  # derived: not part of what makes two sessions differ
    assert c == s
    assert s.summary() == "2 key poses on bvh/07_01.bvh" and QuerySession().summary() == "no key poses"


def test_the_threshold_is_the_methods_parameter():
    s = QuerySession(method="robust")
    assert s.threshold_kind() == "scale" and s.threshold_value() == 1.0 and s.file_fields() == {}
    s.radius_scale = 1.5
    assert s.threshold_value() == 1.5 and s.file_fields() == {"radius_scale": 1.5}
    s.auto_delta, s.delta = 2.0, 3.0  # after a run: the scale is delta over the automatic value
    assert s.threshold_value() == 1.5
    s.robust_delta = 0.8  # a query file's fixed threshold
    assert s.threshold_kind() == "delta" and s.file_fields() == {"delta": 0.8}
    p = QuerySession(method="paper", delta=0.3)
    assert p.threshold_kind() == "delta" and p.threshold_value() == 0.3 and p.file_fields() == {"delta": 0.3}
