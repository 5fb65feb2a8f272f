"""Qualitative rows like the paper's figures: frame, predicted depth, masks, flow, ground truth.

One PNG per (dataset, sequence, frame) picked: a row per table row with a prediction for
that frame. Columns of the depth, pose and masks suites: the input frame, the predicted depth
(inverse depth, so near is bright), the motion masks (K masks as RGB channels), the flow
(magnitude), the ground-truth depth (or the ground-truth instance mask where there is no
depth). Predicted and true inverse depth share a colour scale, predictions median-scaled to
the truth; sparse depth is drawn as dots.

The flow suite's figure has the paper's KITTI 2015 layout (:data:`FLOW_COLUMNS`): frame,
predicted masks, ground-truth objects, predicted flow, ground-truth flow, the flows in the
Middlebury colour coding (:func:`sfmbench.report.flow_color.flow_to_color`) on one scale, the
ground truth's largest motion (as the KITTI devkit draws them); pixels without ground truth black.
matplotlib with the Agg backend.
"""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..io.atomic import atomic_path
from ..suites.spec import Task

COLUMNS = ("frame", "predicted depth", "motion masks", "flow magnitude", "ground truth")
FLOW_COLUMNS = ("frame", "predicted masks", "ground-truth objects", "predicted flow", "ground-truth flow")
#: Pixel size of one panel's longer side in the saved figure (inches at 100 dpi).
PANEL_INCHES = 2.4
DPI = 100
#: Below this fraction of pixels with an estimate, depth is drawn as dots (sparse methods).
SPARSE_FRACTION = 0.05


def _inverse(depth: np.ndarray | None) -> np.ndarray | None:
    if depth is None:
        return None
    d = np.asarray(depth, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(np.isfinite(d) & (d > 0), 1.0 / d, np.nan)
    return inv


def _masks_rgb(masks: np.ndarray | None) -> np.ndarray | None:
    if masks is None:
        return None
    m = np.asarray(masks, dtype=np.float32)
    rgb = np.zeros(m.shape[1:] + (3,), dtype=np.float32)
    for k in range(min(3, m.shape[0])):
        rgb[..., k] = m[k]
    return rgb


def _objects_rgb(labels: np.ndarray | None) -> np.ndarray | None:
    """HxW object map (0 background, k > 0 object k) -> HxWx3 float: background black, object k
    in matplotlib's tab10 colour k (mod 10)."""
    if labels is None:
        return None
    from matplotlib import colormaps

    lab = np.asarray(labels)
    palette = np.asarray(colormaps["tab10"].colors, dtype=np.float32)
    rgb = palette[np.mod(lab, len(palette))]
    rgb[lab <= 0] = 0.0
    return rgb


def _grid(n_rows: int, columns: tuple[str, ...], image_shape: tuple[int, ...]):
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    aspect = image_shape[0] / image_shape[1]
    fig, axes = plt.subplots(n_rows, len(columns), squeeze=False,
                             figsize=(PANEL_INCHES * len(columns), PANEL_INCHES * aspect * n_rows + 0.6))
    for r in range(n_rows):
        for c in range(len(columns)):
            axes[r, c].set_xticks([])
            axes[r, c].set_yticks([])
            if r == 0:
                axes[r, c].set_title(columns[c], fontsize=8)
    return plt, fig, axes


def _save(plt, fig, path: Path, title: str, axes, labels) -> None:
    for r, label in enumerate(labels):
        axes[r, 0].set_ylabel(label, fontsize=7, rotation=0, ha="right", va="center")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=DPI, format="png")
    plt.close(fig)


def _na(ax) -> None:
    ax.text(0.5, 0.5, "n/a", ha="center", va="center", transform=ax.transAxes, color="grey")


