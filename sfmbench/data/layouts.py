"""The official on-disk layouts, as text trees printed by ``sfmbench data check``, and the
small helpers every loader uses to report layout problems the same way."""
from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path

from ..errors import DatasetError

KITTI_RAW = """\
ROOT/                                        (KITTI raw, as downloaded and unzipped)
  <date>/                                    e.g. 2011_09_26
    calib_cam_to_cam.txt                     P_rect_02, P_rect_03, R_rect_00 (S_rect_02)
    calib_velo_to_cam.txt                    R, T (needed for velodyne_points and oxts poses)
    calib_imu_to_velo.txt                    R, T (needed for oxts poses)
    <date>_drive_<nnnn>_sync/
      image_02/data/<10 digits>.png          left colour camera (frames)
      image_02/timestamps.txt                optional, one line per frame index
      image_03/data/<10 digits>.png          right colour camera (stereo partner)
      velodyne_points/data/<10 digits>.bin   optional, projected into camera 2 (camera z)
      proj_depth/velodyne/image_02/*.png|npz optional, uint16 PNG / 256 or npz key velodyne_depth
      proj_depth/groundtruth/image_02/*.png  optional, annotated depth, uint16 PNG / 256
      oxts/data/<10 digits>.txt              optional, GPS/IMU packets -> world_from_cam
  splits/<name>.txt                          optional: '<date>/<drive> <frame> [l|r]' lines"""

KITTI_STEREO_2012 = """\
ROOT/                                        (KITTI stereo/flow 2012)
  training/
    colored_0/<6 digits>_10.png, _11.png     left colour frames t, t+1
    colored_1/<6 digits>_10.png, _11.png     right colour frames
    disp_occ/<6 digits>_10.png               disparity uint16 / 256, 0 = invalid
    disp_noc/<6 digits>_10.png               (option disparity='noc')
    flow_occ/<6 digits>_10.png               optional, KITTI 16-bit flow
    calib/<6 digits>.txt                     P0: .. P3: (P2 = colored_0, P3 = colored_1)"""

KITTI_STEREO_2015 = """\
ROOT/                                        (KITTI stereo/flow/scene flow 2015)
  training/
    image_2/<6 digits>_10.png, _11.png       left colour frames t, t+1
    image_3/<6 digits>_10.png, _11.png       right colour frames
    disp_occ_0/<6 digits>_10.png             disparity uint16 / 256, 0 = invalid
    disp_noc_0/<6 digits>_10.png             (option disparity='noc')
    flow_occ/<6 digits>_10.png               optional, KITTI 16-bit flow
    obj_map/<6 digits>_10.png                optional, 0 background, k > 0 object k
    calib_cam_to_cam/<6 digits>.txt          P_rect_02, P_rect_03"""

KITTI_ODOMETRY = """\
ROOT/                                        (KITTI odometry)
  sequences/<NN>/
    image_2/<6 digits>.png                   colour camera 2 (taken by default where present)
    image_0/<6 digits>.png                   grey camera 0 (the grey archive; taken without image_2)
    image_1/, image_3/                       the right cameras (option camera=1 / 3)
    calib.txt                                P0: .. P3: (and Tr:)
    times.txt                                one timestamp (s) per frame
  poses/<NN>.txt                             12 numbers a line: world_from_cam0 3x4 (sequences 00-10;
                                             the test sequences 11-21 have none)"""

TUM_RGBD = """\
ROOT/                                        (TUM RGB-D; ROOT may also be one sequence folder)
  rgbd_dataset_freiburg<N>_<scene>/
    rgb.txt                                  '<timestamp> rgb/<timestamp>.png' lines
    depth.txt                                '<timestamp> depth/<timestamp>.png' lines
    groundtruth.txt                          optional, '<t> tx ty tz qx qy qz qw' lines
    rgb/<timestamp>.png                      640x480 colour
    depth/<timestamp>.png                    16-bit, metres = value / 5000, 0 = missing"""

MOSEG = """\
ROOT/                                        (FBMS-59 / BMS-26; ROOT may also be one sequence)
  <seq>/
    <seq>_<NN>.jpg|ppm|png                   frames in order ('<seq>.bmf' list used if present)
    GroundTruth/
      <seq>Def.dat                           definition file: regions and their grey/colour
                                             values, labelled frame numbers, file names
      <files named in the .dat>.pgm|ppm|png  marked frames (only the .dat's values; option
                                             unknown_values=background counts others as background)"""


