import numpy as np
import pytest

from sfmbench.cli.main import main
from sfmbench.errors import DatasetError, PluginError
from sfmbench.io.atomic import atomic_path, write_json
from sfmbench.io.images import read_png_u16, read_rgb, write_png_u16, write_rgb
from sfmbench.registry import available_models, create_model


def test_png_round_trips(tmp_path):
    rgb = np.random.default_rng(0).integers(0, 256, (5, 7, 3), dtype=np.uint8)
    write_rgb(tmp_path / "a.png", rgb)
    assert np.array_equal(read_rgb(tmp_path / "a.png"), rgb)
    u16 = np.random.default_rng(1).integers(0, 65536, (5, 7), dtype=np.uint16)
    write_png_u16(tmp_path / "d.png", u16)
    assert np.array_equal(read_png_u16(tmp_path / "d.png"), u16)
    u16x3 = np.random.default_rng(2).integers(0, 65536, (5, 7, 3), dtype=np.uint16)
    write_png_u16(tmp_path / "f.png", u16x3)
    assert np.array_equal(read_png_u16(tmp_path / "f.png", channels=3), u16x3)


def test_truncated_png_names_the_file(tmp_path):
    write_rgb(tmp_path / "a.png", np.zeros((64, 64, 3), np.uint8) + np.arange(64, dtype=np.uint8)[:, None, None])
    data = (tmp_path / "a.png").read_bytes()
    (tmp_path / "cut.png").write_bytes(data[: len(data) // 2])
    with pytest.raises(DatasetError, match="cut.png"):
        read_rgb(tmp_path / "cut.png")
    with pytest.raises(DatasetError, match="not found"):
        read_rgb(tmp_path / "missing.png")


def test_atomic_write_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "r.json"
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            open(tmp, "w").write("partial")
            raise RuntimeError("killed")
    assert list(tmp_path.iterdir()) == []
    write_json(target, {"a": np.float32(1.5)})
    assert target.read_text().strip().startswith("{")


def test_atomic_write_gives_the_permissions_of_a_plain_open(tmp_path):
    # mkstemp makes its file private (0600); a result others on the machine read must not be
    import os
    old = os.umask(0o022)
    try:
        write_json(tmp_path / "r.json", {"a": 1})
    finally:
        os.umask(old)
    assert (tmp_path / "r.json").stat().st_mode & 0o777 == 0o644


def test_registry_unknown_name_suggests_close_match():
    assert "const_depth" in available_models()
    with pytest.raises(PluginError, match="did you mean const_depth"):
        create_model("const_dept")


def test_cli_help_lists_subcommands(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    assert "usage: sfmbench" in capsys.readouterr().out


def test_png_compress_level_changes_size_not_pixels(tmp_path):
    from sfmbench.io.images import write_png

    img = np.tile(np.arange(64, dtype=np.uint8), (64, 1))[:, :, None].repeat(3, axis=2)
    write_png(tmp_path / "fast.png", img, compress_level=1)
    write_png(tmp_path / "small.png", img, compress_level=9)
    assert (tmp_path / "fast.png").stat().st_size > (tmp_path / "small.png").stat().st_size
    assert np.array_equal(read_rgb(tmp_path / "fast.png"), read_rgb(tmp_path / "small.png"))
    with pytest.raises(ValueError, match="compress_level"):
        write_png(tmp_path / "bad.png", img, compress_level=12)
