"""The camera latency from QR clock frames: arrival minus the code's time, less half a code period."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from touchwild.pipeline.deploy.camera_latency import PAGE_CODE_PERIOD_MS, code_time_ns, estimate
from touchwild.sim.qr_screen import code_image

MS = 1_000_000


def test_a_frame_of_the_clock_page_reads_as_the_time_its_code_encodes():
    t = 1_798_000_000_123_456_000
    screen = (code_image(t) * 255).astype(np.uint8)  # (H, W)
    frame = cv2.cvtColor(
        cv2.resize(screen, None, fx=2, fy=2, interpolation=cv2.INTER_NEAREST), cv2.COLOR_GRAY2BGR
    )
    assert code_time_ns(frame) == t
    assert code_time_ns(np.zeros_like(frame)) is None


def test_the_estimate_recovers_a_known_latency_from_frames_at_every_phase_of_a_code():
    rng = np.random.default_rng(0)
    period_ns = PAGE_CODE_PERIOD_MS * MS
    sightings = []
    for i in range(
        200
    ):  # a frame captured u into its code's lit time, arriving 95 ms later, the display 12 ms late
        drawn = 1_798_000_000_000_000_000 + int(i * period_ns)
        capture = drawn + 12 * MS + int(rng.uniform(0, period_ns))
        sightings.append((capture + 95 * MS, drawn))
    result = estimate(sightings, display_latency_ms=12.0)
    assert result.latency_ms == pytest.approx(95.0, abs=2.5)
    assert (
        result.frames == 200 and result.spread_ms[0] > 95 and result.spread_ms[1] < 95 + PAGE_CODE_PERIOD_MS
    )


def test_too_few_codes_say_how_to_hold_the_page():
    with pytest.raises(ValueError, match="2 frames showed a QR clock code; hold the page"):
        estimate([(1, 0), (2, 0)])


def test_deploy_measures_the_latency_of_a_camera_filming_the_clock_page(tmp_path):
    """A video file of the page whose codes are 10 s old when read: the latency says so (a file's frames
    arrive when read, so its codes' age is the 'latency')."""
    import time

    from click.testing import CliRunner

    from touchwild.formats.video import VideoWriter
    from touchwild.pipeline.cli import main

    clip = tmp_path / "page.mp4"
    drawn = time.time_ns() - 10_000 * MS
    with VideoWriter(clip, 30.0, (340, 512)) as video:
        for i in range(20):
            screen = (code_image(drawn + int(i * PAGE_CODE_PERIOD_MS * MS)) * 255).astype(
                np.uint8
            )  # (340, 256)
            video.write(
                cv2.cvtColor(
                    cv2.resize(screen, (340, 512), interpolation=cv2.INTER_NEAREST), cv2.COLOR_GRAY2BGR
                )
            )
    result = CliRunner().invoke(main, ["deploy", "--camera", str(clip), "--measure-camera-latency-s", "3"])
    assert result.exit_code == 0, result.output
    latency = float(result.output.split("latency ")[1].split(" ms")[0])
    # the 20 codes are 10 s old less 0..19 periods when written: the median's age less half a period
    # is 10 s less 10 periods at the least, more by however long writing and reading took (<= 3 s + start-up)
    earliest = 10_000 - 10 * PAGE_CODE_PERIOD_MS
    assert earliest <= latency < earliest + 3_000 + 1_000
