"""Generator presets as plain data: sizes, frame counts, noise. See
``benchmarks/harness_speed.py synth`` for what each costs."""
from __future__ import annotations

from dataclasses import dataclass, replace


@dataclass(frozen=True)
class Preset:
    """Frame counts per format and the rendering options.

    kitti_*: 416x128 images (KITTI's 1242x375 scaled by ~1/3), ``fx = fy = KITTI_F``.
    tum: 320x240 (freiburg3 intrinsics scaled by 1/2). moseg: 320x240.
    ``noise_sigma`` Gaussian sensor noise in 8-bit levels (0 = off, exact photometric GT);
    ``lighting_change`` relative amplitude of a per-frame global gain (0 = off).
    """

    name: str
    raw_train_drives: int
    raw_test_drives: int
    raw_frames: int
    stereo_pairs: int
    odometry_sequences: int
    odometry_frames: int
    tum_frames: int
    moseg_sequences: int
    moseg_frames: int
    moseg_label_every: int
    noise_sigma: float = 0.0
    lighting_change: float = 0.0


PRESETS: dict[str, Preset] = {
    # For tests: seconds.
    "tiny": Preset(
        name="tiny", raw_train_drives=2, raw_test_drives=1, raw_frames=4, stereo_pairs=2,
        odometry_sequences=1, odometry_frames=4, tum_frames=4, moseg_sequences=3, moseg_frames=6,
        moseg_label_every=5,
    ),
    # What `sfmbench run` uses: all six layouts in about a minute of one core. 40 training drives:
    # with 6, SfM-Net's stereo variant memorised its training pairs (docs/sfmnet_learning.md).
    "default": Preset(
        name="default", raw_train_drives=40, raw_test_drives=6, raw_frames=8, stereo_pairs=8,
        odometry_sequences=2, odometry_frames=16, tum_frames=16, moseg_sequences=3, moseg_frames=16,
        moseg_label_every=5,
    ),
    # The default scenes with the photometric nuisances on: sensor noise and lighting change.
    "noisy": Preset(
        name="noisy", raw_train_drives=40, raw_test_drives=6, raw_frames=8, stereo_pairs=8,
        odometry_sequences=2, odometry_frames=16, tum_frames=16, moseg_sequences=3, moseg_frames=16,
        moseg_label_every=5, noise_sigma=1.5, lighting_change=0.06,
    ),
    # More training data for learned methods (minutes).
    "large": Preset(
        name="large", raw_train_drives=40, raw_test_drives=8, raw_frames=20, stereo_pairs=40,
        odometry_sequences=4, odometry_frames=60, tum_frames=60, moseg_sequences=6, moseg_frames=30,
        moseg_label_every=5,
    ),
}
# The default's scenes and test drives with four times the KITTI raw training drives (160;
# about 8 minutes of one core for kitti_raw): a data-scaling check for learned methods, scored
# on exactly the default's test frames (a drive's layout depends on its split and index only).
PRESETS["more_train"] = replace(PRESETS["default"], name="more_train", raw_train_drives=160)

KITTI_WIDTH, KITTI_HEIGHT = 416, 128
KITTI_F = 241.5          # ~0.58 * width, as KITTI's 721.5 / 1242
KITTI_CX, KITTI_CY = 207.5, 59.0
TUM_WIDTH, TUM_HEIGHT = 320, 240
MOSEG_WIDTH, MOSEG_HEIGHT = 320, 240
MOSEG_F = 288.0
