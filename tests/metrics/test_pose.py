"""Pose metrics: known answers, invariances, an independent transcription of the TUM
benchmark's evaluate_rpe.py (fixed delta), evo itself, Umeyama against evo, KITTI devkit."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sfmbench.errors import InputError
from sfmbench.metrics import pose as P

#: Relative tolerance of parity with a reference tool where a choice (inverse, precision)
#: changes the result visibly; a wrong choice must miss it.
PARITY_RTOL = 1e-4


def _se3(R, t):
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def _random_walk(n, seed, step=0.05, rot_deg=2.0):
    rng = np.random.default_rng(seed)
    poses = [np.eye(4)]
    for _ in range(n - 1):
        d = _se3(Rotation.from_rotvec(np.radians(rot_deg) * rng.normal(size=3)).as_matrix(), step * rng.normal(size=3))
        poses.append(poses[-1] @ d)
    return np.array(poses)


def _perturb(poses, seed, t_sigma=0.01, r_deg=0.5):
    rng = np.random.default_rng(seed)
    out = []
    for T in poses:
        d = _se3(Rotation.from_rotvec(np.radians(r_deg) * rng.normal(size=3)).as_matrix(), t_sigma * rng.normal(size=3))
        out.append(T @ d)
    return np.array(out)


# ---- known answers --------------------------------------------------------------------------

def test_known_translation_error_straight_line():
    n = 6
    gt = np.array([_se3(np.eye(3), [k, 0, 0]) for k in range(n)])
    est = np.array([_se3(np.eye(3), [1.1 * k, 0, 0]) for k in range(n)])
    r = P.relative_pose_error_indexed(gt, est)
    assert r.pairs == n - 1
    np.testing.assert_allclose(r.translation_m, 0.1, atol=1e-12)
    np.testing.assert_allclose(r.rotation_deg, 0.0, atol=1e-6)
    assert r.translation.rmse == pytest.approx(0.1) and r.translation.std == pytest.approx(0.0, abs=1e-12)


def test_known_rotation_error():
    n = 5
    gt = np.array([np.eye(4)] * n)
    est = np.array([_se3(Rotation.from_euler("z", 2.0 * k, degrees=True).as_matrix(), [0, 0, 0]) for k in range(n)])
    r = P.relative_pose_error_indexed(gt, est, delta=2)
    assert r.pairs == 3
    np.testing.assert_allclose(r.rotation_deg, 4.0, rtol=1e-9)


def test_error_forms_differ_in_translation_only_as_documented():
    Ra = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    A = _se3(Ra, [1.0, 0, 0])  # ground-truth motion
    B = _se3(Ra, [1.0, 0.5, 0])  # estimated motion, same rotation
    eye = np.eye(4)[None]
    tp, rp = P.pair_errors(eye, A[None], eye, B[None], error_form=P.ErrorForm.PAPER)
    ts, rs = P.pair_errors(eye, A[None], eye, B[None], error_form=P.ErrorForm.TUM_SCRIPT)
    assert tp[0] == pytest.approx(0.5)  # |t_B - t_A|
    # |t_B - R_B R_A^T t_A| = |(1, .5, 0) - (1, 0, 0)| = 0.5 too when R_A == R_B: pick a differing case
    B2 = _se3(Rotation.from_euler("z", 0, degrees=True).as_matrix(), [1.0, 0.0, 0])
    tp2, rp2 = P.pair_errors(eye, A[None], eye, B2[None], error_form=P.ErrorForm.PAPER)
    ts2, rs2 = P.pair_errors(eye, A[None], eye, B2[None], error_form=P.ErrorForm.TUM_SCRIPT)
    assert tp2[0] == pytest.approx(0.0, abs=1e-12)
    # R_B R_A^T t_A = Rz(-90) (1,0,0) = (0,-1,0); t_B - that = (1, 1, 0)
    assert ts2[0] == pytest.approx(math.sqrt(2.0))
    assert rp2[0] == pytest.approx(rs2[0]) == pytest.approx(90.0)
    assert ts[0] == pytest.approx(0.5) and rp[0] == pytest.approx(rs[0])


# ---- invariances ----------------------------------------------------------------------------

@pytest.mark.parametrize("association", list(P.Association))
def test_rpe_invariant_to_one_rigid_motion_of_both(association):
    gt = _random_walk(60, 0)
    est = _perturb(gt, 1)
    stamps = np.arange(60) * 0.1
    G = _se3(Rotation.from_euler("xyz", [30, -50, 70], degrees=True).as_matrix(), [3.0, -2.0, 5.0])
    a = P.relative_pose_error(stamps, gt, stamps, est, association=association)
    b = P.relative_pose_error(stamps, G @ gt, stamps, G @ est, association=association)
    assert b.pairs == a.pairs
    np.testing.assert_allclose(b.translation_m, a.translation_m, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(b.rotation_deg, a.rotation_deg, rtol=1e-7, atol=1e-7)
    # each trajectory's world frame is arbitrary: moving only the estimate changes nothing either
    c = P.relative_pose_error(stamps, gt, stamps, G @ est, association=association)
    np.testing.assert_allclose(c.translation_m, a.translation_m, rtol=1e-9, atol=1e-12)


def test_scale_protocols():
    gt = _random_walk(40, 2)
    stamps = np.arange(40) * 0.1
    scaled = gt.copy()
    scaled[:, :3, 3] *= 0.3
    metric = P.relative_pose_error(stamps, gt, stamps, scaled)
    assert metric.translation.mean > 1e-3
    per_pair = P.relative_pose_error(stamps, gt, stamps, scaled, scale=P.ScaleProtocol.PER_PAIR_GT_NORM)
    assert per_pair.translation.max == pytest.approx(0.0, abs=1e-12)
    G = _se3(Rotation.from_euler("xyz", [10, 20, 30], degrees=True).as_matrix(), [1.0, 2.0, 3.0])
    sim = P.relative_pose_error(stamps, gt, stamps, G @ scaled, scale=P.ScaleProtocol.SIM3)
    assert sim.sim3_scale == pytest.approx(1 / 0.3)
    assert sim.translation.max == pytest.approx(0.0, abs=1e-9)
    assert sim.to_dict()["scale_protocol"] == "sim3"
    evo_sim = P.relative_pose_error(stamps, gt, stamps, G @ scaled, scale=P.ScaleProtocol.SIM3,
                                    association=P.Association.EVO)
    assert evo_sim.sim3_scale == pytest.approx(1 / 0.3)
    assert evo_sim.translation.max == pytest.approx(0.0, abs=1e-9)


# ---- TUM association rules ------------------------------------------------------------------

def test_tum_last_index_rule_and_pair_counts():
    m = 20
    gt = _random_walk(m, 3)
    stamps = np.arange(m) * 0.1
    assert P.relative_pose_error(stamps, gt, stamps, gt).pairs == m - 2
    assert P.relative_pose_error(stamps, gt, stamps, gt, delta=2).pairs == m - 3
    # the harness's indexed RPE keeps every pair
    assert P.relative_pose_error_indexed(gt, gt).pairs == m - 1


def test_tum_rejects_pairs_far_from_ground_truth_and_too_few():
    est = _random_walk(30, 4)
    est_stamps = np.arange(30) * 1.0
    keep = (est_stamps < 10) | (est_stamps > 19)  # ground truth has a hole over 10..19 s
    gt_stamps, gt = est_stamps[keep], est[keep]
    # max gap = 2 * median gt interval = 2 s: est stamps 12..17 are > 2 s from any gt stamp,
    # so of the 28 pairs (i, i+1), i = 0..27, the 7 with i in 11..17 are dropped
    r = P.relative_pose_error(gt_stamps, gt, est_stamps, est)
    assert r.pairs == 21
    assert not np.any((r.stamps[:, :2] >= 12) & (r.stamps[:, :2] <= 17))
    with pytest.raises(InputError, match="overlapping|pairs"):
        P.relative_pose_error(gt_stamps, gt, est_stamps + 1000.0, est)
    with pytest.raises(InputError, match="at least 2"):
        P.relative_pose_error(gt_stamps, gt, est_stamps[:1], est[:1])


def test_find_closest_index_matches_brute_force():
    rng = np.random.default_rng(5)
    values = np.sort(rng.uniform(0, 10, 50)).tolist()
    for t in rng.uniform(-1, 11, 200):
        k = P.find_closest_index(values, t)
        assert abs(values[k] - t) == min(abs(v - t) for v in values)


# ---- independent transcription of evaluate_rpe.py (fixed delta) -----------------------------

def _ref_transform44(l):
    t = l[1:4]
    q = np.array(l[4:8], dtype=np.float64, copy=True)
    nq = np.dot(q, q)
    q *= np.sqrt(2.0 / nq)
    q = np.outer(q, q)
    return np.array((
        (1.0 - q[1, 1] - q[2, 2], q[0, 1] - q[2, 3], q[0, 2] + q[1, 3], t[0]),
        (q[0, 1] + q[2, 3], 1.0 - q[0, 0] - q[2, 2], q[1, 2] - q[0, 3], t[1]),
        (q[0, 2] - q[1, 3], q[1, 2] + q[0, 3], 1.0 - q[0, 0] - q[1, 1], t[2]),
        (0.0, 0.0, 0.0, 1.0)), dtype=np.float64)


def _ref_read(path):
    lines = open(path).read().replace(",", " ").replace("\t", " ").split("\n")
    rows = [[float(v.strip()) for v in line.split(" ") if v.strip() != ""]
            for line in lines if len(line) > 0 and line[0] != "#"]
    return {l[0]: _ref_transform44(l) for l in rows if l[4:8] != [0, 0, 0, 0]}


def _ref_find_closest_index(L, t):
    beginning, difference, best, end = 0, abs(L[0] - t), 0, len(L)
    while beginning < end:
        middle = int((end + beginning) / 2)
        if abs(L[middle] - t) < difference:
            difference = abs(L[middle] - t)
            best = middle
        if t == L[middle]:
            return middle
        elif L[middle] > t:
            end = middle
        else:
            beginning = middle + 1
    return best


def _ref_ominus(a, b):
    return np.dot(np.linalg.inv(a), b)


def _ref_evaluate(traj_gt, traj_est, delta=1.0, unit="f"):
    stamps_gt = sorted(traj_gt)
    stamps_est = sorted(traj_est)
    index_est = stamps_est if unit == "s" else list(range(len(traj_est)))
    pairs = []
    for i in range(len(traj_est)):
        j = _ref_find_closest_index(index_est, index_est[i] + delta)
        if j != len(traj_est) - 1:
            pairs.append((i, j))
    gt_max_time_difference = 2 * np.median([s - t for s, t in zip(stamps_gt[1:], stamps_gt[:-1])])
    result = []
    for i, j in pairs:
        s0, s1 = stamps_est[i], stamps_est[j]
        g0 = stamps_gt[_ref_find_closest_index(stamps_gt, s0)]
        g1 = stamps_gt[_ref_find_closest_index(stamps_gt, s1)]
        if abs(g0 - s0) > gt_max_time_difference or abs(g1 - s1) > gt_max_time_difference:
            continue
        error44 = _ref_ominus(_ref_ominus(traj_est[s1], traj_est[s0]), _ref_ominus(traj_gt[g1], traj_gt[g0]))
        trans = np.linalg.norm(error44[0:3, 3])
        rot = np.arccos(min(1, max(-1, (np.trace(error44[0:3, 0:3]) - 1) / 2)))
        result.append([s0, s1, g0, g1, trans, rot])
    res = np.array(result)
    te, re = res[:, 4], res[:, 5] * 180.0 / np.pi
    stats = lambda e: {"rmse": np.sqrt(np.dot(e, e) / len(e)), "mean": np.mean(e), "median": np.median(e),  # noqa
                       "std": np.std(e), "min": np.min(e), "max": np.max(e)}
    return len(res), stats(te), stats(re), res


#: Size of the perturbation of rotation entries in the non-orthonormal test (a 6-digit print).
PRINTED_DIGITS_PERTURBATION = 5e-7


def _write_tum(path, stamps, poses):
    q = Rotation.from_matrix(poses[:, :3, :3]).as_quat()
    with open(path, "w") as f:
        f.write("# timestamp tx ty tz qx qy qz qw\n")
        for s, T, qq in zip(stamps, poses, q):
            f.write(f"{s:.6f} {T[0, 3]:.9f} {T[1, 3]:.9f} {T[2, 3]:.9f} {qq[0]:.12f} {qq[1]:.12f} {qq[2]:.12f} {qq[3]:.12f}\n")


@pytest.mark.parametrize("delta,unit", [(1, "f"), (3, "f"), (0.5, "s")])
def test_tum_mode_equals_transcribed_script_on_synthetic_files(tmp_path, delta, unit):
    from sfmbench.evaluate.trajectory_io import read_tum_trajectory

    rng = np.random.default_rng(6)
    gt = _random_walk(200, 7)
    gt_stamps = 100.0 + np.cumsum(rng.uniform(0.009, 0.011, 200))
    idx = np.sort(rng.choice(200, 60, replace=False))
    est = _perturb(gt[idx], 8)
    est_stamps = gt_stamps[idx] + rng.uniform(-0.004, 0.004, 60)
    _write_tum(tmp_path / "gt.txt", gt_stamps, gt)
    _write_tum(tmp_path / "est.txt", est_stamps, est)
    n, ts, rs, _ = _ref_evaluate(_ref_read(tmp_path / "gt.txt"), _ref_read(tmp_path / "est.txt"), delta, unit)
    g, e = read_tum_trajectory(tmp_path / "gt.txt"), read_tum_trajectory(tmp_path / "est.txt")
    r = P.relative_pose_error(g.stamps, g.poses, e.stamps, e.poses, delta=delta,
                              delta_unit=P.DeltaUnit(unit), association=P.Association.TUM)
    assert r.pairs == n
    for k, v in ts.items():
        assert r.translation.to_dict()[k] == pytest.approx(v, rel=1e-9, abs=1e-12), k
    for k, v in rs.items():
        assert r.rotation.to_dict()[k] == pytest.approx(v, rel=1e-6, abs=1e-9), k


def test_tum_mode_equals_transcribed_script_on_freiburg1_xyz(tum_trajectories):
    from sfmbench.evaluate.trajectory_io import read_tum_trajectory

    gt_path = tum_trajectories / "freiburg1_xyz-groundtruth.txt"
    est_path = tum_trajectories / "freiburg1_xyz-rgbdslam.txt"
    n, ts, rs, res = _ref_evaluate(_ref_read(gt_path), _ref_read(est_path))
    g, e = read_tum_trajectory(gt_path), read_tum_trajectory(est_path)
    r = P.relative_pose_error(g.stamps, g.poses, e.stamps, e.poses)
    assert r.pairs == n
    np.testing.assert_allclose(r.stamps, res[:, :4], rtol=0, atol=0)
    np.testing.assert_allclose(r.translation_m, res[:, 4], rtol=1e-9, atol=1e-13)
    for k, v in rs.items():
        assert r.rotation.to_dict()[k] == pytest.approx(v, rel=1e-6), k


def test_each_error_form_inverts_as_its_tool_on_non_orthonormal_poses():
    """Rotation blocks perturbed at the level of printed digits (not orthonormal): TUM_SCRIPT
    equals the transcribed script (``ominus`` with numpy.linalg.inv), PAPER equals evo's
    ``relative_se3`` (rigid ``se3_inverse``); the two inverses differ by more than the tolerance
    here, so each comparison can fail."""
    from evo.core import lie_algebra as lie

    rng = np.random.default_rng(21)
    gt = _random_walk(40, 22)
    est = _perturb(gt, 23)
    for poses in (gt, est):
        poses[:, :3, :3] += PRINTED_DIGITS_PERTURBATION * rng.uniform(-1, 1, size=(40, 3, 3))
    i, j = np.arange(39), np.arange(1, 40)
    te, re = P.pair_errors(gt[i], gt[j], est[i], est[j], error_form=P.ErrorForm.TUM_SCRIPT)
    script = [_ref_ominus(_ref_ominus(est[b], est[a]), _ref_ominus(gt[b], gt[a])) for a, b in zip(i, j)]
    script_t = np.array([np.linalg.norm(e[0:3, 3]) for e in script])
    script_r = np.degrees([np.arccos(min(1, max(-1, (np.trace(e[0:3, 0:3]) - 1) / 2))) for e in script])
    np.testing.assert_allclose(te, script_t, rtol=1e-12)
    np.testing.assert_allclose(re, script_r, rtol=1e-9)
    tp, rp = P.pair_errors(gt[i], gt[j], est[i], est[j], error_form=P.ErrorForm.PAPER)
    evo = [lie.relative_se3(lie.relative_se3(gt[a], gt[b]), lie.relative_se3(est[a], est[b])) for a, b in zip(i, j)]
    np.testing.assert_allclose(tp, [np.linalg.norm(e[:3, 3]) for e in evo], rtol=1e-12)
    np.testing.assert_allclose(rp, P.rotation_angle_deg(np.array(evo)[:, :3, :3]), rtol=1e-9)
    # the same script pairs with a rigid inverse would not pass the script comparison above
    rigid = [P._inv(P._inv(est[b]) @ est[a]) @ (P._inv(gt[b]) @ gt[a]) for a, b in zip(i, j)]
    rigid_r = P.rotation_angle_deg(np.array(rigid)[:, :3, :3])
    assert np.max(np.abs(rigid_r - script_r) / script_r) > PARITY_RTOL


# ---- evo ------------------------------------------------------------------------------------

def _evo_numbers(gt_stamps, gt, est_stamps, est, delta=1):
    from evo.core import metrics, sync
    from evo.core.trajectory import PoseTrajectory3D

    ref = PoseTrajectory3D(poses_se3=list(gt), timestamps=np.asarray(gt_stamps))
    e = PoseTrajectory3D(poses_se3=list(est), timestamps=np.asarray(est_stamps))
    ref, e = sync.associate_trajectories(ref, e, max_diff=0.01)
    out = {}
    for name, rel in (("t", metrics.PoseRelation.translation_part), ("r", metrics.PoseRelation.rotation_angle_deg)):
        rpe = metrics.RPE(rel, delta=delta, delta_unit=metrics.Unit.frames, all_pairs=False)
        rpe.process_data((ref, e))
        out[name] = rpe.get_all_statistics()
        out[name + "_err"] = np.array(rpe.error)
    return out, ref, e


def test_evo_mode_equals_evo_and_our_core_on_evo_pairs():
    rng = np.random.default_rng(9)
    gt = _random_walk(120, 10)
    gt_stamps = np.arange(120) * 0.03
    est = _perturb(gt, 11)
    est_stamps = gt_stamps + rng.uniform(-0.004, 0.004, 120)
    for delta in (1, 4):
        ref_out, ref, e = _evo_numbers(gt_stamps, gt, est_stamps, est, delta)
        r = P.relative_pose_error(gt_stamps, gt, est_stamps, est, delta=delta, association=P.Association.EVO)
        for k in ("rmse", "mean", "median", "std", "min", "max"):
            assert r.translation.to_dict()[k] == pytest.approx(ref_out["t"][k], rel=1e-12)
            assert r.rotation.to_dict()[k] == pytest.approx(ref_out["r"][k], rel=1e-12)
        # our own core (PAPER form) on evo's associated poses and evo's pairs gives evo's errors
        Q, Pe = np.array(ref.poses_se3), np.array(e.poses_se3)
        i = np.arange(0, Q.shape[0], delta)
        i, j = i[:-1], i[1:]
        te, re = P.pair_errors(Q[i], Q[j], Pe[i], Pe[j], error_form=P.ErrorForm.PAPER)
        np.testing.assert_allclose(te, ref_out["t_err"], rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(re, ref_out["r_err"], rtol=1e-6, atol=1e-6)
    with pytest.raises(InputError, match="seconds|frames"):
        P.relative_pose_error(gt_stamps, gt, est_stamps, est, delta_unit=P.DeltaUnit.SECONDS,
                              association=P.Association.EVO)


# ---- ATE / Umeyama --------------------------------------------------------------------------

def test_umeyama_recovers_sim3_and_matches_evo():
    from evo.core.geometry import umeyama_alignment

    rng = np.random.default_rng(12)
    x = rng.normal(size=(50, 3))
    R = Rotation.from_euler("xyz", [40, -20, 110], degrees=True).as_matrix()
    t = np.array([1.0, -2.0, 0.5])
    y = 2.5 * x @ R.T + t
    Rr, tr, s = P.umeyama(x, y, with_scale=True)
    np.testing.assert_allclose(Rr, R, atol=1e-10)
    np.testing.assert_allclose(tr, t, atol=1e-10)
    assert s == pytest.approx(2.5)
    noisy = y + rng.normal(scale=0.1, size=y.shape)
    for with_scale in (True, False):
        ours = P.umeyama(x, noisy, with_scale)
        theirs = umeyama_alignment(x.T, noisy.T, with_scale)
        np.testing.assert_allclose(ours[0], theirs[0], atol=1e-10)
        np.testing.assert_allclose(ours[1], theirs[1], atol=1e-10)
        assert ours[2] == pytest.approx(theirs[2])
    ate = P.absolute_trajectory_error(y, x, P.Alignment.SIM3)
    assert ate.translation.max == pytest.approx(0.0, abs=1e-9) and ate.scale == pytest.approx(2.5)
    ate_se3 = P.absolute_trajectory_error(y, x, P.Alignment.SE3)
    assert ate_se3.translation.rmse > 0.1
    ate_none = P.absolute_trajectory_error(x + [3, 4, 0], x, P.Alignment.NONE)
    assert ate_none.translation.mean == pytest.approx(5.0)


# ---- KITTI devkit ---------------------------------------------------------------------------

# An independent transcription of the devkit (evaluate_odometry.cpp), one C++ statement per
# line where it can be: np.float32 where the C++ declares ``float``, float64 where its Matrix
# (double) computes, a general inverse where it calls Matrix::inv.
_F = np.float32
_DEVKIT_LENGTHS = [100, 200, 300, 400, 500, 600, 700, 800]
_DEVKIT_STEP_SIZE = 10


def _devkit_trajectory_distances(poses):
    dist = [_F(0)]
    for i in range(1, len(poses)):
        P1, P2 = poses[i - 1], poses[i]
        dx = _F(P1[0, 3] - P2[0, 3])
        dy = _F(P1[1, 3] - P2[1, 3])
        dz = _F(P1[2, 3] - P2[2, 3])
        dist.append(_F(dist[i - 1] + np.sqrt(dx * dx + dy * dy + dz * dz)))
    return dist


def _devkit_last_frame_from_segment_length(dist, first_frame, length):
    for i in range(first_frame, len(dist)):
        if dist[i] > dist[first_frame] + length:
            return i
    return -1


def _devkit_rotation_error(pose_error):
    a = _F(pose_error[0, 0])
    b = _F(pose_error[1, 1])
    c = _F(pose_error[2, 2])
    d = _F(0.5 * (np.float64(a + b + c) - 1.0))  # float sum, then the double literal 1.0
    return np.arccos(max(min(d, _F(1.0)), _F(-1.0)))


def _devkit_rotation_error_float64(pose_error):
    """Not the devkit: the same formula in float64 (to show that float32 matters)."""
    d = 0.5 * (pose_error[0, 0] + pose_error[1, 1] + pose_error[2, 2] - 1.0)
    return _F(np.arccos(max(min(d, 1.0), -1.0)))


def _devkit_translation_error(pose_error):
    dx = _F(pose_error[0, 3])
    dy = _F(pose_error[1, 3])
    dz = _F(pose_error[2, 3])
    return np.sqrt(dx * dx + dy * dy + dz * dz)


def _rigid_inverse(T):
    """Not the devkit: the inverse of a rigid transform, R^T."""
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def _devkit_calc_sequence_errors(poses_gt, poses_result, inverse=np.linalg.inv,
                                 rotation_error=_devkit_rotation_error):
    """Rows (first_frame, len, r_err / len, t_err / len), float32 like the devkit's struct."""
    err = []
    dist = _devkit_trajectory_distances(poses_gt)
    for first_frame in range(0, len(poses_gt), _DEVKIT_STEP_SIZE):
        for length in _DEVKIT_LENGTHS:
            length = _F(length)
            last_frame = _devkit_last_frame_from_segment_length(dist, first_frame, length)
            if last_frame == -1:
                continue
            pose_delta_gt = inverse(poses_gt[first_frame]) @ poses_gt[last_frame]
            pose_delta_result = inverse(poses_result[first_frame]) @ poses_result[last_frame]
            pose_error = inverse(pose_delta_result) @ pose_delta_gt
            r_err = rotation_error(pose_error)
            t_err = _devkit_translation_error(pose_error)
            err.append((first_frame, length, _F(r_err / length), _F(t_err / length)))
    return err


