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


#: The environment variables that size the BLAS and OpenMP thread pools of a process about to
#: start (numpy's OpenBLAS, MKL, Accelerate, numexpr): read once when a library loads.
THREAD_ENV_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "VECLIB_MAXIMUM_THREADS",
                   "NUMEXPR_NUM_THREADS")


def cpu_cores() -> int:
    """The cores this process may run on (its affinity where the system says, else all)."""
    import os

    try:
        return len(os.sched_getaffinity(0)) or 1
    except (AttributeError, OSError):   # not Linux
        return os.cpu_count() or 1


def threads_per_worker(workers: int, cores: int | None = None) -> int:
    """The threads each of ``workers`` processes on one machine gets so that together they do not
    oversubscribe its ``cores`` (default: :func:`cpu_cores`): ``cores // workers``, at least 1."""
    if workers < 1:
        raise ValueError(f"the number of workers must be at least 1, got {workers}")
    return max(1, (cpu_cores() if cores is None else int(cores)) // workers)


def thread_env(n: int) -> dict[str, str]:
    """The environment that sizes a new process's BLAS/OpenMP pools at ``n`` threads."""
    return {name: str(int(n)) for name in THREAD_ENV_VARS}


def apply_threads(n: int) -> None:
    """Use ``n`` CPU threads in this process from now on: torch's intra-op pool and OpenCV's. The
    BLAS pools are sized when numpy loads (:func:`thread_env` for a process about to start)."""
    if int(n) < 1:
        raise ValueError(f"a thread count must be at least 1, got {n}")
    import cv2
    import torch

    if torch.get_num_threads() != int(n):
        torch.set_num_threads(int(n))
    cv2.setNumThreads(int(n))