def layout_problem_message(fmt: str, root: Path, problems: Iterable[str], layout: str) -> str:
    """One message: what is wrong, then the expected layout."""
    lines = [f"{root}: not a {fmt} dataset:"]
    lines += [f"  - {p}" for p in problems]
    lines += ["expected layout:", layout]
    return "\n".join(lines)


def outside_problem(index: Path, line: int, name: str, where: str, expected: str) -> str | None:
    """The problem with a path that an index file (``index``, at ``line``) names: an absolute path
    or one with ``..`` points outside the dataset (``where``: outside what; ``expected``: what it
    should be, e.g. "a path relative to it, like rgb/<timestamp>.png"). None = fine."""
    p = Path(name)
    if not (p.is_absolute() or ".." in p.parts):
        return None
    return f"{index}:{line}: {name!r} is outside {where} (an absolute path or '..'); expected {expected}"


def raise_if_problems(fmt: str, root: Path, problems: list[str], layout: str) -> None:
    """Raise one DatasetError listing ``problems`` with ``layout`` when there are any."""
    if problems:
        raise DatasetError(layout_problem_message(fmt, root, problems, layout))


def check_sequence_folders(root: Path, folders: list[Path], none_found: str,
                           sequence_problems: Callable[[Path], list[str]]) -> list[str]:
    """The ``check`` of a loader whose root holds sequence folders: root problems first, then
    ``none_found`` when ``folders`` is empty, else every folder's ``sequence_problems``."""
    problems = root_problems(root)
    if problems:
        return problems
    if not folders:
        return [none_found]
    for folder in folders:
        problems += sequence_problems(folder)
    return problems


def root_problems(root: Path) -> list[str]:
    """Problems with the root folder itself (missing, not a folder)."""
    if not root.exists():
        return [f"folder {root} does not exist"]
    if not root.is_dir():
        return [f"{root} is not a folder"]
    return []


def image_size(path: Path) -> tuple[int, int]:
    """(width, height) from an image file's header (the pixels are not decoded)."""
    from PIL import Image

    try:
        with Image.open(path) as img:
            return img.size
    except Exception as exc:  # PIL raises several types for damaged headers
        raise DatasetError(f"{path}: cannot read image header ({exc}); expected a PNG/JPEG/PPM/PGM image") from exc


def read_frame_image(path: Path, width: int, height: int):
    """HxWx3 uint8 RGB from ``path`` (:func:`sfmbench.io.images.read_rgb`), checked to be
    ``width`` x ``height`` (the size the sequence's intrinsics are for)."""
    from ..io.images import read_rgb

    image = read_rgb(path)
    if image.shape[:2] != (int(height), int(width)):
        raise DatasetError(f"{path}: image is {image.shape[1]}x{image.shape[0]}, expected {width}x{height} "
                           "like the sequence's first frame (one camera, one size)")
    return image


def select_sequences(folders: list[Path], split: str | Path | None, *, root: Path, where: Path | None = None) -> list[Path]:
    """The sequence folders a split selects (see :func:`read_name_list`), in the split's order.

    A name the split lists but ``folders`` lacks is a DatasetError naming the split and ``where``
    (default ``root``), the folder that was searched.
    """
    wanted = read_name_list(split, root=root)
    if wanted is None:
        return folders
    by_name = {f.name: f for f in folders}
    unknown = [w for w in wanted if w not in by_name]
    if unknown:
        raise DatasetError(f"split {split}: sequences not found under {where or root}: {', '.join(unknown)}")
    return [by_name[w] for w in wanted]


def read_name_list(split: str | Path | None, *, root: Path | None = None, folder: str = "splits") -> list[str] | None:
    """Sequence names a split selects: None (all), a file with one name a line, a comma list,
    or a split name resolved to ``root/<folder>/<name>.txt``. '#' lines and blanks are skipped."""
    if split is None:
        return None
    path = Path(split)
    if not path.is_file() and root is not None and (root / folder / f"{split}.txt").is_file():
        path = root / folder / f"{split}.txt"
    if path.is_file():
        names = []
        for line in path.read_text(encoding="utf-8").splitlines():
            line = line.strip()
            if line and not line.startswith("#"):
                names.append(line.split()[0])
        return names
    text = str(split)
    if "/" in text or text.endswith(".txt"):
        raise DatasetError(f"{split}: split file not found")
    return [n.strip() for n in text.split(",") if n.strip()]