def _devkit_get_stats(err):
    """(t_err, r_err) means as getStats: float sums, divided by the float count."""
    t_err, r_err = _F(0), _F(0)
    for e in err:
        t_err = _F(t_err + e[3])
        r_err = _F(r_err + e[2])
    num = _F(len(err))
    return _F(t_err / num), _F(r_err / num)


def _devkit_numbers(err):
    """(segments, translation %, rotation deg / 100 m) as the KITTI site reports getStats."""
    t_err, r_err = _devkit_get_stats(err)
    return len(err), float(t_err) * 100.0, float(r_err) * 180.0 / math.pi * 100.0


def _ref_kitti(poses_gt, poses_result):
    return _devkit_numbers(_devkit_calc_sequence_errors(poses_gt, poses_result))


def test_kitti_odometry_known_answer_and_devkit_transcription():
    n = 1000
    gt = np.array([_se3(np.eye(3), [0, 0, 1.0 * k]) for k in range(n)])  # 1 m per frame
    est = gt.copy()
    est[:, :3, 3] *= 1.01
    r = P.kitti_odometry_errors(gt, est)
    # segment L from first f ends at f + L + 1 (first dist > L); needs f + L + 1 <= 999
    expected = sum(1 for f in range(0, n, 10) for L in P.KITTI_SEGMENT_LENGTHS_M if f + L + 1 <= n - 1)
    assert r.n_segments == expected
    # error over a segment of L + 1 metres is 0.01 (L + 1): t_err / L = 0.01 (L + 1) / L
    want = np.mean([0.01 * (L + 1) / L for f in range(0, n, 10) for L in P.KITTI_SEGMENT_LENGTHS_M
                    if f + L + 1 <= n - 1]) * 100
    assert r.translation_pct == pytest.approx(want, rel=1e-6)
    assert r.rotation_deg_per_100m == 0.0
    # a curvy noisy trajectory against the transcribed devkit loop
    gt2 = _random_walk(900, 13, step=1.2, rot_deg=1.0)
    est2 = _perturb(gt2, 14, t_sigma=0.05, r_deg=0.2)
    n_ref, t_ref, r_ref = _ref_kitti(gt2, est2)
    r2 = P.kitti_odometry_errors(gt2, est2)
    assert r2.n_segments == n_ref
    assert r2.translation_pct == pytest.approx(t_ref, rel=1e-9)
    assert r2.rotation_deg_per_100m == pytest.approx(r_ref, rel=1e-9)
    short = P.kitti_odometry_errors(gt[:50], est[:50])
    assert short.n_segments == 0 and math.isnan(short.translation_pct)


