"""UMI's relative actions and poses (formats.actions): closed forms and round trips."""

import numpy as np
import pytest

from touchwild.formats.actions import (
    ACTION_DIM,
    apply_action,
    axis_angle_to_quat_xyzw,
    lead_chunk,
    mat_to_pose,
    mat_to_quat_xyzw,
    pose_to_mat,
    quat_xyzw_to_mat,
    rebase_action,
    relative_action,
    relative_pose,
    rot6d_to_mat,
)


def test_relative_action_closed_form_and_round_trip():
    pose = np.array([0.1, -0.2, 0.3, 0.0, 0.0, 0.0, 1.0])
    assert np.allclose(relative_action(pose, pose, 0.05), [0, 0, 0, 1, 0, 0, 0, 1, 0, 0.05])
    s = np.sqrt(0.5)  # 90 degrees about z, 1 cm forward along the reference's x
    target = np.array([0.11, -0.2, 0.3, 0.0, 0.0, s, s])
    assert np.allclose(relative_action(pose, target, 0.0), [0.01, 0, 0, 0, 1, 0, -1, 0, 0, 0], atol=1e-12)
    rng = np.random.default_rng(0)
    for _ in range(5):
        a, b = (np.concatenate([rng.normal(size=3), q / np.linalg.norm(q)]) for q in rng.normal(size=(2, 4)))
        out, width = apply_action(a, relative_action(a, b, 0.02))
        assert width == 0.02 and np.allclose(out[:3], b[:3])
        assert np.isclose(abs(np.dot(out[3:], b[3:])), 1.0)
    with pytest.raises(ValueError, match="10 finite floats"):
        apply_action(pose, np.zeros(7))


def test_relative_pose_is_the_action_without_its_width():
    rng = np.random.default_rng(1)
    a, b = (np.concatenate([rng.normal(size=3), q / np.linalg.norm(q)]) for q in rng.normal(size=(2, 4)))
    assert relative_pose(a, b).shape == (ACTION_DIM - 1,)
    np.testing.assert_array_equal(relative_action(a, b, 0.03), np.append(relative_pose(a, b), 0.03))


def test_rotation_helpers_invert_each_other():
    rng = np.random.default_rng(2)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    q = q if q[3] >= 0 else -q
    m = quat_xyzw_to_mat(q)
    np.testing.assert_allclose(mat_to_quat_xyzw(m), q, atol=1e-12)
    np.testing.assert_allclose(rot6d_to_mat(np.concatenate([m[:, 0], m[:, 1]])), m, atol=1e-12)
    pose = np.concatenate([rng.normal(size=3), q])
    np.testing.assert_allclose(mat_to_pose(pose_to_mat(pose)), pose, atol=1e-12)


def test_rebase_action_keeps_the_target_and_the_width():
    rng = np.random.default_rng(3)
    anchor, target, reference = (
        np.concatenate([rng.normal(size=3), q / np.linalg.norm(q)]) for q in rng.normal(size=(3, 4))
    )
    action = relative_action(anchor, target, 0.04)
    np.testing.assert_allclose(rebase_action(anchor, action, anchor), action, atol=1e-12)  # identity
    rebased = rebase_action(anchor, action, reference)
    assert rebased.shape == (ACTION_DIM,) and rebased[9] == 0.04
    assert not np.allclose(rebased, action)  # another reference, another action
    (want, want_w), (got, got_w) = apply_action(anchor, action), apply_action(reference, rebased)
    assert got_w == want_w
    np.testing.assert_allclose(pose_to_mat(got), pose_to_mat(want), atol=1e-12)
    with pytest.raises(ValueError, match="10 finite floats"):
        rebase_action(anchor, np.zeros(9), reference)


def _rodrigues(rotvec: np.ndarray) -> np.ndarray:
    """Rotation matrix of an axis-angle vector by Rodrigues' formula (the closed form to check against)."""
    angle = np.linalg.norm(rotvec)
    if angle == 0:
        return np.eye(3)
    k = rotvec / angle
    cross = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * cross + (1 - np.cos(angle)) * cross @ cross


def test_axis_angle_to_quaternion_closed_forms_and_rodrigues():
    s = np.sqrt(0.5)
    np.testing.assert_allclose(axis_angle_to_quat_xyzw([0, 0, np.pi / 2]), [0, 0, s, s], atol=1e-15)
    np.testing.assert_array_equal(axis_angle_to_quat_xyzw([0, 0, 0]), [0, 0, 0, 1])
    np.testing.assert_allclose(axis_angle_to_quat_xyzw([1e-10, 0, 0]), [5e-11, 0, 0, 1], rtol=1e-12)
    # 1.5 pi about x is -0.5 pi about x: w >= 0 as mat_to_quat_xyzw gives
    np.testing.assert_allclose(axis_angle_to_quat_xyzw([1.5 * np.pi, 0, 0]), [-s, 0, 0, s], atol=1e-15)
    rng = np.random.default_rng(4)
    rotvecs = rng.normal(size=(20, 3)) * 1.5  # (20, 3)
    quats = axis_angle_to_quat_xyzw(rotvecs)  # (20, 4), batched
    for rotvec, quat in zip(rotvecs, quats):
        np.testing.assert_allclose(quat_xyzw_to_mat(quat), _rodrigues(rotvec), atol=1e-12)
        np.testing.assert_allclose(quat, mat_to_quat_xyzw(_rodrigues(rotvec)), atol=1e-12)


def test_lead_chunk_reads_each_row_that_far_ahead_and_holds_the_last():
    chunk = np.arange(4 * ACTION_DIM, dtype=float).reshape(4, ACTION_DIM)  # row j = 10 j + column
    np.testing.assert_array_equal(lead_chunk(chunk, 0.0), chunk)
    np.testing.assert_array_equal(lead_chunk(chunk, 1.0), chunk[[1, 2, 3, 3]])
    np.testing.assert_allclose(lead_chunk(chunk, 0.25)[:, 0], [2.5, 12.5, 22.5, 30.0])
    np.testing.assert_allclose(lead_chunk(chunk, 2.5)[:, 0], [25.0, 30.0, 30.0, 30.0])
    with pytest.raises(ValueError, match="rows >= 0"):
        lead_chunk(chunk, -0.5)
