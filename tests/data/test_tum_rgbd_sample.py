"""The real TUM RGB-D freiburg1_xyz sample through the loader: association, depth scale,
intrinsics and distortion, projection, and ``sfmbench evaluate depth`` on it."""
from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image
from scipy.spatial.transform import Rotation

from sfmbench.cli.main import main
from sfmbench.data import load_dataset
from sfmbench.geometry.distortion import project_points, undistort_points

SEQUENCE = "rgbd_dataset_freiburg1_xyz"
#: (rgb stamp, the depth stamp associate.py pairs with it, the nearest ground-truth stamp),
#: read off the sample's rgb.txt, depth.txt and groundtruth.txt.
ASSOCIATION = ((1305031102.175304, 1305031102.160407, 1305031102.1758),
               (1305031102.275326, 1305031102.262886, 1305031102.2758))
#: groundtruth.txt's line at 1305031102.1758: tx ty tz qx qy qz qw.
GT_LINE_FRAME0 = (1.3405, 0.6266, 1.6575, 0.6574, 0.6126, -0.2949, -0.3248)
#: freiburg1 as published by the benchmark.
FR1_FX, FR1_FY, FR1_CX, FR1_CY = 517.3, 516.5, 318.6, 255.3
FR1_K1, FR1_K2, FR1_P1, FR1_P2, FR1_K3 = 0.2624, -0.9531, -0.0054, 0.0026, 1.1633
DEPTH_SCALE = 5000.0
#: A desk scene filmed at arm's length by a Kinect (range about 0.5-4 m).
KINECT_MIN_M, KINECT_MAX_M = 0.5, 4.5
SCENE_MEDIAN_RANGE_M = (0.8, 2.0)
MIN_VALID_FRACTION = 0.5
#: Known pixels (u, v) of frame 0 with valid depth: the centre and a corner region.
CENTRE_PIXEL = (320, 240)
CORNER_PIXEL = (600, 60)


@pytest.fixture(scope="module")
def sequence(tum_rgbd_sample):
    seqs = load_dataset("tum_rgbd", tum_rgbd_sample)
    assert [s.name for s in seqs] == [SEQUENCE]
    return seqs[0]


@pytest.fixture(scope="module")
def frames(sequence):
    return list(sequence.frames)


def test_association_of_the_real_stamps(sequence, frames):
    assert sequence.meta["associated"] == 2 and sequence.meta["with_groundtruth"] == 2
    assert [f.name for f in frames] == ["1305031102.175304", "1305031102.275326"]
    for frame, (rgb, depth, gt) in zip(frames, ASSOCIATION):
        assert frame.timestamp == rgb
        assert frame.meta["depth_timestamp"] == depth
        assert frame.meta["gt_timestamp"] == gt
        assert abs(rgb - depth) < sequence.meta["max_difference"]


def test_ground_truth_pose_is_the_file_line(frames):
    tx, ty, tz, qx, qy, qz, qw = GT_LINE_FRAME0
    pose = frames[0].world_from_cam
    np.testing.assert_allclose(pose[:3, 3], [tx, ty, tz], rtol=0, atol=1e-12)
    np.testing.assert_allclose(pose[:3, :3], Rotation.from_quat([qx, qy, qz, qw]).as_matrix(), atol=1e-9)


def test_depth_is_png_value_over_5000_and_plausible(frames):
    for frame in frames:
        raw = np.asarray(Image.open(frame.meta["depth_path"]))
        assert raw.dtype == np.uint16 and frame.depth.shape == raw.shape == (480, 640)
        np.testing.assert_array_equal(frame.depth, (raw.astype(np.float64) / DEPTH_SCALE).astype(np.float32))
        valid = frame.depth > 0
        assert valid.mean() > MIN_VALID_FRACTION
        d = frame.depth[valid]
        assert KINECT_MIN_M < d.min() and d.max() < KINECT_MAX_M
        assert SCENE_MEDIAN_RANGE_M[0] < np.median(d) < SCENE_MEDIAN_RANGE_M[1]
    u, v = CENTRE_PIXEL
    raw0 = np.asarray(Image.open(frames[0].meta["depth_path"]))
    assert raw0[v, u] == 5287                       # read with PIL
    assert frames[0].depth[v, u] == np.float32(5287 / DEPTH_SCALE) == np.float32(1.0574)