# ---- KITTI devkit on the real ground truth of sequence 00 ---------------------------------

#: Constructed estimates: a yaw drift per frame (about the camera's y axis, which points down),
#: per-frame noise on each relative motion, and a global scale error.
YAW_DRIFT_RAD_PER_FRAME = math.radians(0.002)
NOISE_ROT_RAD, NOISE_TRANS_M = math.radians(0.01), 0.01
SCALE_ERROR = 1.02
#: Bound of the %e rounding of a chord between two positions of less than 1000 m (7 significant
#: digits: half a unit of 1e-4 m per coordinate, four coordinates).
POSITION_ROUNDING_M = 4 * 0.5e-4 * math.sqrt(3)


def _write_kitti_poses(path, poses):
    """KITTI pose file as the official ground truth is printed (``%e``)."""
    with open(path, "w") as f:
        for T in poses:
            f.write(" ".join(f"{v:e}" for v in T[:3, :4].ravel()) + "\n")


def _nearest_rigid(poses):
    U, _, Vt = np.linalg.svd(poses[:, :3, :3])
    out = poses.copy()
    out[:, :3, :3] = U @ Vt
    return out


def _chain(start, motions, perturbations):
    out = [start]
    for motion, perturbation in zip(motions, perturbations):
        out.append(out[-1] @ motion @ perturbation)
    return np.array(out)