def write_flow_figure(path: Path, title: str, image: np.ndarray, rows: Mapping[str, object],
                      gt_flow: np.ndarray | None, gt_objects: np.ndarray | None) -> None:
    """The flow suite's figure (:data:`FLOW_COLUMNS`). ``rows``: row label -> Prediction;
    ``gt_flow`` HxWx2 px (NaN = no ground truth), ``gt_objects`` HxW (0 background, k > 0 object k)."""
    from .flow_color import flow_to_color

    labels = list(rows) or ["(no prediction)"]
    plt, fig, axes = _grid(len(labels), FLOW_COLUMNS, image.shape)
    max_flow = None
    if gt_flow is not None and np.isfinite(gt_flow).all(axis=-1).any():
        max_flow = float(np.nanmax(np.linalg.norm(gt_flow, axis=-1)))
    gt_panel = None if gt_flow is None else flow_to_color(np.nan_to_num(gt_flow), np.isfinite(gt_flow).all(axis=-1),
                                                          max_flow=max_flow)
    for r, label in enumerate(labels):
        pred = rows.get(label)
        flow = getattr(pred, "flow", None)
        panels = [image, _masks_rgb(getattr(pred, "masks", None)), _objects_rgb(gt_objects),
                  None if flow is None else flow_to_color(flow, max_flow=max_flow), gt_panel]
        for c, panel in enumerate(panels):
            ax = axes[r, c]
            if panel is None:
                _na(ax)
            else:
                ax.imshow(panel if panel.dtype == np.uint8 else np.clip(panel, 0, 1), interpolation="nearest")
    _save(plt, fig, path, title, axes, labels)


def write_figure(path: Path, title: str, image: np.ndarray, rows: Mapping[str, object], gt_depth, gt_mask) -> None:
    """``rows``: row label -> Prediction (depth/masks/flow, any may be None)."""
    labels = list(rows) or ["(no prediction)"]
    plt, fig, axes = _grid(len(labels), COLUMNS, image.shape)
    gt_panel = _inverse(gt_depth) if gt_depth is not None else (None if gt_mask is None else np.asarray(gt_mask))
    # Predicted and true inverse depth share one colour scale (the truth's 2..98 % range); a
    # method that is only up to scale is shown after median scaling to the truth.
    lim = None
    if gt_depth is not None and np.isfinite(gt_panel).any():
        lim = tuple(np.nanpercentile(gt_panel, (2, 98)))
    for r, label in enumerate(labels):
        pred = rows.get(label)
        inv = _inverse(getattr(pred, "depth", None))
        if inv is not None and gt_depth is not None:
            both = np.isfinite(inv) & np.isfinite(gt_panel)
            if both.any():
                inv = inv * (np.median(gt_panel[both]) / np.median(inv[both]))
        panels = [image, inv, _masks_rgb(getattr(pred, "masks", None)),
                  None if getattr(pred, "flow", None) is None else np.linalg.norm(pred.flow, axis=-1), gt_panel]
        for c, panel in enumerate(panels):
            ax = axes[r, c]
            if panel is None:
                _na(ax)
            elif panel.ndim == 3:
                img = panel if panel.dtype == np.uint8 else np.clip(panel, 0, 1)
                ax.imshow(img)
            elif c in (1, 4) and np.isfinite(panel).mean() < SPARSE_FRACTION:   # sparse depth: dots
                v, u = np.nonzero(np.isfinite(panel))
                ax.imshow(np.zeros(panel.shape + (3,)) + 0.9)
                ax.scatter(u, v, c=panel[v, u], s=4, cmap="magma", vmin=lim[0] if lim else None,
                           vmax=lim[1] if lim else None)
            else:
                kw = {"vmin": lim[0], "vmax": lim[1]} if (lim and c in (1, 4) and gt_depth is not None) else {}
                ax.imshow(panel, cmap="magma" if c in (1, 4) else "viridis", **kw)
    _save(plt, fig, path, title, axes, labels)


def write_figures(run, out_dir: Path) -> list[Path]:
    """Figures for the first frame with ground truth of the first ``profile.figures`` sequences per dataset."""
    written = []
    n_seq = max(0, int(run.profile.figures))
    for fmt, seqs in run.test_sets.items():
        for seq in seqs[:n_seq]:
            index = 0
            frame = seq.frames[index]
            rows = {}
            for row in run.rows:
                preds = run.predictions.get((row.spec.label, fmt, seq.name))
                if preds:
                    rows[row.spec.label] = preds[index]
            if not rows:
                continue
            path = out_dir / "figures" / f"{fmt}_{seq.name}_{frame.name}.png"
            title = f"{run.suite.name}: {fmt} / {seq.name} / {frame.name}"
            if run.suite.task is Task.FLOW:
                write_flow_figure(path, title, frame.image, rows, frame.flow, frame.instance_mask)
            else:
                write_figure(path, title, frame.image, rows, frame.depth, frame.instance_mask)
            written.append(path)
    return written