def test_freiburg1_intrinsics_and_distortion(sequence, frames):
    k = sequence.intrinsics
    assert (k.fx, k.fy, k.cx, k.cy, k.width, k.height) == (FR1_FX, FR1_FY, FR1_CX, FR1_CY, 640, 480)
    assert k.distortion == (FR1_K1, FR1_K2, FR1_P1, FR1_P2, FR1_K3)
    assert frames[0].image.shape == (480, 640, 3)


def _by_hand(point):
    """The published model written out: camera point (3,) -> pixel (2,)."""
    x, y = point[0] / point[2], point[1] / point[2]
    r2 = x * x + y * y
    radial = 1 + FR1_K1 * r2 + FR1_K2 * r2**2 + FR1_K3 * r2**3
    xd = x * radial + 2 * FR1_P1 * x * y + FR1_P2 * (r2 + 2 * x * x)
    yd = y * radial + FR1_P1 * (r2 + 2 * y * y) + 2 * FR1_P2 * x * y
    return np.array([FR1_FX * xd + FR1_CX, FR1_FY * yd + FR1_CY])


def test_a_real_3d_point_projects_where_the_published_model_puts_it(sequence, frames):
    import cv2

    k = sequence.intrinsics
    u, v = CORNER_PIXEL
    z = float(frames[0].depth[v, u])
    assert z > 0
    # the 3D point the stored (distorted) pixel sees: undistorted ray times the depth (camera z)
    ideal = undistort_points(np.array([[u, v]], float), k)[0]
    point = np.array([(ideal[0] - k.cx) / k.fx * z, (ideal[1] - k.cy) / k.fy * z, z])
    hand = _by_hand(point)
    ours = project_points(point[None], k)[0]
    theirs = cv2.projectPoints(point[None], np.zeros(3), np.zeros(3), k.matrix, np.array(k.distortion))[0].reshape(2)
    np.testing.assert_allclose(hand, [u, v], atol=1e-6)
    np.testing.assert_allclose(ours, hand, atol=1e-9)
    np.testing.assert_allclose(theirs, hand, atol=1e-9)
    # and the pinhole model alone would miss it by several pixels there
    assert np.linalg.norm(ideal - [u, v]) > 5.0


def _evaluate(capsys, root, pred):
    rc = main(["evaluate", "depth", "--gt", str(root), "--gt-format", "tum_rgbd", "--pred", str(pred),
               "--protocol", "none", "--json"])
    out = capsys.readouterr()
    assert rc == 0, out.err
    return json.loads(out.out)


@pytest.mark.parametrize("scale, abs_rel", [(1.0, 0.0), (1.1, 0.1)])
def test_evaluate_depth_cli_on_the_sample(capsys, tmp_path, tum_rgbd_sample, frames, scale, abs_rel):
    for frame in frames:   # frame key = the RGB file stem (names are unique)
        np.save(tmp_path / f"{frame.name}.npy", (frame.depth * np.float32(scale)).astype(np.float32))
    out = _evaluate(capsys, tum_rgbd_sample, tmp_path)
    assert out["gt_format"] == "tum_rgbd" and out["n_images"] == 2 and out["n_invalid_pred"] == 0
    assert out["n_valid_pixels"] == sum(int((f.depth > 0).sum()) for f in frames)
    assert out["abs_rel"] == pytest.approx(abs_rel, abs=1e-6)
    assert out["rmse_log"] == pytest.approx(np.log(scale), abs=1e-6)
    assert out["a1"] == 1.0
