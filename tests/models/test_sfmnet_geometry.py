"""Known-answer, edge-case and gradient tests for the SfM-Net torch geometry."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from sfmbench.geometry.transforms import euler_xyz_to_rotmat
from sfmbench.models.sfmnet import geometry as G
from sfmbench.types import Intrinsics

H, W = 12, 20
INTR = Intrinsics(fx=18.0, fy=17.0, cx=9.3, cy=5.6, width=W, height=H)


def _intr(b=1, dtype=torch.float64):
    return G.normalized_intrinsics_tensor(INTR.to_normalized(), b, dtype=dtype)


def _plane(depth, b=1, dtype=torch.float64):
    return torch.full((b, 1, H, W), float(depth), dtype=dtype)


def _camera_flow(points, rot, trans, intr, pivot=None):
    b = points.shape[0]
    pivot = torch.zeros(b, 3, dtype=points.dtype) if pivot is None else pivot
    moved = G.rigid_transform(points, rot, trans, pivot)
    return G.flow_from_points(moved, points, intr)


def test_backproject_matches_pixel_pinhole():
    depth = torch.rand(2, 1, H, W, dtype=torch.float64) * 5 + 1
    pts = G.backproject(depth, _intr(2))
    u, v = 7, 3
    z = depth[1, 0, v, u].item()
    np.testing.assert_allclose(pts[1, :, v, u].numpy(), [(u - INTR.cx) / INTR.fx * z, (v - INTR.cy) / INTR.fy * z, z], rtol=1e-12)


def test_backproject_paper_defaults():
    intr = G.normalized_intrinsics_tensor(None, 1, dtype=torch.float64)
    pts = G.backproject(_plane(2.0), intr)
    # pixel (x=5, y=6): X = d / f * (x / w - 0.5, y / h - 0.5, f)
    np.testing.assert_allclose(pts[0, :, 6, 5].numpy(), [2.0 * (5 / W - 0.5), 2.0 * (6 / H - 0.5), 2.0], rtol=1e-12)


def test_project_inverts_backproject():
    depth = torch.rand(1, 1, H, W, dtype=torch.float64) + 0.5
    coords, in_front = G.project(G.backproject(depth, _intr()), _intr())
    np.testing.assert_allclose(coords[0].numpy(), G.pixel_grid(H, W, dtype=torch.float64).numpy(), atol=1e-10)
    assert bool(in_front.all())


def test_rescaled_intrinsics_match_intrinsics_scaled():
    small = INTR.scaled(W // 2, H // 2)
    got = G.rescale_normalized_intrinsics(_intr(), (H, W), (H // 2, W // 2))
    np.testing.assert_allclose(got[0].numpy(), small.to_normalized(), rtol=1e-12)


def test_zero_motion_zero_flow_identity_warp():
    points = G.backproject(_plane(3.0), _intr())
    eye = torch.eye(3, dtype=torch.float64).unsqueeze(0)
    flow, coords, w_z, _ = _camera_flow(points, eye, torch.zeros(1, 3, dtype=torch.float64), _intr())
    assert float(flow.abs().max()) < 1e-10 and float(w_z.abs().max()) < 1e-12
    image = torch.rand(1, 3, H, W, dtype=torch.float64)
    warped, valid = G.warp_backward(image, coords)
    np.testing.assert_allclose(warped.numpy(), image.numpy(), atol=1e-10)
    assert bool(valid.all())


@pytest.mark.parametrize("tx,tz", [(0.3, 0.0), (0.0, 0.5), (-0.2, -0.4)])
def test_camera_translation_gives_analytic_plane_flow(tx, tz):
    depth = 4.0
    points = G.backproject(_plane(depth), _intr())
    eye = torch.eye(3, dtype=torch.float64).unsqueeze(0)
    flow, _, w_z, _ = _camera_flow(points, eye, torch.tensor([[tx, 0.0, tz]], dtype=torch.float64), _intr())
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    x_n, y_n = (u - INTR.cx) / INTR.fx, (v - INTR.cy) / INTR.fy
    exp_u = INTR.fx * (x_n * depth + tx) / (depth + tz) + INTR.cx - u
    exp_v = INTR.fy * (y_n * depth) / (depth + tz) + INTR.cy - v
    np.testing.assert_allclose(flow[0, 0].numpy(), exp_u, atol=1e-10)
    np.testing.assert_allclose(flow[0, 1].numpy(), exp_v, atol=1e-10)
    np.testing.assert_allclose(w_z.numpy(), tz, atol=1e-12)


def test_camera_rotation_gives_homography_flow_independent_of_depth():
    sines = torch.tensor([[0.02, -0.05, 0.03]], dtype=torch.float64)
    rot = G.euler_sines_to_rotmat(sines)
    K = INTR.matrix
    R = euler_xyz_to_rotmat(*np.arcsin(sines[0].numpy()))
    np.testing.assert_allclose(rot[0].numpy(), R, atol=1e-12)
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    pix = np.stack([u, v, np.ones_like(u)], -1).reshape(-1, 3).T.astype(float)
    q = K @ R @ np.linalg.inv(K) @ pix
    exp = (q[:2] / q[2]).T.reshape(H, W, 2) - np.stack([u, v], -1)
    for depth in (2.0, 30.0):
        flow, *_ = _camera_flow(G.backproject(_plane(depth), _intr()), rot, torch.zeros(1, 3, dtype=torch.float64), _intr())
        np.testing.assert_allclose(flow[0].permute(1, 2, 0).numpy(), exp, atol=1e-9)


def _objects(b, k):
    """Random float64 points of a scene 2-3 m away (B, 3, H, W) and K object motions: rotations
    (B, K, 3, 3) of small angles, translations (B, K, 3), pivots (B, K, 3)."""
    points = G.backproject(torch.rand(b, 1, H, W, dtype=torch.float64) + 2, _intr(b))
    rot_k = G.euler_sines_to_rotmat(torch.rand(b, k, 3, dtype=torch.float64) * 0.2)
    return points, rot_k, torch.randn(b, k, 3, dtype=torch.float64), torch.randn(b, k, 3, dtype=torch.float64)


def test_zero_object_mask_leaves_camera_only_flow():
    b, k = 2, 3
    points, rot_k, t_k, p_k = _objects(b, k)
    masks = torch.zeros(b, k, H, W, dtype=torch.float64)
    moved = G.apply_object_motions(points, masks, rot_k, t_k, p_k)
    assert torch.equal(moved, points)
    # A full mask of object 0 equals applying that motion directly.
    masks[:, 0] = 1.0
    moved = G.apply_object_motions(points, masks, rot_k, t_k, p_k)
    direct = G.rigid_transform(points, rot_k[:, 0], t_k[:, 0], p_k[:, 0])
    np.testing.assert_allclose(moved.numpy(), direct.numpy(), atol=1e-12)


def test_object_motions_blend_by_their_masks():
    b, k = 2, 2
    points, rot_k, t_k, p_k = _objects(b, k)
    masks = torch.rand(b, k, H, W, dtype=torch.float64)
    # fractional masks: X + sum_k m_k (M_k(X) - X), by hand
    by_hand = points.clone()
    for i in range(k):
        by_hand = by_hand + masks[:, i : i + 1] * (G.rigid_transform(points, rot_k[:, i], t_k[:, i], p_k[:, i]) - points)
    torch.testing.assert_close(G.apply_object_motions(points, masks, rot_k, t_k, p_k), by_hand, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="trans"):
        G.apply_object_motions(points, masks, rot_k, t_k[..., :-1], p_k)
    with pytest.raises(ValueError, match="masks"):
        G.apply_object_motions(points, masks[..., :-1], rot_k, t_k, p_k)
    assert torch.autograd.gradcheck(lambda t, m: G.apply_object_motions(points, m, rot_k, t, p_k),
                                    (t_k.clone().requires_grad_(), masks.clone().requires_grad_()))


def test_rotation_about_pivot_leaves_pivot_fixed():
    pivot = torch.tensor([[0.4, -0.2, 5.0]], dtype=torch.float64)
    rot = G.euler_sines_to_rotmat(torch.tensor([[0.3, -0.4, 0.5]], dtype=torch.float64))
    pts = pivot.view(1, 3, 1, 1).expand(1, 3, 1, 1).clone()
    zero = torch.zeros(1, 3, dtype=torch.float64)
    fixed = G.rigid_transform(pts, rot, zero, pivot)
    np.testing.assert_allclose(fixed[0, :, 0, 0].numpy(), pivot[0].numpy(), atol=1e-12)
    # a translation moves the pivot by exactly t
    t = torch.tensor([[0.1, 0.2, -0.3]], dtype=torch.float64)
    np.testing.assert_allclose(G.rigid_transform(pts, rot, t, pivot)[0, :, 0, 0].numpy(), (pivot + t)[0].numpy(),
                               atol=1e-12)
    # motion_matrix agrees with rigid_transform, and by hand: R (X - p) + p + t
    x = torch.randn(1, 3, 2, 2, dtype=torch.float64)
    mat = G.motion_matrix(rot, t, pivot)
    np.testing.assert_allclose(G.transform_points(mat, x).numpy(), G.rigid_transform(x, rot, t, pivot).numpy(), atol=1e-12)
    np.testing.assert_allclose(mat[0, :3, 3].numpy(), (t[0] - rot[0] @ pivot[0] + pivot[0]).numpy(), atol=1e-12)


@pytest.mark.parametrize("value", [-1.0, 0.0, 1.0, 1.7, -3.0])
def test_sines_at_interval_ends_and_zero(value):
    sines = torch.full((1, 3), value, dtype=torch.float64)
    rot = G.euler_sines_to_rotmat(sines)[0].numpy()
    angle = math.asin(max(-1.0, min(1.0, value)))
    # At |sin| = 1 the cosine is floored at sqrt(COS_SQ_FLOOR) = 1e-6 (finite gradient): R is
    # orthonormal to that order.
    tol = 1e-5
    np.testing.assert_allclose(rot, euler_xyz_to_rotmat(angle, angle, angle), atol=tol)
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=tol)
    assert np.linalg.det(rot) == pytest.approx(1.0, abs=tol)
    if value == 0.0:
        np.testing.assert_allclose(rot, np.eye(3), atol=1e-15)


def test_random_rotations_orthonormal():
    rot = G.euler_sines_to_rotmat(torch.rand(50, 3, dtype=torch.float64) * 2 - 1)
    eye = torch.eye(3, dtype=torch.float64).expand(50, 3, 3)
    np.testing.assert_allclose((rot @ rot.transpose(1, 2)).numpy(), eye.numpy(), atol=1e-12)
    np.testing.assert_allclose(torch.linalg.det(rot).numpy(), 1.0, atol=1e-12)


def test_warp_validity_and_known_shift():
    image = torch.arange(H * W, dtype=torch.float64).view(1, 1, H, W)
    grid = G.pixel_grid(H, W, dtype=torch.float64).unsqueeze(0)
    shifted = grid.clone()
    shifted[:, 0] += 2.0
    warped, valid = G.warp_backward(image, shifted)
    np.testing.assert_allclose(warped[0, 0, :, : W - 2].numpy(), image[0, 0, :, 2:].numpy())
    assert valid[0, 0, :, : W - 2].all() and not valid[0, 0, :, W - 2 :].any()
    half = grid.clone()
    half[:, 1] += 0.5
    warped, _ = G.warp_backward(image, half)
    np.testing.assert_allclose(warped[0, 0, 0, 3].item(), (image[0, 0, 0, 3] + image[0, 0, 1, 3]).item() / 2)


def test_relative_motion_error_known_values():
    gt = G.motion_matrix(G.euler_sines_to_rotmat(torch.tensor([[0.0, 0.1, 0.0]], dtype=torch.float64)),
                         torch.tensor([[0.0, 0.0, 1.0]], dtype=torch.float64), torch.zeros(1, 3, dtype=torch.float64))
    t_err, r_err = G.relative_motion_error(gt, gt)
    assert t_err.item() < 1e-5 and r_err.item() < 1e-3
    extra = G.motion_matrix(G.euler_sines_to_rotmat(torch.tensor([[0.0, 0.0, math.sin(0.2)]], dtype=torch.float64)),
                            torch.tensor([[0.3, 0.0, 0.4]], dtype=torch.float64), torch.zeros(1, 3, dtype=torch.float64))
    t_err, r_err = G.relative_motion_error(gt @ extra, gt)
    assert t_err.item() == pytest.approx(0.5, abs=1e-6)
    assert r_err.item() == pytest.approx(0.2, abs=1e-6)
    np.testing.assert_allclose((G.invert_motion(gt) @ gt).numpy()[0], np.eye(4), atol=1e-12)


def test_relative_motion_error_is_accurate_for_small_angles_in_float32():
    """Frame-to-frame rotations are a fraction of a degree: acos((trace - 1) / 2) in float32
    loses them (cos within 1e-7 of 1 for 0.03 deg); the atan2 form keeps them, with a finite
    gradient at zero error."""
    axis = torch.tensor([0.3, -0.8, 0.52], dtype=torch.float64)
    axis = axis / axis.norm()
    for angle in (1e-4, 5e-4, 1e-2, 3.0):
        k = torch.tensor([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]], dtype=torch.float64)
        rot = torch.linalg.matrix_exp(angle * k)  # Rodrigues: rotation by `angle` about `axis`
        pred = torch.eye(4, dtype=torch.float64).unsqueeze(0).clone()
        pred[0, :3, :3] = rot
        _, r_err = G.relative_motion_error(pred.float(), torch.eye(4).unsqueeze(0))
        assert r_err.item() == pytest.approx(angle, rel=1e-3, abs=2e-6), angle
    sines = torch.zeros(1, 3, requires_grad=True)
    pred = G.motion_matrix(G.euler_sines_to_rotmat(sines), torch.zeros(1, 3), torch.zeros(1, 3))
    G.relative_motion_error(pred, torch.eye(4).unsqueeze(0))[1].sum().backward()
    assert torch.isfinite(sines.grad).all()


def test_shape_errors_are_clear():
    with pytest.raises(ValueError, match="depth"):
        G.backproject(torch.ones(1, 2, H, W), _intr(dtype=torch.float32))
    with pytest.raises(ValueError, match="intr"):
        G.backproject(torch.ones(2, 1, H, W), _intr(1, torch.float32))
    with pytest.raises(ValueError, match="trailing"):
        G.euler_sines_to_rotmat(torch.zeros(2, 4))
    with pytest.raises(ValueError, match="positive"):
        G.normalized_intrinsics_tensor((0.5, 0.5, 0.0, 1.0), 1)


def test_gradcheck_full_chain_float64():
    torch.manual_seed(0)
    h, w, k = 4, 5, 2
    intr = G.normalized_intrinsics_tensor((0.47, 0.52, 0.9, 1.1), 1, dtype=torch.float64)
    image = torch.rand(1, 2, h + 2, w + 2, dtype=torch.float64)

    def chain(depth, sines_k, t_k, p_k, masks, sines_c, t_c, p_c):
        pts = G.backproject(depth, intr)
        moved = G.apply_object_motions(pts, masks, G.euler_sines_to_rotmat(sines_k), t_k, p_k)
        moved = G.rigid_transform(moved, G.euler_sines_to_rotmat(sines_c), t_c, p_c)
        _, coords, w_z, _ = G.flow_from_points(moved, pts, intr)
        # keep samples inside the image and away from integer coordinates (bilinear kinks)
        warped, _ = G.warp_backward(image, coords * 0.9 + 0.77)
        return warped, w_z

    inputs = (
        torch.rand(1, 1, h, w, dtype=torch.float64) + 3.0,
        torch.rand(1, k, 3, dtype=torch.float64) * 0.1,
        torch.rand(1, k, 3, dtype=torch.float64) * 0.05,
        torch.rand(1, k, 3, dtype=torch.float64),
        torch.rand(1, k, h, w, dtype=torch.float64),
        torch.rand(1, 3, dtype=torch.float64) * 0.1,
        torch.rand(1, 3, dtype=torch.float64) * 0.05,
        torch.rand(1, 3, dtype=torch.float64),
    )
    inputs = tuple(x.requires_grad_() for x in inputs)
    assert torch.autograd.gradcheck(chain, inputs, eps=1e-6, atol=1e-5)
