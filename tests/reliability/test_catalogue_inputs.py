"""Catalogue of malformed inputs: ground-truth files validated (not repaired), test images
checked before anything computes, and bad files for ``sfmbench evaluate pose|depth|masks|flow``.
See catalogue.py for what every case asserts (no traceback, the exit status, the file and line).

``sfmbench run`` cases here are all refused before computing (exit 2); ``evaluate`` cases exit 2
for bad input and 0 where the input is fine or the user opted in (the output then says so).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import sfmbench_test_catalogue as cat  # registered by tests/conftest.py
from sfmbench_test_catalogue import EXIT_BAD_INPUT, EXIT_OK, Case

TUM_SEQ = "tum_rgbd/rgbd_dataset_freiburg3_synth_360"
GT_TXT = f"{TUM_SEQ}/groundtruth.txt"
S15 = "kitti_stereo_2015/training"
S12 = "kitti_stereo_2012/training"
ODO = "kitti_odometry/sequences/00"
MOSEG = "moseg/synth01"
MARKED = f"{MOSEG}/GroundTruth/synth01_01_gt.pgm"
DAT = f"{MOSEG}/GroundTruth/synth01Def.dat"
#: frames of the tiny KITTI scenes (H, W) and of the tiny rooms and MoSeg shots
KITTI_HW, ROOM_HW = (128, 416), (240, 320)


# --- command lines ---------------------------------------------------------------------------

def _run(suite: str, models: str, *extra: str):
    return lambda data, out, tmp: ["run", "--suite", suite, "--profile", "smoke", "--data-root", str(data),
                                   "--models", models, "--out", str(out), "--no-progress", "--no-figures", *extra]


RUN_TUM = _run("tum_pose", "identity_pose", "--sequences", "360,desk")  # the built-in rooms on a --data-root
RUN_DEPTH = _run("kitti_depth", "const_depth,layout_prior")
RUN_ODO = _run("kitti_odometry", "identity_pose")
RUN_MOSEG = _run("moseg_iou", "full_mask")
RUN_FLOW = _run("kitti_flow", "zero_flow")


def _pose(*extra: str, gt: str = "files/gt.txt", est: str = "files/est.txt"):
    return lambda data, out, tmp: ["evaluate", "pose", "--gt", str(data / gt), "--est", str(data / est), *extra]


def _depth(*extra: str, gt: str = "kitti_stereo_2015"):
    return lambda data, out, tmp: ["evaluate", "depth", "--gt", str(data / gt), "--pred", str(data / "pred"), *extra]


def _flow(*extra: str):
    return lambda data, out, tmp: ["evaluate", "flow", "--gt", str(data / S15), "--pred", str(data / "flow"), *extra]


def _masks(*extra: str):
    return lambda data, out, tmp: ["evaluate", "masks", "--gt", str(data / MOSEG), "--pred", str(data / "masks"), *extra]


# --- corruptions -----------------------------------------------------------------------------

def _nothing(data: Path) -> None:
    pass


def _lines(rel: str, fn):
    """Replace the text of ``rel`` by ``fn(lines)`` (a list of its lines)."""
    def corrupt(data: Path) -> None:
        path = data / rel
        path.write_text("\n".join(fn(path.read_text().splitlines())) + "\n")
    return corrupt


def _set(index: int, text_fn):
    """Line ``index`` (0-based) replaced by ``text_fn(lines)``."""
    def fn(lines):
        lines[index] = text_fn(lines)
        return lines
    return fn


def _fields(index: int, **changes):
    """Line ``index`` of a TUM file with some fields replaced (0 = stamp, 1..3 = t, 4..7 = q)."""
    def text(lines):
        fields = lines[index].split()
        for k, v in changes.items():
            fields[int(k[1:])] = v
        return " ".join(fields)
    return _set(index, text)


def _truncate(rel: str, keep: float = 0.5):
    def corrupt(data: Path) -> None:
        path = data / rel
        raw = path.read_bytes()
        path.write_bytes(raw[: int(len(raw) * keep)])
    return corrupt


def _to_8bit(rel: str):
    def corrupt(data: Path) -> None:
        path = data / rel
        arr = np.asarray(Image.open(path)).astype(np.int64)
        Image.fromarray(np.clip(arr // 256, 0, 255).astype(np.uint8)).save(path)
    return corrupt


def _resize(rel: str, factor: float):
    def corrupt(data: Path) -> None:
        path = data / rel
        img = Image.open(path)
        img.load()
        img.resize((int(img.width * factor), int(img.height * factor)), Image.NEAREST).save(path)
    return corrupt


def _to_rgb(rel: str):
    def corrupt(data: Path) -> None:
        path = data / rel
        Image.open(path).convert("RGB").save(path)
    return corrupt


def _mark_unknown(rel: str, value: int, n: int):
    def corrupt(data: Path) -> None:
        path = data / rel
        arr = np.array(Image.open(path))
        arr.reshape(-1)[:n] = value
        Image.fromarray(arr).save(path)
    return corrupt


def _write(rel: str, text: str):
    def corrupt(data: Path) -> None:
        path = data / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return corrupt


def _both(*fns):
    def corrupt(data: Path) -> None:
        for fn in fns:
            fn(data)
    return corrupt


# --- evaluate pose files: the tiny room's ground truth and an estimate at a third of its rate ----

def _pose_files(est_fn=lambda lines: lines, gt_fn=lambda lines: lines):
    def corrupt(data: Path) -> None:
        rows = [ln for ln in (data / GT_TXT).read_text().splitlines() if ln and not ln.startswith("#")]
        (data / "files").mkdir()
        (data / "files" / "gt.txt").write_text("# ground truth\n" + "\n".join(gt_fn(list(rows))) + "\n")
        (data / "files" / "est.txt").write_text("# estimate\n" + "\n".join(est_fn(rows[::3])) + "\n")
    return corrupt


def _repeat(index: int):      # the estimate's line index + 2 (a comment line first) repeats it
    return lambda lines: lines[: index + 1] + [lines[index]] + lines[index + 1:]


def _shift(seconds: float):
    return lambda lines: [f"{float(ln.split()[0]) + seconds:.6f} " + " ".join(ln.split()[1:]) for ln in lines]


def _swap(index: int):
    def fn(lines):
        lines[index], lines[index + 1] = lines[index + 1], lines[index]
        return lines
    return fn


KITTI_EYE = " ".join(f"{v:.6e}" for v in np.eye(4)[:3].ravel())
KITTI_STEP = " ".join(f"{v:.6e}" for v in np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 1.0]]).ravel())
KITTI_MIRROR = " ".join(f"{v:.6e}" for v in np.diag([1.0, 1.0, -1.0, 1.0])[:3].ravel())


def _kitti_files(est_second: str, times: str | None = None):
    return _both(_write("files/gt.kitti", f"{KITTI_EYE}\n{KITTI_STEP}\n{KITTI_EYE}\n"),
                 _write("files/est.kitti", f"{KITTI_EYE}\n{est_second}\n{KITTI_EYE}\n"),
                 _write("files/times.txt", times or "0.0\n0.1\n0.2\n"))


# --- evaluate depth / masks files ------------------------------------------------------------

def _depth_preds(shape_fn=lambda hw: hw, fill=10.0, nan_rows=0, frames=("000000_10", "000001_10")):
    def corrupt(data: Path) -> None:
        (data / "pred").mkdir()
        for name in frames:
            pred = np.full(shape_fn(KITTI_HW), fill, np.float32)
            pred[pred.shape[0] - nan_rows:] = np.nan   # the bottom rows: inside the Garg crop
            np.save(data / "pred" / f"{name}.npy", pred)
    return corrupt


def _mask_preds(shape=(2, *ROOM_HW), value=0.0, first=None):
    def corrupt(data: Path) -> None:
        (data / "masks").mkdir()
        for i, name in enumerate(("synth01_01", "synth01_06")):
            m = np.zeros(shape)
            m[0, :10, :10] = 1.0
            if i == 0 and first is not None:
                m.reshape(-1)[:5] = first
            np.save(data / "masks" / f"{name}.npy", m)
    return corrupt


def _flow_preds(shape=(*KITTI_HW, 2), suffix=".npy", frames=("000000_10", "000001_10"), raw: bytes | None = None):
    def corrupt(data: Path) -> None:
        from sfmbench.io.flow_files import write_flow

        (data / "flow").mkdir()
        for name in frames:
            path = data / "flow" / f"{name}{suffix}"
            if raw is not None:
                path.write_bytes(raw)
            elif suffix == ".npy":
                np.save(path, np.zeros(shape, np.float32))
            else:
                write_flow(path, np.zeros(shape, np.float32))
    return corrupt


def _first_line(rel: str):
    return lambda lines: lines[3]


CASES = [
    # --- TUM groundtruth.txt: validated, not repaired (sfmbench run, refused at load) ----------
    Case("tum-groundtruth-repeated-stamp", ("tum_rgbd",), _lines(GT_TXT, _set(5, lambda ln: ln[4])), RUN_TUM,
         EXIT_BAD_INPUT, ("groundtruth.txt:6: timestamp", "repeats line 5", "tum_rgbd.groundtruth=as_evaluate_rpe")),
    Case("tum-groundtruth-out-of-order", ("tum_rgbd",), _lines(GT_TXT, _swap(4)), RUN_TUM,
         EXIT_BAD_INPUT, ("groundtruth.txt:6: timestamp", "is earlier than line 5's")),
    Case("tum-groundtruth-empty", ("tum_rgbd",), _write(GT_TXT, "# ground truth trajectory\n"), RUN_TUM,
         EXIT_BAD_INPUT, ("groundtruth.txt: no poses",)),
    Case("tum-groundtruth-nan", ("tum_rgbd",), _lines(GT_TXT, _fields(6, f2="nan")), RUN_TUM,
         EXIT_BAD_INPUT, ("groundtruth.txt:7: NaN or inf",)),
    Case("tum-groundtruth-short-line", ("tum_rgbd",), _lines(GT_TXT, _set(6, lambda ln: " ".join(ln[6].split()[:7]))),
         RUN_TUM, EXIT_BAD_INPUT, ("groundtruth.txt:7: expected 8 numbers",)),
    Case("tum-groundtruth-not-a-number", ("tum_rgbd",), _lines(GT_TXT, _fields(6, f1="1,5e")), RUN_TUM,
         EXIT_BAD_INPUT, ("groundtruth.txt:7: expected 8 numbers",)),
    Case("tum-groundtruth-quaternion-off-unit-norm", ("tum_rgbd",),
         _lines(GT_TXT, _fields(6, f4="0.1", f5="0.2", f6="0.3", f7="0.5")), RUN_TUM,
         EXIT_BAD_INPUT, ("groundtruth.txt:7: quaternion (qx qy qz qw) has norm 0.6245",)),
    Case("tum-groundtruth-policy-unknown", (), _nothing,
         lambda d, o, t: RUN_TUM(d, o, t) + ["--data-option", "tum_rgbd.groundtruth=sorted"],
         EXIT_BAD_INPUT, ("groundtruth must be one of strict, as_evaluate_rpe",)),
    # --- TUM rgb.txt / depth.txt -------------------------------------------------------------
    Case("tum-rgb-list-names-a-missing-file", ("tum_rgbd",),
         _lines(f"{TUM_SEQ}/rgb.txt", _set(4, lambda ln: ln[4].split()[0] + " rgb/gone.png")), RUN_TUM,
         EXIT_BAD_INPUT, ("rgb.txt: 1 listed files missing", "rgb/gone.png, line 5")),
    Case("tum-rgb-list-absolute-path", ("tum_rgbd",),
         _lines(f"{TUM_SEQ}/rgb.txt", _set(3, lambda ln: ln[3].split()[0] + " /etc/hostname")), RUN_TUM,
         EXIT_BAD_INPUT, ("rgb.txt:4: '/etc/hostname' is outside the sequence folder",)),
    Case("tum-depth-list-dotdot-path", ("tum_rgbd",),
         _lines(f"{TUM_SEQ}/depth.txt", _set(3, lambda ln: ln[3].split()[0] + " ../desk/" + ln[3].split()[1])),
         RUN_TUM, EXIT_BAD_INPUT, ("depth.txt:4: '../desk/depth/", "is outside the sequence folder")),
    Case("tum-depth-list-repeated-stamp", ("tum_rgbd",),
         _lines(f"{TUM_SEQ}/depth.txt", lambda ln: ln + [ln[3].split()[0] + " " + ln[4].split()[1]]), RUN_TUM,
         EXIT_BAD_INPUT, ("depth.txt:8: timestamp", "repeats line 4")),
    # --- TUM images: checked from their headers before any row runs ----------------------------
    Case("tum-depth-png-8-bit", ("tum_rgbd",), _to_8bit(f"{TUM_SEQ}/depth/1341840359.029742.png"), RUN_TUM,
         EXIT_BAD_INPUT, ("depth/1341840359.029742.png: ground-truth depth must be a single-channel 16-bit PNG",
                          "found before computing anything")),
    Case("tum-depth-png-truncated", ("tum_rgbd",), _truncate(f"{TUM_SEQ}/depth/1341840358.990269.png"), RUN_TUM,
         EXIT_BAD_INPUT, ("depth/1341840358.990269.png: truncated PNG",)),
    Case("tum-rgb-png-truncated", ("tum_rgbd",), _truncate(f"{TUM_SEQ}/rgb/1341840359.066667.png"), RUN_TUM,
         EXIT_BAD_INPUT, ("rgb/1341840359.066667.png: truncated PNG",)),
    Case("tum-rgb-frame-of-another-size", ("tum_rgbd",), _resize(f"{TUM_SEQ}/rgb/1341840359.100000.png", 0.5),
         RUN_TUM, EXIT_BAD_INPUT, ("rgb/1341840359.100000.png: image is 160x120, expected 320x240",)),
    # --- KITTI stereo ground truth and images ------------------------------------------------
    Case("stereo-2015-disparity-8-bit", ("kitti_stereo_2015",), _to_8bit(f"{S15}/disp_occ_0/000000_10.png"),
         RUN_DEPTH, EXIT_BAD_INPUT, ("disp_occ_0/000000_10.png: ground-truth disparity (value / 256) must be a "
                                     "single-channel 16-bit PNG, got a 8-bit grey PNG",)),
    Case("stereo-2015-disparity-half-size", ("kitti_stereo_2015",), _resize(f"{S15}/disp_occ_0/000001_10.png", 0.5),
         RUN_DEPTH, EXIT_BAD_INPUT, ("disp_occ_0/000001_10.png: ground-truth disparity (value / 256) is 208x64, "
                                     "expected 416x128",)),
    Case("stereo-2015-left-image-truncated", ("kitti_stereo_2015",), _truncate(f"{S15}/image_2/000001_10.png"),
         RUN_DEPTH, EXIT_BAD_INPUT, ("image_2/000001_10.png: truncated PNG: no IEND chunk",)),
    Case("stereo-2015-right-image-truncated", ("kitti_stereo_2015",), _truncate(f"{S15}/image_3/000000_11.png", 0.9),
         RUN_DEPTH, EXIT_BAD_INPUT, ("image_3/000000_11.png: truncated PNG",)),
    Case("stereo-2015-flow-truncated", ("kitti_stereo_2015",), _truncate(f"{S15}/flow_occ/000000_10.png"),
         RUN_DEPTH, EXIT_BAD_INPUT, ("flow_occ/000000_10.png: truncated PNG",)),
    Case("stereo-2015-object-map-in-colour", ("kitti_stereo_2015",), _to_rgb(f"{S15}/obj_map/000001_10.png"),
         RUN_DEPTH, EXIT_BAD_INPUT, ("obj_map/000001_10.png: label map must be single-channel",)),
    Case("stereo-2015-frame-of-another-size", ("kitti_stereo_2015",), _resize(f"{S15}/image_2/000000_11.png", 0.5),
         RUN_DEPTH, EXIT_BAD_INPUT, ("image_2/000000_11.png: image is 208x64, expected 416x128",)),
    Case("stereo-2012-disparity-truncated", ("kitti_stereo_2012",), _truncate(f"{S12}/disp_occ/000001_10.png"),
         RUN_DEPTH, EXIT_BAD_INPUT, ("disp_occ/000001_10.png: truncated PNG",)),
    Case("odometry-image-truncated", ("kitti_odometry",), _truncate(f"{ODO}/image_2/000002.png"), RUN_ODO,
         EXIT_BAD_INPUT, ("image_2/000002.png: truncated PNG",)),
    Case("odometry-image-empty-file", ("kitti_odometry",), _write(f"{ODO}/image_2/000001.png", ""), RUN_ODO,
         EXIT_BAD_INPUT, ("image_2/000001.png: empty file",)),
    # --- MoSeg ---------------------------------------------------------------------------------
    Case("moseg-marked-value-not-in-the-dat", ("moseg",), _mark_unknown(MARKED, 7, 33), RUN_MOSEG,
         EXIT_BAD_INPUT, ("synth01_01_gt.pgm: 33 of 76800 pixels have values that synth01Def.dat does not define "
                          "(grey 7: 33 px", "moseg.unknown_values=background")),
    Case("moseg-dat-names-a-missing-marked-frame", ("moseg",),
         _lines(DAT, lambda ln: [("gone_gt.pgm" if x == "synth01_01_gt.pgm" else x) for x in ln]), RUN_MOSEG,
         EXIT_BAD_INPUT, ("synth01Def.dat: frame 0 names 'gone_gt.pgm'", "does not exist")),
    Case("moseg-dat-names-a-path-outside", ("moseg",),
         _lines(DAT, lambda ln: [("../../synth02/GroundTruth/synth02_01_gt.pgm" if x == "synth01_01_gt.pgm" else x)
                                 for x in ln]), RUN_MOSEG,
         EXIT_BAD_INPUT, ("synth01Def.dat:30: '../../synth02/GroundTruth/synth02_01_gt.pgm' is outside the dataset",)),
    Case("moseg-bmf-names-a-path-outside", ("moseg",),
         _write(f"{MOSEG}/synth01.bmf", "2 1\nsynth01_01.ppm\n/tmp/synth01_02.ppm\n"), RUN_MOSEG,
         EXIT_BAD_INPUT, ("synth01.bmf:3: '/tmp/synth01_02.ppm' is outside the dataset",)),
    Case("moseg-frame-truncated", ("moseg",), _truncate(f"{MOSEG}/synth01_02.ppm"), RUN_MOSEG,
         EXIT_BAD_INPUT, ("synth01_02.ppm: truncated PGM/PPM",)),
    Case("moseg-marked-frame-truncated", ("moseg",), _truncate(MARKED), RUN_MOSEG,
         EXIT_BAD_INPUT, ("synth01_01_gt.pgm: truncated PGM/PPM",)),
    # --- evaluate pose -------------------------------------------------------------------------
    Case("pose-estimate-repeated-stamp", (), _pose_files(est_fn=_repeat(10)), _pose(),
         EXIT_BAD_INPUT, ("est.txt:13: timestamp", "repeats line 12", "--as-evaluate-rpe")),
    Case("pose-estimate-out-of-order", (), _pose_files(est_fn=_swap(3)), _pose(),
         EXIT_BAD_INPUT, ("est.txt:6: timestamp", "is earlier than line 5's")),
    Case("pose-ground-truth-repeated-stamp", (), _pose_files(gt_fn=_repeat(40)), _pose(),
         EXIT_BAD_INPUT, ("gt.txt:43: timestamp", "repeats line 42")),
    Case("pose-repeated-stamp-read-as-evaluate-rpe", (), _pose_files(est_fn=_repeat(10)), _pose("--as-evaluate-rpe"),
         EXIT_OK, ("est.txt read as evaluate_rpe.py does", "1 repeated-stamp line(s) dropped")),
    Case("pose-estimate-covers-a-third", (), _pose_files(est_fn=lambda ln: ln[: len(ln) // 3]), _pose(),
         EXIT_BAD_INPUT, ("the estimate covers 31.", "% of the ground truth's time span", "--allow-partial")),
    Case("pose-estimate-covers-a-third-allowed", (), _pose_files(est_fn=lambda ln: ln[: len(ln) // 3]),
         _pose("--allow-partial"), EXIT_OK, ("(partial)", "est.txt covers 31.")),
    Case("pose-estimate-nan", (), _pose_files(est_fn=_fields(4, f3="nan")), _pose(),
         EXIT_BAD_INPUT, ("est.txt:6: NaN or inf",)),
    Case("pose-estimate-quaternion-scaled", (), _pose_files(est_fn=_fields(2, f7="2.0")), _pose(),
         EXIT_BAD_INPUT, ("est.txt:4: quaternion (qx qy qz qw) has norm",)),
    Case("pose-estimate-on-another-clock", (), _pose_files(est_fn=_shift(1000.0)), _pose(),
         EXIT_BAD_INPUT, ("too few overlapping timestamps", "are these the right files?")),
    Case("pose-kitti-estimate-with-a-reflection", (), _kitti_files(KITTI_MIRROR),
         _pose("--format", "kitti", gt="files/gt.kitti", est="files/est.kitti"),
         EXIT_BAD_INPUT, ("est.kitti:2: the 3x3 block is a reflection",)),
    Case("pose-kitti-times-not-increasing", (), _kitti_files(KITTI_STEP, "0.0\n0.2\n0.1\n"),
         lambda d, o, t: _pose("--format", "kitti", "--times", str(d / "files/times.txt"), gt="files/gt.kitti",
                               est="files/est.kitti")(d, o, t),
         EXIT_BAD_INPUT, ("times.txt:3: timestamp 0.100000 does not follow line 2's",)),
    # --- evaluate depth ------------------------------------------------------------------------
    Case("depth-prediction-transposed", (), _depth_preds(lambda hw: hw[::-1]), _depth(),
         EXIT_BAD_INPUT, ("pred/000000_10.npy: prediction is 416x128 (HxW) (a transposed map), the ground truth "
                          "of 000000_10 is 128x416",)),
    Case("depth-prediction-of-another-aspect", (), _depth_preds(lambda hw: (hw[0] // 2 + 3, hw[1] // 2)), _depth(),
         EXIT_BAD_INPUT, ("pred/000000_10.npy: prediction is 67x208 (HxW), the ground truth of 000000_10 is 128x416",)),
    Case("depth-prediction-half-size-is-resized", (), _depth_preds(lambda hw: (hw[0] // 2, hw[1] // 2)), _depth(),
         EXIT_OK, ("2 images",)),
    Case("depth-prediction-any-size-asked-for", (), _depth_preds(lambda hw: hw[::-1]), _depth("--any-size"),
         EXIT_OK, ("--any-size: 2 prediction(s)", "e.g. 000000_10")),
    Case("depth-nan-predictions-counted-and-excluded", (), _depth_preds(nan_rows=40), _depth(),
         EXIT_OK, ("excluded and are counted in n_invalid_pred", "000000_10")),
    Case("depth-nan-predictions-strict", (), _depth_preds(nan_rows=40), _depth("--strict"),
         EXIT_BAD_INPUT, ("000000_10:", "NaN, infinite or non-positive predicted depth")),
    Case("depth-prediction-file-truncated", (), _both(_depth_preds(), _truncate("pred/000001_10.npy", 0.3)), _depth(),
         EXIT_BAD_INPUT, ("pred/000001_10.npy: cannot read",)),
    Case("depth-prediction-8-bit-png", (), _both(_depth_preds(frames=("000000_10",)),
                                                lambda d: Image.fromarray(np.zeros(KITTI_HW, np.uint8)).save(
                                                    d / "pred" / "000001_10.png")), _depth(),
         EXIT_BAD_INPUT, ("pred/000001_10.png: expected a 16-bit PNG",)),
    Case("depth-ground-truth-disparity-8-bit", ("kitti_stereo_2015",),
         _both(_depth_preds(), _to_8bit(f"{S15}/disp_occ_0/000001_10.png")), _depth(),
         EXIT_BAD_INPUT, ("disp_occ_0/000001_10.png: expected a single-channel 16-bit PNG",)),
    # --- evaluate flow -------------------------------------------------------------------------
    Case("flow-fine", (), _flow_preds(), _flow(), EXIT_OK, ("Fl (%)",)),
    Case("flow-prediction-transposed", (), _flow_preds(shape=(KITTI_HW[1], KITTI_HW[0], 2)), _flow(),
         EXIT_BAD_INPUT, ("flow/000000_10.npy is 128x416 (WxH)", "is 416x128: expected the ground truth's size")),
    Case("flow-prediction-one-channel", (), _flow_preds(shape=(*KITTI_HW, 1)), _flow(),
         EXIT_BAD_INPUT, ("flow/000000_10.npy: expected an HxWx2 flow array", "(128, 416, 1)")),
    Case("flow-flo-wrong-magic", (), _flow_preds(suffix=".flo", raw=b"FLOW" + bytes(16)), _flow(),
         EXIT_BAD_INPUT, ("flow/000000_10.flo", "magic")),
    Case("flow-prediction-missing", (), _flow_preds(frames=("000000_10",)), _flow(),
         EXIT_BAD_INPUT, ("000001_10",)),
    Case("flow-ground-truth-8-bit", ("kitti_stereo_2015",), _both(_flow_preds(), _to_8bit(f"{S15}/flow_occ/000001_10.png")),
         _flow(), EXIT_BAD_INPUT, ("flow_occ/000001_10.png",)),
    Case("flow-run-ground-truth-truncated", ("kitti_stereo_2015",), _truncate(f"{S15}/flow_occ/000000_10.png"),
         RUN_FLOW, EXIT_BAD_INPUT, ("flow_occ/000000_10.png", "truncated")),
    # --- evaluate masks ------------------------------------------------------------------------
    Case("masks-fine", (), _mask_preds(), _masks(), EXIT_OK, ("MoSeg best-match IoU",)),
    Case("masks-values-outside-0-1", (), _mask_preds(first=255.0), _masks(),
         EXIT_BAD_INPUT, ("masks/synth01_01.npy: mask values lie in [0, 255], expected [0, 1]",)),
    Case("masks-nan", (), _mask_preds(first=np.nan), _masks(),
         EXIT_BAD_INPUT, ("masks/synth01_01.npy: 5 mask values are NaN or infinite",)),
    Case("masks-transposed", (), _mask_preds(shape=(2, *ROOM_HW[::-1])), _masks(),
         EXIT_BAD_INPUT, ("masks/synth01_01.npy: masks of synth01_01 are 240x320 (transposed), the frame is 320x240",)),
    Case("masks-ground-truth-value-not-in-the-dat", ("moseg",), _both(_mask_preds(), _mark_unknown(MARKED, 9, 4)),
         _masks(), EXIT_BAD_INPUT, ("synth01_01_gt.pgm: 4 of 76800 pixels", "grey 9: 4 px")),
]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_catalogue_inputs(case, tiny_data, tmp_path, capsys):
    cat.check_case(case, tiny_data, tmp_path, capsys)
