"""Clock models of a recording: camera, QR display and tactile pads, each on its own clock.

The host clock (Unix epoch ns) is the reference: "true time". Configs hold the ranges that
parameters are drawn from per session; drawn clocks are plain frozen dataclasses so that
``ground_truth/`` can record them. All randomness comes from an explicit ``numpy`` Generator.

- Camera: frame k has container time k / fps (camera clock); its exposure is centred on host
  time ``video_start_ns + k / fps * (1 + drift_ppm 1e-6)`` s.
- QR display, two pages (`DisplayConfig.page`):
  - "timer" (the original release's page): a 30 Hz host timer draws code j at ``drawn_ns[j]``
    (a little late, never early) with that time as payload; it is lit from the first display
    refresh after that, plus the display latency, until the next code is lit. Mean delay drawn
    -> lit = latency + period / 2; on 60 Hz (a multiple of 30) every code waits the same.
  - "vsync" (touchwild's `capture/qr_clock.html`): the page draws in its animation-frame
    callback, shortly after a refresh, on the first refresh at least 1/30 s - 4 ms after its
    last draw, with that callback's time as payload; the code is lit at the next refresh plus
    the latency. Mean delay = latency + period - callback delay, with no wait to guess.
- Pads: sampled at 23 Hz on the pad's clock (µs, drift, offset, loop jitter); arrive at the host
  after USB latency + jitter + rare spikes, in order (FIFO); some frames are dropped (seq gaps);
  optionally one reset per pad (device clock and seq restart after a reboot gap); the device clock
  wraps like Arduino's micros() (32 bits) for pads up longer than 71.6 min.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from touchwild.formats.params import Params

NS_PER_S = 1_000_000_000


class CameraClockConfig(Params):
    fps: float = Field(59.94, gt=0, le=1000)  # as the MP4 container records it
    drift_ppm_range: tuple[float, float] = (-50.0, 50.0)
    exposure_ms_range: tuple[Annotated[float, Field(ge=0)], Annotated[float, Field(ge=0)]] = (4.0, 12.0)


@dataclass(frozen=True)
class CameraClock:
    fps: float
    drift_ppm: float  # host seconds per camera second = 1 + drift_ppm 1e-6
    exposure_ms: float

    def frame_host_ns(self, video_start_ns: int, n_frames: int) -> np.ndarray:
        """(F,) int64 true host time of each frame's mid-exposure."""
        camera_s = np.arange(n_frames, dtype=np.float64) / self.fps
        return video_start_ns + np.rint(camera_s * NS_PER_S * (1.0 + self.drift_ppm * 1e-6)).astype(np.int64)

    def exposure_ns(self, host_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        half = int(round(self.exposure_ms * 1e6 / 2))
        return host_ns - half, host_ns + half


VSYNC_SLACK_MS = 4.0  # qr_clock.html redraws once 1000 / 30 - 4 ms have passed since its last draw


class DisplayConfig(Params):
    refresh_hz: float = Field(60.0, gt=0, le=1000)
    timer_hz: float = Field(30.0, gt=0, le=1000)
    timer_late_ms: float = Field(
        0.5, ge=0
    )  # mean lateness of the redraw timer or animation-frame callback (exp.)
    latency_ms: float = Field(8.0, ge=0, le=1000)  # compositor + panel, from refresh to lit
    drift_ppm_range: tuple[float, float] = (-100.0, 100.0)  # display refresh clock vs host
    page: Literal["timer", "vsync"] = (
        "timer"  # "timer": the release's 1/30 s timer page; "vsync": touchwild's
    )


@dataclass(frozen=True)
class DisplayClock:
    refresh_hz: float
    timer_hz: float
    timer_late_ms: float
    latency_ms: float
    drift_ppm: float
    phase_ns: int  # host time of one refresh
    timer_phase_ns: int = 0  # host time of one timer tick (the page was opened at a random moment)
    page: str = "timer"  # see DisplayConfig

    @property
    def mean_delay_ms(self) -> float:
        """Expected delay from a code's encoded time to it being lit (session.yaml's value)."""
        if self.page == "vsync":
            return self.latency_ms + 1000.0 / self.refresh_hz - self.timer_late_ms
        return self.latency_ms + 500.0 / self.refresh_hz

    def schedule(self, start_ns: int, end_ns: int, rng: np.random.Generator) -> QrSchedule:
        """Every code drawn between `start_ns` and `end_ns`."""
        if self.page == "vsync":
            return self._vsync_schedule(start_ns, end_ns, rng)
        tick_ns = NS_PER_S / self.timer_hz
        first = self.timer_phase_ns + int(np.floor((start_ns - self.timer_phase_ns) / tick_ns)) * tick_ns
        n = int(np.ceil((end_ns - first) / tick_ns)) + 1
        ticks = np.rint(first + np.arange(n) * tick_ns).astype(np.int64)
        drawn = ticks + np.rint(rng.exponential(self.timer_late_ms * 1e6, n)).astype(np.int64)  # (n,)
        period = NS_PER_S / self.refresh_hz * (1.0 + self.drift_ppm * 1e-6)
        refresh = np.ceil((drawn - self.phase_ns) / period)
        lit = self.phase_ns + np.rint(refresh * period + self.latency_ms * 1e6).astype(np.int64)
        return QrSchedule(drawn, lit)

    def _vsync_schedule(self, start_ns: int, end_ns: int, rng: np.random.Generator) -> QrSchedule:
        period = NS_PER_S / self.refresh_hz * (1.0 + self.drift_ppm * 1e-6)
        every = int(np.ceil((1e9 / self.timer_hz - VSYNC_SLACK_MS * 1e6) / period))  # refreshes between draws
        first = int(np.ceil((start_ns - self.phase_ns) / period))
        refresh = first + every * np.arange(int(np.ceil((end_ns - start_ns) / (every * period))) + 1)  # (n,)
        vsync = refresh * period  # (n,) float ns after phase_ns (epoch ns do not fit a float's mantissa)
        drawn = self.phase_ns + np.rint(
            vsync + rng.exponential(self.timer_late_ms * 1e6, len(refresh))
        ).astype(np.int64)
        lit = self.phase_ns + np.rint(vsync + period + self.latency_ms * 1e6).astype(
            np.int64
        )  # shown at the next refresh
        return QrSchedule(drawn, lit)


@dataclass(frozen=True)
class QrSchedule:
    drawn_ns: np.ndarray  # (J,) int64, also the payload
    lit_ns: np.ndarray  # (J,) int64 strictly increasing; code j is lit until lit_ns[j + 1]

    @property
    def unlit_ns(self) -> np.ndarray:
        return np.append(self.lit_ns[1:], np.iinfo(np.int64).max)

    def lit_during(self, start_ns: int, end_ns: int) -> list[tuple[int, float]]:
        """Codes lit during [start, end) with their share of it, longest first."""
        first = max(int(np.searchsorted(self.lit_ns, start_ns, "right")) - 1, 0)
        last = int(np.searchsorted(self.lit_ns, end_ns, "left"))
        span = max(end_ns - start_ns, 1)
        shares = []
        unlit = self.unlit_ns
        for j in range(first, last):
            overlap = min(end_ns, unlit[j]) - max(start_ns, self.lit_ns[j])
            if overlap > 0:
                shares.append((j, overlap / span))
        return sorted(shares, key=lambda item: -item[1])


class PadClockConfig(Params):
    rate_hz: float = Field(23.0, gt=0, le=1000)
    drift_ppm_range: tuple[float, float] = (-100.0, 100.0)
    device_offset_s_range: tuple[Annotated[float, Field(ge=0)], Annotated[float, Field(ge=0)]] = (
        5.0,
        600.0,
    )  # uptime
    loop_jitter_us: float = Field(150.0, ge=0)  # std of the sampling moment about its schedule
    usb_latency_ms: float = Field(2.0, ge=0)  # fixed part: transfer of one frame
    usb_jitter_ms: float = Field(1.0, ge=0)  # mean of the exponential extra delay
    spike_probability: float = Field(0.01, ge=0, le=1)
    spike_ms_range: tuple[float, float] = (5.0, 50.0)
    drop_probability: float = Field(0.005, ge=0, le=1)
    reset_probability: float = Field(0.0, ge=0, le=1)  # chance per pad per session of one reset
    reboot_s: float = Field(1.5, ge=0)
    device_clock_bits: int = Field(32, ge=8, le=64)  # micros() wraps at 2**32 µs (71.6 min of pad uptime)


@dataclass(frozen=True)
class PadClock:
    config: PadClockConfig
    drift_ppm: float  # device µs per host µs = 1 + drift_ppm 1e-6
    device_offset_us: float  # device clock at session start
    reset_ns: int | None  # host time of the reset, if any


@dataclass(frozen=True)
class PadSchedule:
    """Every sample a pad took, in sampling order (= arrival order)."""

    sample_ns: np.ndarray  # (N,) int64 true sampling time
    device_time_us: np.ndarray  # (N,) int64 the pad's timestamp
    seq: np.ndarray  # (N,) int64 the pad's frame counter
    boot: np.ndarray  # (N,) int32 0, then 1 after a reset
    arrival_ns: np.ndarray  # (N,) int64 host arrival time
    dropped: np.ndarray  # (N,) bool never reached the host


class ClockConfig(Params):
    camera: CameraClockConfig = CameraClockConfig()
    display: DisplayConfig = DisplayConfig()
    pad: PadClockConfig = PadClockConfig()


@dataclass(frozen=True)
class SessionClocks:
    camera: CameraClock
    display: DisplayClock
    pads: dict[str, PadClock]  # "left", "right"


def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return float(rng.uniform(*bounds))


def draw_clocks(config: ClockConfig, start_ns: int, end_ns: int, rng: np.random.Generator) -> SessionClocks:
    """Draw one session's clock parameters."""
    cam = CameraClock(
        config.camera.fps,
        _uniform(rng, config.camera.drift_ppm_range),
        _uniform(rng, config.camera.exposure_ms_range),
    )
    disp = config.display
    display = DisplayClock(
        disp.refresh_hz,
        disp.timer_hz,
        disp.timer_late_ms,
        disp.latency_ms,
        _uniform(rng, disp.drift_ppm_range),
        start_ns + int(rng.integers(0, NS_PER_S)),
        start_ns + int(rng.integers(0, NS_PER_S)),
        disp.page,
    )
    pads = {}
    for side in ("left", "right"):
        pad = config.pad
        reset = None
        if rng.random() < pad.reset_probability:
            reset = int(start_ns + rng.uniform(0.3, 0.7) * (end_ns - start_ns))
        pads[side] = PadClock(
            pad, _uniform(rng, pad.drift_ppm_range), _uniform(rng, pad.device_offset_s_range) * 1e6, reset
        )
    return SessionClocks(cam, display, pads)


def _boot_samples(
    clock: PadClock, boot_ns: int, device_at_boot_us: float, end_ns: int, rng: np.random.Generator
):
    """Samples of one power cycle: (sample_ns, device_time_us) from `boot_ns` to `end_ns`."""
    rate = 1.0 + clock.drift_ppm * 1e-6
    period_us = round(1e6 / clock.config.rate_hz)  # the firmware's integer sampling period
    first_us = np.ceil(device_at_boot_us / period_us) * period_us
    last_us = device_at_boot_us + (end_ns - boot_ns) / 1e3 * rate
    device_us = np.arange(first_us, last_us, period_us, dtype=np.float64)  # (n,)
    jitter = np.clip(
        rng.normal(0.0, clock.config.loop_jitter_us, len(device_us)), -period_us / 4, period_us / 4
    )
    device_us = device_us + jitter
    sample_ns = boot_ns + np.rint((device_us - device_at_boot_us) * 1e3 / rate).astype(np.int64)
    return sample_ns, np.floor(device_us).astype(np.int64) % (1 << clock.config.device_clock_bits)


def pad_schedule(clock: PadClock, start_ns: int, end_ns: int, rng: np.random.Generator) -> PadSchedule:
    """All samples of one pad between `start_ns` and `end_ns` (host ns)."""
    cfg = clock.config
    reset = clock.reset_ns if clock.reset_ns is not None and clock.reset_ns < end_ns else None
    boots = [(start_ns, clock.device_offset_us, reset or end_ns)]
    if reset is not None and reset + cfg.reboot_s * NS_PER_S < end_ns:
        boots.append((reset + int(cfg.reboot_s * NS_PER_S), 300_000.0, end_ns))  # setup() takes ~0.3 s
    parts = [_boot_samples(clock, b, dev, stop, rng) for b, dev, stop in boots]
    sample_ns = np.concatenate([p[0] for p in parts])
    device_us = np.concatenate([p[1] for p in parts])
    seq = np.concatenate([np.arange(len(p[0])) for p in parts]).astype(np.int64)
    boot = np.concatenate([np.full(len(p[0]), i, np.int32) for i, p in enumerate(parts)])
    n = len(sample_ns)
    delay_ms = cfg.usb_latency_ms + rng.exponential(cfg.usb_jitter_ms, n)
    spikes = rng.random(n) < cfg.spike_probability
    delay_ms[spikes] += rng.uniform(*cfg.spike_ms_range, int(spikes.sum()))
    arrival = sample_ns + np.rint(delay_ms * 1e6).astype(np.int64)
    step = np.arange(n, dtype=np.int64) * 1000
    arrival = np.maximum.accumulate(arrival - step) + step  # FIFO: each arrives ≥ 1 µs after the one before
    dropped = rng.random(n) < cfg.drop_probability
    return PadSchedule(sample_ns, device_us, seq, boot, arrival, dropped)
