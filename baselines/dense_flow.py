"""``opencv_flow``: classical dense optical flow from OpenCV, nothing learned.

Two algorithms (the ``algorithm`` option), each on the 8-bit grey images of frames i and i+1:

* ``dis``: Dense Inverse Search (Kroeger et al., ECCV 2016), ``cv2.DISOpticalFlow`` at its
  ``medium`` preset (patch inverse search on a pyramid, then variational refinement);
* ``farneback``: Farneback's polynomial expansion (SCIA 2003), ``cv2.calcOpticalFlowFarneback``
  with a 4-level pyramid at scale 0.5, 15 px windows, 3 iterations, polynomial neighbourhood 5
  and sigma 1.2 (OpenCV's sample settings, one level deeper for street motion).

Output: ``Prediction.flow`` HxWx2 float32 pixels from frame i to i+1 for every pair (None for
the last frame), dense and finite.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..models.base import FitContext, Method
from ..scale import Scale
from ..types import Capability, Prediction, Sequence, Supervision
from .features import to_gray_u8

ALGORITHMS = ("dis", "farneback")
DIS_PRESET = "medium"
#: cv2.calcOpticalFlowFarneback(pyr_scale, levels, winsize, iterations, poly_n, poly_sigma, flags)
FARNEBACK_PARAMS = {"pyr_scale": 0.5, "levels": 4, "winsize": 15, "iterations": 3, "poly_n": 5,
                    "poly_sigma": 1.2, "flags": 0}


def dense_flow(gray0: np.ndarray, gray1: np.ndarray, algorithm: str = "dis") -> np.ndarray:
    """HxWx2 float32 flow (pixels) from HxW uint8 ``gray0`` to ``gray1`` (``algorithm``: see module doc)."""
    import cv2

    g0, g1 = np.asarray(gray0), np.asarray(gray1)
    if g0.ndim != 2 or g0.dtype != np.uint8 or g1.dtype != np.uint8:
        raise ValueError(f"dense_flow takes HxW uint8 grey images, got {g0.shape} {g0.dtype} and {g1.dtype}")
    if g0.shape != g1.shape:
        raise ValueError(f"frames differ in size: {g0.shape} vs {g1.shape}")
    if algorithm == "dis":
        preset = getattr(cv2, f"DISOPTICAL_FLOW_PRESET_{DIS_PRESET.upper()}")
        return cv2.DISOpticalFlow_create(preset).calc(g0, g1, None).astype(np.float32)
    if algorithm == "farneback":
        return cv2.calcOpticalFlowFarneback(g0, g1, None, **FARNEBACK_PARAMS).astype(np.float32)
    raise ValueError(f"dense_flow: algorithm must be one of {', '.join(ALGORITHMS)}, got {algorithm!r}")


@dataclass(frozen=True)
class DenseFlowConfig:
    algorithm: str = "dis"

    def __post_init__(self) -> None:
        if self.algorithm not in ALGORITHMS:
            raise ValueError(f"opencv_flow: algorithm must be one of {', '.join(ALGORITHMS)}, got {self.algorithm!r}")


class OpenCVFlow(Method):
    """Dense optical flow of every consecutive pair (DIS or Farneback)."""

    name = "opencv_flow"
    capabilities = frozenset({Capability.FLOW})
    supervision = frozenset({Supervision.NONE})
    pose_scale = Scale.NONE
    depth_scale = Scale.NONE

    def __init__(self, **config: Any):
        self.cfg = DenseFlowConfig(**config)

    def config(self) -> dict[str, Any]:
        params = {"dis_preset": DIS_PRESET} if self.cfg.algorithm == "dis" else {"farneback": dict(FARNEBACK_PARAMS)}
        return {"name": self.name, **asdict(self.cfg), **params}

    def predict(self, sequence: Sequence, ctx: FitContext) -> list[Prediction]:
        out: list[Prediction] = []
        prev = None
        for frame in sequence.frames:
            gray = to_gray_u8(frame.image)
            if prev is not None:
                out.append(Prediction(flow=dense_flow(prev, gray, self.cfg.algorithm)))
            prev = gray
        return out + [Prediction()] * (len(sequence.frames) - len(out))   # the last frame starts no pair