@pytest.fixture(scope="module")
def kitti00_cases(kitti_odometry_00_poses, tmp_path_factory):
    """The ground truth of sequence 00 and three estimates built from it, each written as a KITTI
    pose file (``%e``, like the ground truth) and read back by the reader the CLI uses."""
    from sfmbench.evaluate.trajectory_io import read_kitti_poses

    gt = read_kitti_poses(kitti_odometry_00_poses / "poses" / "00.txt").poses
    rigid = _nearest_rigid(gt)
    motions = np.array([_rigid_inverse(a) @ b for a, b in zip(rigid[:-1], rigid[1:])])
    yaw = _se3(Rotation.from_rotvec([0.0, YAW_DRIFT_RAD_PER_FRAME, 0.0]).as_matrix(), np.zeros(3))
    rng = np.random.default_rng(17)
    rot = Rotation.from_rotvec(NOISE_ROT_RAD * rng.normal(size=(len(motions), 3))).as_matrix()
    noise = [_se3(R, NOISE_TRANS_M * rng.normal(size=3)) for R in rot]
    scaled = gt.copy()
    scaled[:, :3, 3] *= SCALE_ERROR  # rotations exactly the file's: the devkit scores them 0
    built = {"yaw_drift": _chain(rigid[0], motions, [yaw] * len(motions)),
             "relative_noise": _chain(rigid[0], motions, noise),
             "scale_1.02": scaled}
    folder = tmp_path_factory.mktemp("kitti00")
    cases = {}
    for name, est in built.items():
        _write_kitti_poses(folder / f"{name}.txt", est)
        cases[name] = read_kitti_poses(folder / f"{name}.txt").poses
    return gt, cases


