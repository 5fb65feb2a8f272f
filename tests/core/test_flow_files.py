"""sfmbench.io.flow_files: round trips, known bytes and the errors of each flow format."""
from __future__ import annotations

import struct
import zlib

import numpy as np
import pytest

from sfmbench.errors import InputError
from sfmbench.io.flow_files import FLO_UNKNOWN_VALUE, decode_flo, read_flow, write_flow


def _flow(h=5, w=7, seed=0, scale=40.0):
    return np.random.default_rng(seed).uniform(-scale, scale, (h, w, 2)).astype(np.float32)


def _png_chunk(kind: bytes, body: bytes) -> bytes:
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))


def _png16_rgb(pixels: np.ndarray) -> bytes:
    """A 16-bit RGB PNG written by hand (PNG spec: IHDR bit depth 16, colour type 2, filter 0)."""
    h, w, _ = pixels.shape
    raw = b"".join(b"\x00" + pixels[r].astype(">u2").tobytes() for r in range(h))
    return (b"\x89PNG\r\n\x1a\n" + _png_chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 16, 2, 0, 0, 0))
            + _png_chunk(b"IDAT", zlib.compress(raw)) + _png_chunk(b"IEND", b""))


def _flo_bytes(width, height, values, magic=202021.25):
    return struct.pack("<fii", magic, width, height) + struct.pack(f"<{len(values)}f", *values)


# ---- round trips ------------------------------------------------------------------------------

@pytest.mark.parametrize("suffix", [".flo", ".npy"])
def test_flo_and_npy_round_trip_exactly_with_missing_pixels(tmp_path, suffix):
    flow = _flow()
    valid = np.ones(flow.shape[:2], bool)
    valid[1, 2] = valid[4, 0] = False
    path = tmp_path / f"f{suffix}"
    write_flow(path, flow, valid)
    got, got_valid = read_flow(path)
    assert got.dtype == np.float32 and got.shape == flow.shape
    np.testing.assert_array_equal(got_valid, valid)
    np.testing.assert_array_equal(got[valid], flow[valid])
    assert np.isnan(got[~valid]).all()
    assert not list(tmp_path.glob(".*.tmp"))  # written atomically, nothing left over


def test_kitti_png_round_trip_to_one_128th_pixel_inside_512(tmp_path):
    flow = _flow(6, 9, scale=511.9)
    flow[0, 0] = (511.9, -511.9)
    valid = np.ones(flow.shape[:2], bool)
    valid[2, 3] = False
    write_flow(tmp_path / "f.png", flow, valid)
    got, got_valid = read_flow(tmp_path / "f.png")
    np.testing.assert_array_equal(got_valid, valid)
    assert np.abs(got[valid] - flow[valid]).max() <= 1 / 128 + 1e-6
    assert np.isnan(got[~valid]).all()
    on_grid = np.round(flow * 64) / 64    # a multiple of 1/64 px comes back exactly
    write_flow(tmp_path / "g.png", on_grid)
    np.testing.assert_array_equal(read_flow(tmp_path / "g.png")[0], on_grid)


def test_nan_flow_is_missing_by_default(tmp_path):
    flow = _flow()
    flow[0, 0, 1] = np.nan
    for suffix in (".png", ".flo", ".npy"):
        write_flow(tmp_path / f"f{suffix}", flow)
        _, valid = read_flow(tmp_path / f"f{suffix}")
        assert not valid[0, 0] and valid.sum() == valid.size - 1, suffix


# ---- known bytes ------------------------------------------------------------------------------

def test_flo_known_bytes():
    # 3 wide, 2 high; row-major, u and v interleaved; one unknown pixel (1e10) and one NaN
    values = [1.0, -2.0, 0.5, 0.25, 1e10, 3.0,
              -7.5, 8.0, 0.0, 0.0, 2.0, float("nan")]
    flow, valid = decode_flo(_flo_bytes(3, 2, values))
    assert flow.shape == (2, 3, 2) and flow.dtype == np.float32
    np.testing.assert_array_equal(valid, [[True, True, False], [True, True, False]])
    np.testing.assert_array_equal(flow[0, 0], [1.0, -2.0])
    np.testing.assert_array_equal(flow[0, 1], [0.5, 0.25])
    np.testing.assert_array_equal(flow[1, 0], [-7.5, 8.0])
    assert np.isnan(flow[0, 2]).all() and np.isnan(flow[1, 2]).all()


def test_flo_written_bytes_are_middlebury(tmp_path):
    flow = np.array([[[1.0, -2.0], [0.5, 0.25]]], np.float32)     # 1 high, 2 wide
    valid = np.array([[True, False]])
    write_flow(tmp_path / "f.flo", flow, valid)
    unknown = float(FLO_UNKNOWN_VALUE)
    assert (tmp_path / "f.flo").read_bytes() == _flo_bytes(2, 1, [1.0, -2.0, unknown, unknown])
    assert (tmp_path / "f.flo").read_bytes()[:4] == b"PIEH"


