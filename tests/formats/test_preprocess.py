import numpy as np
import pytest

from touchwild.formats.preprocess import (
    COLORMAP_LUT, ImagePrep, PadCalibration, colormap, decode_jpeg, encode_jpeg, fit_baseline, prepare_image, stack_pads,
)


def test_prepare_image_crops_center_square_and_converts_to_rgb():
    image = np.zeros((120, 200, 3), np.uint8)
    image[:, 40:160] = (255, 0, 0)  # blue in BGR, exactly the centre square
    out = prepare_image(image, ImagePrep(size_px=60))
    assert out.shape == (60, 60, 3)
    assert (out[..., 2] == 255).all() and (out[..., :2] == 0).all()  # blue lands in the RGB blue channel


def test_jpeg_round_trip_is_close():
    rng = np.random.default_rng(0)
    image = np.repeat(np.repeat(rng.integers(0, 255, (14, 14, 3), np.uint8), 16, 0), 16, 1)  # (224, 224, 3)
    back = decode_jpeg(encode_jpeg(image))
    assert back.shape == image.shape
    assert np.abs(back.astype(int) - image).mean() < 6


def test_calibration_keeps_absolute_scale_and_saturates():
    baseline = np.full((12, 32), 100.0, np.float32)
    cal = PadCalibration("pad-A", baseline, scale_counts=400.0, deadband_counts=10.0)
    raw = np.full((2, 12, 32), 100, np.uint16)
    raw[0, 3, 4] = 310  # (310 - 100 - 10) / 400 = 0.5
    raw[1, 3, 4] = 1023  # saturates
    out = cal.apply(raw)
    assert out[0, 3, 4] == pytest.approx(0.5)
    assert out[1, 3, 4] == 1.0
    assert out[0].sum() == pytest.approx(0.5)  # a light touch stays light: no per-frame normalisation
    assert PadCalibration.from_dict(cal.to_dict()).apply(raw) == pytest.approx(out)


def test_fit_baseline_ignores_contact_frames():
    rng = np.random.default_rng(1)
    raw = rng.normal(50, 1, (100, 12, 32))
    raw[20:] += 300  # 80 % of frames in contact
    assert np.abs(fit_baseline(raw, quiet_share=0.15) - 50).max() < 1.5


def test_stack_pads_puts_left_on_top():
    left, right = np.zeros((12, 32)), np.ones((12, 32))
    stacked = stack_pads(left, right)
    assert stacked.shape == (24, 32) and stacked[:12].sum() == 0 and stacked[12:].all()


def test_colormap_is_the_fixed_viridis_table():
    out = colormap(np.array([[0.0, 1.0]]))  # (1, 2) -> (3, 1, 2)
    assert out.shape == (3, 1, 2)
    np.testing.assert_allclose(out[:, 0, 0], [0.267, 0.005, 0.329], atol=0.01)  # viridis(0)
    np.testing.assert_allclose(out[:, 0, 1], [0.993, 0.906, 0.144], atol=0.01)  # viridis(1)
    assert COLORMAP_LUT.shape == (256, 3)


@pytest.mark.parametrize("side", [448, 896, 1000])
def test_large_frames_are_anti_aliased(side):
    checker = ((np.indices((side, side)).sum(axis=0) % 2) * 255).astype(np.uint8)  # 1-pixel checkerboard
    out = prepare_image(np.repeat(checker[..., None], 3, axis=2))
    assert np.abs(out.astype(float) - 127.5).max() < 20  # averaged to grey, no aliasing pattern