def _rel_diff(a, b):
    return abs(a - b) / abs(b) if b != 0 else (0.0 if a == b else math.inf)


@pytest.mark.parametrize("case", ["yaw_drift", "relative_noise", "scale_1.02"])
def test_kitti_devkit_parity_on_real_sequence_00(kitti00_cases, case):
    """Our devkit errors equal the transcribed devkit to 1e-4 relative, mean and per segment,
    on the official ground truth of sequence 00 (rotations orthonormal only to the printed
    digits) against estimates constructed from it. With a rigid inverse (R^T) in place of
    Matrix::inv, the transcription's mean rotation error moves by more than that tolerance in
    each case (for the pure scale error the devkit's rotation error is exactly 0 and the
    rigid inverse's is not), so the parity test can fail where the inverse is wrong."""
    gt, cases = kitti00_cases
    est = cases[case]
    err = _devkit_calc_sequence_errors(gt, est)
    n, t_pct, r_deg = _devkit_numbers(err)
    ours = P.kitti_odometry_errors(gt, est)
    assert ours.n_segments == n > 0
    assert ours.translation_pct == pytest.approx(t_pct, rel=PARITY_RTOL, abs=0)
    assert ours.rotation_deg_per_100m == pytest.approx(r_deg, rel=PARITY_RTOL, abs=0)
    ref = np.array([(e[0], e[1], e[3], e[2]) for e in err], dtype=np.float64)  # first, len, t/len, r/len
    np.testing.assert_array_equal(ours.segments[:, :2], ref[:, :2])
    np.testing.assert_allclose(ours.segments[:, 2:], ref[:, 2:], rtol=PARITY_RTOL, atol=0)
    for length, (count, t_len, r_len) in ours.per_length.items():
        rows = [e for e in err if e[1] == length]
        assert count == len(rows)
        _, t_ref, r_ref = _devkit_numbers(rows)
        assert t_len == pytest.approx(t_ref, rel=PARITY_RTOL, abs=0)
        assert r_len == pytest.approx(r_ref, rel=PARITY_RTOL, abs=0)
    _, t_rigid, r_rigid = _devkit_numbers(_devkit_calc_sequence_errors(gt, est, inverse=_rigid_inverse))
    assert _rel_diff(r_rigid, r_deg) > PARITY_RTOL
    assert _rel_diff(t_rigid, t_pct) < PARITY_RTOL  # the inverse matters for rotation only


