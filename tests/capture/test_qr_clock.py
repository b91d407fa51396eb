"""The QR clock page in headless Debian chromium: screenshots decoded with pyzbar."""

import itertools
import shutil
import time

import cv2
import numpy as np
import pytest
import qrcode
from chromium_pipe import Chromium  # tests/capture is on sys.path (rootdir-relative import mode)
from pyzbar.pyzbar import decode

from touchwild.capture.qr_clock import QrClockServer

TOLERANCE_NS = 100_000_000  # 100 ms

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(shutil.which("chromium") is None, reason="apt-get install chromium"),
]


@pytest.fixture(scope="module")
def page():
    with QrClockServer(port=0) as server:
        browser = Chromium()
        try:
            browser.open_page(server.url)
            deadline = time.monotonic() + 20
            while browser.evaluate("typeof synced !== 'undefined' && synced") is not True:
                assert time.monotonic() < deadline, "the page never synced to /now"
                time.sleep(0.1)
            yield browser
        finally:
            browser.close()


def test_decoded_times_track_the_host_clock(page):
    shots = []
    for _ in range(10):
        before = time.time_ns()
        png = page.screenshot_png()
        after = time.time_ns()
        gray = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_GRAYSCALE)  # (H, W)
        codes = decode(gray)
        assert len(codes) == 1, "expected exactly one QR code in the screenshot"
        shots.append((before, int(codes[0].data.decode()), after))
        time.sleep(0.07)
    for before, shown, after in shots:
        # the screenshot was taken somewhere in [before, after]; the code must be within 100 ms of it
        assert before - TOLERANCE_NS <= shown <= after + TOLERANCE_NS, (before, shown, after)
    shown = [s for _, s, _ in shots]
    assert all(b > a for a, b in itertools.pairwise(shown)), "times must advance"
    assert len(gray) >= 600 and np.mean(gray < 128) > 0.1  # a screen-filling code, not a thumbnail


def test_page_encoder_matches_the_qrcode_package_for_every_mask(page):
    payload = "1797187775032047123"
    for mask in range(8):
        ours = page.evaluate(f"withMask(baseMatrix('{payload}'), {mask}).map(r => r.map(Number))")
        ref = qrcode.QRCode(
            version=1, error_correction=qrcode.constants.ERROR_CORRECT_Q, border=0, mask_pattern=mask
        )
        ref.add_data(payload)
        ref.make(fit=False)
        assert np.array_equal(np.array(ours, bool), np.array(ref.get_matrix(), bool)), f"mask {mask}"