def test_kitti_png_known_pixel_encoding(tmp_path):
    # u = (R - 32768) / 64, v = (G - 32768) / 64, valid = B > 0
    pixels = np.array([[[32768 + 96, 32768 - 144, 1], [32768, 32768, 0]],
                       [[0, 65535, 1], [32768 + 1, 32768 - 1, 7]]], np.uint16)
    (tmp_path / "k.png").write_bytes(_png16_rgb(pixels))
    flow, valid = read_flow(tmp_path / "k.png")
    np.testing.assert_array_equal(valid, [[True, False], [True, True]])
    np.testing.assert_array_equal(flow[0, 0], [1.5, -2.25])
    np.testing.assert_array_equal(flow[1, 0], [-512.0, 32767 / 64])
    np.testing.assert_array_equal(flow[1, 1], [1 / 64, -1 / 64])
    assert np.isnan(flow[0, 1]).all()
    # and our writer produces those samples (read back by the hand-made decoder's inverse: OpenCV)
    import cv2

    write_flow(tmp_path / "w.png", flow, valid)
    bgr = cv2.imread(str(tmp_path / "w.png"), cv2.IMREAD_UNCHANGED)
    expected = pixels.copy()
    expected[0, 1] = (32768, 32768, 0)
    expected[:, :, 2] = valid
    np.testing.assert_array_equal(bgr[:, :, ::-1], expected)


# ---- errors -----------------------------------------------------------------------------------

def test_flo_errors_name_the_file_and_the_expectation(tmp_path):
    good = _flo_bytes(3, 2, [0.0] * 12)
    cases = {
        "magic.flo": (_flo_bytes(3, 2, [0.0] * 12, magic=1.0), "magic number"),
        "short.flo": (good[:-4], "truncated"),
        "header.flo": (good[:7], "shorter than its 12-byte header"),
        "long.flo": (good + b"\0" * 8, "longer than its header says"),
        "wrongsize.flo": (_flo_bytes(4, 2, [0.0] * 12), "needs 76"),
        "absurd.flo": (_flo_bytes(1 << 30, 1 << 30, [0.0] * 12), "impossible size"),
        "negative.flo": (_flo_bytes(-3, 2, [0.0] * 12), "impossible size"),
    }
    for name, (data, message) in cases.items():
        (tmp_path / name).write_bytes(data)
        with pytest.raises(InputError, match=message) as info:
            read_flow(tmp_path / name)
        assert name in str(info.value)
    with pytest.raises(InputError, match="202021.25"):
        read_flow(tmp_path / "magic.flo")


def test_npy_errors(tmp_path):
    for name, arr, message in (("chw.npy", np.zeros((2, 4, 5)), "HxWx2"), ("hw.npy", np.zeros((4, 5)), "HxWx2"),
                               ("str.npy", np.full((4, 5, 2), "a"), "dtype"), ("empty.npy", np.zeros((0, 5, 2)), "empty")):
        np.save(tmp_path / name, arr)
        with pytest.raises(InputError, match=message) as info:
            read_flow(tmp_path / name)
        assert name in str(info.value)
    np.save(tmp_path / "obj.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(InputError, match="obj.npy: cannot read"):
        read_flow(tmp_path / "obj.npy")


def test_png_errors(tmp_path):
    import cv2

    cv2.imwrite(str(tmp_path / "eight.png"), np.zeros((4, 5, 3), np.uint8))
    cv2.imwrite(str(tmp_path / "grey16.png"), np.zeros((4, 5), np.uint16))
    write_flow(tmp_path / "ok.png", _flow())
    data = (tmp_path / "ok.png").read_bytes()
    (tmp_path / "cut.png").write_bytes(data[: len(data) // 2])
    (tmp_path / "notpng.png").write_bytes(b"hello, not a png")
    for name, message in (("eight.png", "3-channel 16-bit PNG .* got a 3-channel 8-bit"),
                          ("grey16.png", "got a 1-channel 16-bit"), ("cut.png", "truncated"),
                          ("notpng.png", "not a PNG file")):
        with pytest.raises(InputError, match=message) as info:
            read_flow(tmp_path / name)
        assert name in str(info.value)


def test_unsupported_suffix_and_missing_file(tmp_path):
    with pytest.raises(InputError, match=r"unsupported .*'\.pfm'.*\.png, \.flo, \.npy"):
        read_flow(tmp_path / "f.pfm")
    with pytest.raises(InputError, match="unsupported"):
        write_flow(tmp_path / "f.jpg", _flow())
    with pytest.raises(InputError, match="f.flo: flow file not found"):
        read_flow(tmp_path / "f.flo")
    with pytest.raises(ValueError, match="HxWx2"):
        write_flow(tmp_path / "f.npy", np.zeros((3, 4)))
