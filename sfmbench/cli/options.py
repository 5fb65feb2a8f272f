"""``--data-option FORMAT.KEY=VALUE`` (``sfmbench run``) and ``--option KEY=VALUE``
(``sfmbench data check``): dataset loader options from the command line.

A value is read as an integer, a float, ``true`` / ``false``, or else kept as text (a path,
``none``, ``monodepth``): ``kitti_odometry.camera=0`` gives ``{"kitti_odometry": {"camera": 0}}``.
The option names are checked against the format's loader (``sfmbench.data.loader_options``).
"""
from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from ..errors import InputError


def parse_value(text: str) -> Any:
    """``"0"`` -> 0, ``"0.02"`` -> 0.02, ``"true"`` -> True, anything else as given."""
    low = text.strip().lower()
    if low in ("true", "false"):
        return low == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def parse_key_value(item: str, flag: str) -> tuple[str, Any]:
    """``"KEY=VALUE"`` -> (KEY, parsed VALUE); an InputError naming ``flag`` otherwise."""
    key, sep, value = item.partition("=")
    if not sep or not key.strip() or not value.strip():
        raise InputError(f"{flag} {item!r}: expected KEY=VALUE")
    return key.strip(), parse_value(value.strip())


def parse_data_options(items: Iterable[str] | None) -> dict[str, dict[str, Any]]:
    """``["kitti_odometry.camera=0", ...]`` -> {format: {option: value}}, checked against the loaders."""
    from ..data import FORMATS, check_options

    out: dict[str, dict[str, Any]] = {}
    for item in items or ():
        key, value = parse_key_value(item, "--data-option")
        fmt, dot, name = key.partition(".")
        if not dot or not name:
            raise InputError(f"--data-option {item!r}: expected FORMAT.KEY=VALUE, e.g. kitti_odometry.camera=0")
        if fmt not in FORMATS:
            raise InputError(f"--data-option {item!r}: unknown dataset format {fmt!r} (known: {', '.join(FORMATS)})")
        out.setdefault(fmt, {})[name] = value
    for fmt, options in out.items():
        check_options(fmt, options)
    return out
