"""What the pre-flight check of a dataset costs (``sfmbench.data.preflight``), beside a full
``PIL.Image.verify()`` (every PNG chunk's CRC) and a decode of every image file.

    python benchmarks/preflight_speed.py DIR            # DIR from `sfmbench data synth --out DIR`
    python benchmarks/preflight_speed.py ROOT --format tum_rgbd [--option KEY=VALUE ...]

Prints, per format: the files checked, the seconds of the pre-flight (layout, index files,
every frame's headers; MoSeg also decodes its marked frames) and per file the header read,
``verify()`` and a full decode. Nothing is asserted.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

from PIL import Image

from sfmbench.data import FORMATS, load_dataset, preflight
from sfmbench.io.headers import read_image_header
from sfmbench.types import LazyFrames


def _files(fmt: str, root: Path, options: dict) -> list[Path]:
    out = []
    for seq in load_dataset(fmt, root, **options):
        for frames in (seq.frames, seq.right_frames):
            if isinstance(frames, LazyFrames) and frames.files:
                out += [Path(p) for roles in frames.files for p in roles.values()]
    return sorted({p for p in out if p.suffix.lower() in (".png", ".jpg", ".jpeg", ".ppm", ".pgm")})


def _per_file(fn, files: list[Path]) -> float:
    t0 = time.perf_counter()
    for p in files:
        fn(p)
    return (time.perf_counter() - t0) / max(len(files), 1)


def _verify(p: Path) -> None:
    with Image.open(p) as img:
        img.verify()


def _decode(p: Path) -> None:
    with Image.open(p) as img:
        img.load()


def report(fmt: str, root: Path, options: dict) -> None:
    t0 = time.perf_counter()
    problems = preflight(fmt, root, **options)
    total = time.perf_counter() - t0
    files = _files(fmt, root, options)
    sample = files[:: max(1, len(files) // 200)]
    print(f"{fmt:<18} {len(files):6d} image files  pre-flight {total:7.3f} s ({len(problems)} problems)  per file: "
          f"header {1e3 * _per_file(read_image_header, files):.3f} ms, verify() {1e3 * _per_file(_verify, sample):.3f} ms, "
          f"decode {1e3 * _per_file(_decode, sample):.3f} ms")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("root", type=Path)
    parser.add_argument("--format", default=None, help="one format at ROOT (default: ROOT/<format> for each)")
    parser.add_argument("--option", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    options = dict(item.split("=", 1) for item in args.option)
    if args.format:
        report(args.format, args.root, options)
        return
    for fmt in FORMATS:
        if (args.root / fmt).is_dir():
            report(fmt, args.root / fmt, {})


if __name__ == "__main__":
    main()