@pytest.mark.parametrize("case", ["yaw_drift", "relative_noise"])
def test_kitti_devkit_float32_trace_matters_per_segment_on_real_sequence_00(kitti00_cases, case):
    """With the rotation error's trace in float64 (not the devkit) some segments' r_err / len
    move by more than the parity tolerance, so the float32 rounding is needed for per-segment
    parity. (On these estimates the *mean* moves by less than the tolerance: float32 rounding
    errors of single segments largely average out; the inverse is what moves the mean.)"""
    gt, cases = kitti00_cases
    est = cases[case]
    devkit = np.array([e[2] for e in _devkit_calc_sequence_errors(gt, est)], dtype=np.float64)
    f64 = np.array([e[2] for e in _devkit_calc_sequence_errors(gt, est, rotation_error=_devkit_rotation_error_float64)],
                   dtype=np.float64)
    assert np.all(devkit > 0)
    assert np.max(np.abs(f64 - devkit) / devkit) > PARITY_RTOL
    np.testing.assert_allclose(P.kitti_odometry_errors(gt, est).segments[:, 3], devkit, rtol=PARITY_RTOL, atol=0)


def test_kitti_devkit_pure_scale_error_scores_zero_rotation_as_the_devkit(kitti00_cases):
    """An estimate with the ground truth's own rotations: the devkit's float32 trace rounds
    every segment's cosine to exactly 1 (rotation error 0); a float64 trace leaves some
    segments above 0. Ours is 0 in every segment, and each segment's translation error is the
    difference of the estimated and true chords of the segment, the scale error times the latter."""
    gt, cases = kitti00_cases
    est = cases["scale_1.02"]
    f64 = np.array([e[2] for e in _devkit_calc_sequence_errors(gt, est, rotation_error=_devkit_rotation_error_float64)])
    assert np.any(f64 > 0)
    ours = P.kitti_odometry_errors(gt, est)
    assert np.all(ours.segments[:, 3] == 0.0) and ours.rotation_deg_per_100m == 0.0
    dist = _devkit_trajectory_distances(gt)
    first = ours.segments[:, 0].astype(int)
    last = [_devkit_last_frame_from_segment_length(dist, f, _F(L)) for f, L in zip(first, ours.segments[:, 1])]
    # same rotations: the error is the difference of the two chords (of the file's positions)
    chords = (est[last, :3, 3] - est[first, :3, 3]) - (gt[last, :3, 3] - gt[first, :3, 3])
    np.testing.assert_allclose(ours.segments[:, 2], np.linalg.norm(chords, axis=1) / ours.segments[:, 1], rtol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(chords, axis=1),
                               (SCALE_ERROR - 1) * np.linalg.norm(gt[last, :3, 3] - gt[first, :3, 3], axis=1),
                               rtol=0, atol=POSITION_ROUNDING_M)


