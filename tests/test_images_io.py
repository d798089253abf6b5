"""Image and depth files: linear PNG round trips, channel order, grayscale, sRGB decoding, errors."""

import cv2
import numpy as np
import pytest
import torch

from motiongs.data.images import load_depth, load_image, save_depth, save_image, srgb_to_linear
from motiongs.errors import DataError


def _rand_image(rng, h=12, w=17):
    return torch.rand(h, w, 3, generator=rng, dtype=torch.float64).numpy().astype(np.float32)


@pytest.mark.parametrize("bit_depth", [8, 16])
def test_round_trip_within_quantisation(tmp_path, rng, bit_depth):
    img = _rand_image(rng)
    save_image(tmp_path / "a.png", img, bit_depth=bit_depth)
    back = load_image(tmp_path / "a.png")
    assert back.dtype == np.float32 and back.shape == img.shape
    code = 255 if bit_depth == 8 else 65535
    assert np.abs(back - img).max() <= 0.5 / code + 1e-7


def test_linear_codes_no_transfer_curve(tmp_path):
    img = np.full((2, 3, 3), 0.5, np.float32)
    save_image(tmp_path / "a.png", img, bit_depth=16)
    raw = cv2.imread(str(tmp_path / "a.png"), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16 and np.all(raw == 32768)  # round(0.5 * 65535), no sRGB encoding


def test_channel_order_is_rgb(tmp_path):
    img = np.zeros((4, 5, 3), np.float32)
    img[..., 0] = 1.0  # red
    img[..., 2] = 0.25
    save_image(tmp_path / "r.png", img)
    raw = cv2.imread(str(tmp_path / "r.png"), cv2.IMREAD_UNCHANGED)
    assert np.all(raw[..., 2] == 65535)  # OpenCV's BGR on disk: red is the last channel
    back = load_image(tmp_path / "r.png")
    assert np.allclose(back[..., 0], 1.0) and np.allclose(back[..., 1], 0.0)
    assert np.allclose(back[..., 2], 0.25, atol=1e-4)


def test_grayscale_file_replicated(tmp_path, rng):
    gray = (torch.rand(6, 7, generator=rng) * 255).round().to(torch.uint8).numpy()
    cv2.imwrite(str(tmp_path / "g.png"), gray)
    back = load_image(tmp_path / "g.png")
    assert back.shape == (6, 7, 3)
    for c in range(3):
        assert np.array_equal(back[..., c], gray.astype(np.float32) / 255.0)


def test_saturation_clips(tmp_path):
    img = np.array([[[-0.5, 0.3, 1.7]]], np.float32)
    save_image(tmp_path / "s.png", img)
    back = load_image(tmp_path / "s.png")
    assert back[0, 0, 0] == 0.0 and back[0, 0, 2] == 1.0


def test_srgb_decoding(tmp_path):
    cv2.imwrite(str(tmp_path / "g.png"), np.array([[0, 10, 128, 255]], np.uint8))
    back = load_image(tmp_path / "g.png", encoding="srgb")[0, :, 0]
    v = np.array([0, 10, 128, 255]) / 255.0
    expect = np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)
    assert np.allclose(back, expect, atol=1e-6)
    assert abs(float(srgb_to_linear(np.array([0.5]))[0]) - 0.21404) < 1e-4  # the textbook value


def test_image_errors(tmp_path):
    with pytest.raises(DataError, match="image file not found") as e:
        load_image(tmp_path / "missing.png")
    assert "missing.png" in str(e.value)
    (tmp_path / "t.png").write_text("not an image")
    with pytest.raises(DataError, match="not a readable image"):
        load_image(tmp_path / "t.png")
    with pytest.raises(DataError, match="unknown image encoding"):
        load_image(tmp_path / "t.png", encoding="gamma22")
    with pytest.raises(ValueError, match="NaN"):
        save_image(tmp_path / "n.png", np.full((2, 2, 3), np.nan))
    with pytest.raises(ValueError, match="bit_depth"):
        save_image(tmp_path / "b.png", np.zeros((2, 2, 3)), bit_depth=12)


def test_depth_round_trip_and_png(tmp_path, rng):
    d = (torch.rand(5, 6, generator=rng) * 4).numpy().astype(np.float32)
    save_depth(tmp_path / "d.npy", d)
    assert np.array_equal(load_depth(tmp_path / "d.npy"), d)
    mm = np.rint(d * 5000).astype(np.uint16)  # TUM RGB-D style, 5000 units per metre
    cv2.imwrite(str(tmp_path / "d.png"), mm)
    assert np.allclose(load_depth(tmp_path / "d.png", depth_scale=5000.0), d, atol=0.5 / 5000 + 1e-7)


def test_depth_errors(tmp_path):
    with pytest.raises(DataError, match="depth file not found"):
        load_depth(tmp_path / "none.npy")
    np.save(tmp_path / "neg.npy", -np.ones((2, 2), np.float32))
    with pytest.raises(DataError, match="negative") as e:
        load_depth(tmp_path / "neg.npy")
    assert "neg.npy" in str(e.value)
    cv2.imwrite(str(tmp_path / "d8.png"), np.zeros((2, 2), np.uint8))
    with pytest.raises(DataError, match="16-bit"):
        load_depth(tmp_path / "d8.png")
