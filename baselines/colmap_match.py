"""COLMAP's exhaustive matching in a process of its own, so that Ctrl-C (SIGINT) ends it at once.

pycolmap's exhaustive matcher checks for an interrupt only between blocks of
``ExhaustivePairingOptions.block_size`` images (50), and :mod:`sfmbench.baselines.colmap` matches
exhaustively only sequences of up to ``exhaustive_max_frames`` frames (30): one block, so an
interrupt waited for the whole stage, and a ``CancellationToken`` is not honoured within a
block either. A smaller block would check sooner but changes the order in which the pairs are
verified, and with it the verified geometries. So the same call with the same options runs in
a child Python (the same results: the verification is seeded by the options, not by the
parent's state); the parent waits for it and, interrupted, kills it and re-raises. The child
inherits file descriptors 1 and 2, so its COLMAP log goes where the parent's goes (the
sequence's ``colmap.log``); a killed child leaves a database that the next run removes.

    python -m sfmbench.baselines.colmap_match DATABASE CONFIG_JSON SEED
"""
from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

#: The module the child runs (this one, as installed inside the sfmbench namespace).
CHILD_MODULE = "sfmbench.baselines.colmap_match"


def match_exhaustive_in_child(db: Path, cfg: Any, seed: int) -> None:
    """Match every image pair of ``db`` as ``pycolmap.match_exhaustive`` with ``cfg``'s options
    (a :class:`~sfmbench.baselines.colmap.ColmapConfig`) in a child process; RuntimeError when it
    fails; an interrupt (or any exception) while waiting kills the child and propagates."""
    cmd = [sys.executable, "-m", CHILD_MODULE, str(db), json.dumps(asdict(cfg)), str(int(seed))]
    proc = subprocess.Popen(cmd)
    try:
        code = proc.wait()
    except BaseException:
        proc.kill()
        proc.wait()
        raise
    if code != 0:
        raise RuntimeError(f"exhaustive matching failed in its process (exit status {code}; its error is in the log)")


def main(argv: list[str]) -> int:
    """The child: match ``DATABASE`` exhaustively with the options of ``CONFIG_JSON`` and ``SEED``."""
    from .colmap import ColmapConfig, import_pycolmap, matching_options, verification_options

    db, config_json, seed = argv
    cfg = ColmapConfig(**json.loads(config_json))
    pycolmap = import_pycolmap()
    pycolmap.logging.minloglevel = cfg.log_level
    pycolmap.set_random_seed(int(seed))
    pycolmap.match_exhaustive(db, matching_options=matching_options(pycolmap, cfg),
                              verification_options=verification_options(pycolmap, cfg, int(seed)),
                              device=pycolmap.Device.cpu)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