def test_input_checks():
    with pytest.raises(InputError, match="Nx4x4"):
        P.relative_pose_error_indexed(np.eye(4), np.eye(4))
    with pytest.raises(InputError, match="NaN"):
        bad = np.array([np.eye(4)] * 3)
        bad[1, 0, 3] = np.nan
        P.relative_pose_error_indexed(bad, bad)
    with pytest.raises(InputError, match="must match"):
        P.relative_pose_error_indexed(np.array([np.eye(4)] * 3), np.array([np.eye(4)] * 4))


def test_tum_mode_paper_form_uses_the_same_pairs():
    gt = _random_walk(50, 15)
    est = _perturb(gt, 16)
    stamps = np.arange(50) * 0.1
    script = P.relative_pose_error(stamps, gt, stamps, est)
    paper = P.relative_pose_error(stamps, gt, stamps, est, error_form=P.ErrorForm.PAPER)
    i = np.arange(48)
    te, re = P.pair_errors(gt[i], gt[i + 1], est[i], est[i + 1], error_form=P.ErrorForm.PAPER)
    np.testing.assert_allclose(paper.translation_m, te, rtol=1e-12)
    np.testing.assert_allclose(paper.rotation_deg, script.rotation_deg, rtol=1e-9, atol=1e-9)
    assert not np.allclose(paper.translation_m, script.translation_m, rtol=1e-6, atol=0)
    assert script.error_form is P.ErrorForm.TUM_SCRIPT and paper.to_dict()["error_form"] == "paper"
    with pytest.raises(InputError, match="TUM_SCRIPT"):
        P.relative_pose_error(stamps, gt, stamps, est, association=P.Association.EVO,
                              error_form=P.ErrorForm.TUM_SCRIPT)


def test_translation_direction_error_known_angles():
    fwd = np.array([0.0, 0.0, -1.0])
    est = np.stack([fwd * 3.0,                                              # same direction, other scale: 0
                    Rotation.from_euler("x", 10, degrees=True).apply(fwd),  # 10 degrees off
                    -fwd,                                                   # reversed: 180
                    np.array([1.0, 0.0, 0.0]),                              # perpendicular: 90
                    np.zeros(3)])                                           # no translation: NaN
    gt = np.tile(fwd * 0.8, (5, 1))
    got = P.translation_direction_error_deg(gt, est)
    np.testing.assert_allclose(got[:4], [0.0, 10.0, 180.0, 90.0], atol=1e-6)
    assert math.isnan(got[4])
    # 4x4 motions: only the translation column counts (the rotation does not enter)
    T_gt, T_est = np.tile(np.eye(4), (2, 1, 1)), np.tile(np.eye(4), (2, 1, 1))
    T_gt[:, :3, 3] = gt[:2]
    T_est[:, :3, 3] = est[:2]
    T_est[:, :3, :3] = Rotation.from_euler("y", 30, degrees=True).as_matrix()
    np.testing.assert_allclose(P.translation_direction_error_deg(T_gt, T_est), [0.0, 10.0], atol=1e-6)
    with pytest.raises(ValueError, match="matching"):
        P.translation_direction_error_deg(T_gt, est[:2])


