"""The QR lead-in screen: readable codes, blending by exposure share, taken away on time."""

import cv2
import numpy as np
from pyzbar import pyzbar

from touchwild.sim.qr_screen import LeadInConfig, QrScreen, code_image

T0 = 1_780_000_000_123_456_789


def _screen(seed=0):
    rng = np.random.default_rng(seed)
    return QrScreen(LeadInConfig(), float(rng.uniform(1.0, 1.8)), (640, 480), rng)


def test_code_image_reads_back():
    image = (code_image(T0) * 255).astype(np.uint8)
    assert [d.data.decode() for d in pyzbar.decode(image)] == [str(T0)]


def test_composited_code_reads_back_and_blends_linearly():
    screen = _screen()
    background = np.full((480, 640, 3), 90, np.uint8)
    one = screen.composite(background, 0.5, [(0, T0, 1.0)]).astype(float)
    other = screen.composite(background, 0.5, [(1, T0 + 33_333_333, 1.0)]).astype(float)
    blend = screen.composite(background, 0.5, [(0, T0, 0.7), (1, T0 + 33_333_333, 0.3)]).astype(float)
    assert np.abs(blend - (0.7 * one + 0.3 * other)).max() <= 1.0  # the exposure integrates light
    assert [
        d.data.decode() for d in pyzbar.decode(cv2.cvtColor(one.astype(np.uint8), cv2.COLOR_BGR2GRAY))
    ] == [str(T0)]
    assert np.array_equal(screen.composite(background, 0.5, []), background)  # nothing lit, nothing drawn


def test_held_then_taken_away():
    screen = _screen(3)
    assert screen.code_visibility(0.1) == (True, True)
    assert screen.corners(screen.hold_s - 0.01) is not None
    assert screen.corners(screen.end_s) is None and screen.code_visibility(screen.end_s) == (False, False)
    background = np.zeros((480, 640, 3), np.uint8)
    assert np.array_equal(screen.composite(background, screen.end_s + 0.01, [(0, T0, 1.0)]), background)
    moving = screen.hold_s + 0.5 * screen.config.remove_s  # sliding out fast: motion-blurred, still drawn
    assert screen.composite(background, moving, [(0, T0, 1.0)], exposure_s=0.01).any()
