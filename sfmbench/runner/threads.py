"""The CPU thread count, where it changes a method's predictions (part of their cache key).

torch's CPU kernels split reductions (convolutions, matrix products, the optimizer's sums) over
``torch.get_num_threads()`` threads, so a network trained and run with another thread count
gives predictions that differ in the last digits; a run resumed under another count would mix
them. The classical rows (OpenCV, COLMAP, numpy floors) give the same numbers at any count.

A method says which it is with ``Method.threads_change_results``: True (SfM-Net), False (the
floors and classical baselines), or None (the default: a method that ``learns`` is assumed to
train with torch, so it is keyed by the count; one that does not learn is not).
"""
from __future__ import annotations


def threads_change_results(method) -> bool:
    """Whether ``method``'s predictions depend on the CPU thread count (see the module docstring)."""
    declared = getattr(method, "threads_change_results", None)
    return bool(method.learns) if declared is None else bool(declared)


def thread_count() -> int:
    """torch's intra-op CPU thread count now (torch is a dependency of sfmbench)."""
    import torch

    return int(torch.get_num_threads())