# ---- stamps and coverage ----------------------------------------------------------------------

def _raw_tum(path):
    """(stamps, poses) in file order, duplicates kept: what a reader that repairs nothing sees."""
    rows = [[float(v) for v in ln.split()] for ln in path.read_text().splitlines() if ln and ln[0] != "#"]
    return np.array([r[0] for r in rows]), np.array([_ref_transform44(r) for r in rows])


def test_strict_stamps_are_refused_and_as_evaluate_rpe_reproduces_the_script(tmp_path):
    from sfmbench.evaluate.trajectory_io import read_tum_trajectory

    rng = np.random.default_rng(21)
    gt = _random_walk(120, 22)
    gt_stamps = 50.0 + np.cumsum(rng.uniform(0.009, 0.011, 120))
    idx = np.sort(rng.choice(120, 50, replace=False))
    est, est_stamps = _perturb(gt[idx], 23), gt_stamps[idx] + rng.uniform(-0.003, 0.003, 50)
    _write_tum(tmp_path / "gt.txt", gt_stamps, gt)
    # the estimate's lines shuffled, and one stamp written twice with another pose after the first
    order = rng.permutation(50)
    dup = _perturb(est[[7]], 24)
    _write_tum(tmp_path / "est.txt", np.append(est_stamps[order], est_stamps[7]), np.concatenate([est[order], dup]))
    n, ts, rs, _ = _ref_evaluate(_ref_read(tmp_path / "gt.txt"), _ref_read(tmp_path / "est.txt"))
    with pytest.raises(InputError, match=r"est\.txt:3: timestamp .* (is earlier than line 2|repeats line)"):
        read_tum_trajectory(tmp_path / "est.txt")
    g = read_tum_trajectory(tmp_path / "gt.txt")
    e_stamps, e_poses = _raw_tum(tmp_path / "est.txt")
    with pytest.raises(InputError, match=r"estimate: timestamp .*; expected strictly increasing stamps"):
        P.relative_pose_error(g.stamps, g.poses, e_stamps, e_poses)
    repaired = P.relative_pose_error(g.stamps, g.poses, e_stamps, e_poses, stamps=P.StampPolicy.AS_EVALUATE_RPE)
    e = read_tum_trajectory(tmp_path / "est.txt", P.StampPolicy.AS_EVALUATE_RPE)
    from_file = P.relative_pose_error(g.stamps, g.poses, e.stamps, e.poses, stamps=P.StampPolicy.AS_EVALUATE_RPE)
    for r in (repaired, from_file):
        assert r.pairs == n and r.to_dict()["stamps"] == "as_evaluate_rpe"
        for k, v in ts.items():
            assert r.translation.to_dict()[k] == pytest.approx(v, rel=1e-9, abs=1e-12), k
        for k, v in rs.items():
            assert r.rotation.to_dict()[k] == pytest.approx(v, rel=1e-6, abs=1e-9), k
    assert "1 repeated-stamp line(s) dropped" in e.note
    with pytest.raises(InputError, match="needs association TUM"):
        P.relative_pose_error(g.stamps, g.poses, e_stamps, e_poses, stamps=P.StampPolicy.AS_EVALUATE_RPE,
                              association=P.Association.EVO)


def test_time_coverage_known_answers():
    g = np.arange(11.0)                                         # 0..10 s
    assert P.time_coverage(g, np.arange(11.0)) == 1.0
    assert P.time_coverage(g, np.array([2.0, 6.0])) == pytest.approx(0.4)
    assert P.time_coverage(g, np.array([-5.0, 2.5])) == pytest.approx(0.25)   # only the overlap counts
    assert P.time_coverage(g, np.array([20.0, 30.0])) == 0.0
    assert P.time_coverage(g, np.array([9.0, -1.0, 12.0])) == 1.0             # any order
    with pytest.raises(InputError, match="spans no time"):
        P.time_coverage(np.array([3.0, 3.0]), g)


def test_an_estimate_covering_part_of_the_ground_truth_is_refused_unless_allowed():
    m = 90
    gt = _random_walk(m, 25)
    stamps = np.arange(m) * 0.1
    third = slice(0, m // 3)
    with pytest.raises(InputError, match=r"the estimate covers 32\.6 % of the ground truth's time span .* at least 75 %"):
        P.relative_pose_error(stamps, gt, stamps[third], gt[third])
    r = P.relative_pose_error(stamps, gt, stamps[third], gt[third], allow_partial=True)
    assert r.partial and r.coverage == pytest.approx(2.9 / 8.9) and r.pairs == m // 3 - 2
    full = P.relative_pose_error(stamps, gt, stamps[5:], gt[5:])     # a late start, 94 % covered
    assert not full.partial and full.coverage == pytest.approx(8.4 / 8.9)
    assert full.to_dict()["coverage"] == full.coverage and full.to_dict()["partial"] is False


def test_the_real_estimate_covers_enough_of_its_ground_truth(tum_trajectories):
    """freiburg1_xyz: the motion capture starts before the camera, so a complete estimate covers
    less than all of the ground truth's span; the threshold must leave it scored."""
    from sfmbench.evaluate.trajectory_io import read_tum_trajectory

    g = read_tum_trajectory(tum_trajectories / "freiburg1_xyz-groundtruth.txt")
    e = read_tum_trajectory(tum_trajectories / "freiburg1_xyz-rgbdslam.txt")
    coverage = P.time_coverage(g.stamps, e.stamps)
    assert P.MIN_TIME_COVERAGE < coverage < 1.0
    assert not P.relative_pose_error(g.stamps, g.poses, e.stamps, e.poses).partial
