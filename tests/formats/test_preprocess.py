import cv2
import numpy as np
import pytest

from touchwild.formats.preprocess import (
    COLORMAP_LUT,
    ImagePrep,
    PadCalibration,
    colormap,
    decode_jpeg,
    encode_jpeg,
    encode_jpeg_i420,
    fit_baseline,
    prepare_i420,
    prepare_image,
    stack_pads,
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


def i420_to_rgb(planes):
    """(S * 3 // 2, S) video-range 4:2:0 planes -> (S, S, 3) RGB, OpenCV's BT.601: the reference."""
    return cv2.cvtColor(planes, cv2.COLOR_YUV2RGB_I420)


@pytest.mark.parametrize("prep", [ImagePrep(), ImagePrep(size_px=96, crop_fraction=0.7)])
def test_video_planes_give_the_dataset_image_that_prepare_image_gives(prep):
    rng = np.random.default_rng(3)
    blocks = rng.integers(0, 255, (15, 20, 3), np.uint8)
    bgr = cv2.GaussianBlur(
        np.repeat(np.repeat(blocks, 32, 0), 32, 1), (0, 0), 6
    )  # (480, 640, 3) smooth colours
    i420 = cv2.cvtColor(bgr, cv2.COLOR_BGR2YUV_I420)  # (720, 640) as a decoder hands it out
    planes = prepare_i420(i420, prep)
    assert planes.shape == (prep.size_px * 3 // 2, prep.size_px)
    reference = prepare_image(bgr, prep)  # (S, S, 3) RGB
    stored = decode_jpeg(encode_jpeg(reference)).astype(int)
    jpeg_error = np.abs(stored - reference).mean()
    for ours in (decode_jpeg(encode_jpeg_i420(planes)), decode_jpeg(encode_jpeg(i420_to_rgb(planes)))):
        assert ours.shape == reference.shape
        assert (
            np.abs(ours.astype(int) - stored).mean() <= jpeg_error + 1.0
        )  # half-size chroma, as the JPEG stores it anyway
    assert (
        np.abs(i420_to_rgb(planes)[..., ::-1].astype(int) - stored).mean() > 10 * jpeg_error
    )  # channel order matters


def test_i420_jpeg_keeps_black_and_white_at_full_range():
    planes = np.full((96, 64), 128, np.uint8)
    planes[:64, :32], planes[:64, 32:] = 16, 235  # video-range black | white
    rgb = decode_jpeg(encode_jpeg_i420(planes))
    assert rgb[8:56, 4:24].max() <= 3 and rgb[8:56, 40:60].min() >= 252


def test_prepare_i420_refuses_an_odd_size():
    with pytest.raises(ValueError, match="odd"):
        prepare_i420(np.zeros((72, 64), np.uint8), ImagePrep(size_px=33))


def test_a_broken_jpeg_is_refused_by_name():
    good = encode_jpeg(np.zeros((16, 16, 3), np.uint8))
    with pytest.raises(ValueError, match="not a decodable JPEG"):
        decode_jpeg(good[:40])
