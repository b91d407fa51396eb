"""The QR lead-in: a phone screen showing the host clock, held before the lens, then taken away.

The demonstrator holds the gripper still through it and a moment after (``settle_s_range``), then
starts the task (``LeadIn.task_start_s``): a video's first frames without a code are still ones of
the task's start state, as the closed-loop env starts its episodes.

The screen image shows whatever the display has lit during the exposure: a blend of codes,
weighted by their share of it (ghosting). It is warped into the rendered frame with a
perspective that wobbles like a hand, scaled in brightness, and slides out at the end.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import qrcode
from pydantic import Field

from touchwild.formats.params import Params
from touchwild.formats.qr_payload import encode_payload

SCREEN_WH = (256, 340)  # phone screen image, pixels (portrait)
BEZEL_PX = 14
QUIET_MODULES = 4


class LeadInConfig(Params):
    hold_s_range: tuple[float, float] = (1.0, 1.8)  # screen before the lens, from the first frame
    remove_s: float = Field(0.35, gt=0)  # time to take it away
    height_fraction_range: tuple[float, float] = (0.6, 0.8)  # screen height / frame height
    brightness_range: tuple[float, float] = (0.7, 1.05)
    tremor_px: float = 5.0  # hand tremor amplitude
    tilt_fraction: float = 0.08  # perspective: corner displacement / screen size
    defocus_sigma_px: float = 0.8  # in screen pixels
    # still after the screen is gone, before the task starts: longer than the dataset's
    # `lead_in_margin_s` (0.5 s), so the frames the dataset keeps begin at the task's start state
    settle_s_range: tuple[float, float] = (0.6, 1.0)

    def draw(self, rng: np.random.Generator, with_screen: bool = True) -> LeadIn:
        """One demo's lead-in; `with_screen` False: the settle alone (a demo without a QR code)."""
        hold_s = float(rng.uniform(*self.hold_s_range)) if with_screen else None
        return LeadIn(self, hold_s, float(rng.uniform(*self.settle_s_range)), rng)


@dataclass(frozen=True)
class LeadIn:
    """The start of one demo's video: the screen held for `hold_s` (None: no screen) and taken
    away, then `settle_s` still; `rng` draws the screen's look once the frame size is known."""

    config: LeadInConfig
    hold_s: float | None
    settle_s: float
    rng: np.random.Generator

    @property
    def task_start_s(self) -> float:
        """Video time at which the demonstrator starts the task."""
        screen_s = 0.0 if self.hold_s is None else self.hold_s + self.config.remove_s
        return screen_s + self.settle_s

    def screen(self, frame_wh: tuple[int, int]) -> QrScreen | None:
        return None if self.hold_s is None else QrScreen(self.config, self.hold_s, frame_wh, self.rng)


def code_image(host_time_ns: int) -> np.ndarray:
    """The lit screen for one code: (H, W) float32 in [0, 1], QR in the upper part."""
    qr = qrcode.QRCode(error_correction=qrcode.constants.ERROR_CORRECT_M, box_size=1, border=QUIET_MODULES)
    qr.add_data(encode_payload(host_time_ns))
    qr.make(fit=True)
    modules = np.asarray(qr.get_matrix(), dtype=bool)  # (M, M), quiet zone included
    width, height = SCREEN_WH
    box = (width - 2 * BEZEL_PX) // len(modules)
    code = np.kron(~modules, np.ones((box, box), bool)).astype(np.float32)  # (M*box, M*box), 1 = white
    screen = np.full((height, width), 0.04, np.float32)  # bezel
    screen[BEZEL_PX : height - BEZEL_PX, BEZEL_PX : width - BEZEL_PX] = 0.92  # lit page
    top, left = BEZEL_PX + 20, (width - len(code)) // 2
    screen[top : top + len(code), left : left + len(code)] = code
    cv2.rectangle(
        screen, (left + 10, top + len(code) + 24), (width - left - 10, top + len(code) + 34), 0.35, -1
    )  # a caption
    return screen


def code_region(screen_corners: np.ndarray) -> np.ndarray:
    """(4, 2) frame corners of the QR code itself (quiet zone excluded), from the screen's."""
    width, height = SCREEN_WH
    src = np.float32([[0, 0], [width, 0], [width, height], [0, height]])
    homography = cv2.getPerspectiveTransform(src, screen_corners.astype(np.float32))
    modules = 21 + 2 * QUIET_MODULES  # version 1 fits a 19-digit payload
    box = (width - 2 * BEZEL_PX) // modules
    left, top, side = (
        (width - modules * box) // 2 + QUIET_MODULES * box,
        BEZEL_PX + 20 + QUIET_MODULES * box,
        21 * box,
    )
    pts = np.float32([[left, top], [left + side, top], [left + side, top + side], [left, top + side]])
    return cv2.perspectiveTransform(pts[None], homography)[0]


class QrScreen:
    """One demo's lead-in: where the screen is at each moment and how it looks."""

    def __init__(
        self, config: LeadInConfig, hold_s: float, frame_wh: tuple[int, int], rng: np.random.Generator
    ):
        self.config = config
        self.frame_wh = frame_wh
        self.hold_s = hold_s
        self.brightness = float(rng.uniform(*config.brightness_range))
        width, height = frame_wh
        screen_h = height * rng.uniform(*config.height_fraction_range)
        screen_w = screen_h * SCREEN_WH[0] / SCREEN_WH[1]
        cx, cy = width / 2 + rng.uniform(-0.1, 0.1) * width, height / 2 + rng.uniform(-0.05, 0.05) * height
        base = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], np.float64) * [screen_w / 2, screen_h / 2]
        tilt = rng.uniform(-1, 1, (4, 2)) * config.tilt_fraction * screen_h
        self._rest = base + tilt + [cx, cy]  # (4, 2)
        self._tremor = rng.uniform(0.5, 3.0, (2, 2)), rng.uniform(0, 2 * np.pi, (2, 2))  # freqs Hz, phases
        self._exit = np.array([rng.choice([-1.0, 1.0]) * width * 0.8, height * 0.9])
        self._cache: dict[int, np.ndarray] = {}

    @property
    def end_s(self) -> float:
        return self.hold_s + self.config.remove_s

    def corners(self, t_s: float) -> np.ndarray | None:
        """(4, 2) frame positions of the screen's corners at demo time `t_s`; None once taken away."""
        if t_s >= self.end_s:
            return None
        freq, phase = self._tremor
        wobble = self.config.tremor_px * np.sin(2 * np.pi * freq * t_s + phase).sum(axis=0)  # (2,)
        away = np.clip((t_s - self.hold_s) / self.config.remove_s, 0.0, 1.0) ** 2
        return self._rest + wobble + away * self._exit

    def code_visibility(self, t_s: float) -> tuple[bool, bool]:
        """(any part of the code is inside the frame, all of it is)."""
        corners = self.corners(t_s)
        if corners is None:
            return False, False
        region = code_region(corners)  # (4, 2)
        width, height = self.frame_wh
        inside = (region[:, 0] >= 0) & (region[:, 0] < width) & (region[:, 1] >= 0) & (region[:, 1] < height)
        lo, hi = region.min(axis=0), region.max(axis=0)
        overlaps = bool(hi[0] > 0 and hi[1] > 0 and lo[0] < width and lo[1] < height)
        return overlaps, bool(inside.all())

    def _screen(self, code_index: int, drawn_ns: int) -> np.ndarray:
        if code_index not in self._cache:
            if len(self._cache) > 4:
                self._cache.pop(min(self._cache))
            sigma = self.config.defocus_sigma_px
            self._cache[code_index] = (
                cv2.GaussianBlur(code_image(drawn_ns), (0, 0), sigma) if sigma > 0 else code_image(drawn_ns)
            )
        return self._cache[code_index]

    def composite(
        self, frame: np.ndarray, t_s: float, lit: list[tuple[int, int, float]], exposure_s: float = 0.0
    ) -> np.ndarray:
        """Draw the screen into (H, W, 3) uint8 `frame`, exposed for `exposure_s` around demo time `t_s`.

        `lit`: (code_index, drawn_ns, share of the exposure) of each code lit during it; they are
        blended by share (ghosting). A screen that moves more than a pixel during the exposure is
        averaged over sub-exposures (motion blur); one leaving the view fades out with it.
        """
        if not lit:
            return frame
        ends = [
            c
            for c in (self.corners(t_s - exposure_s / 2), self.corners(t_s + exposure_s / 2))
            if c is not None
        ]
        motion_px = float(np.abs(ends[0] - ends[-1]).max()) if ends else 0.0
        n_sub = int(np.clip(np.ceil(motion_px), 1, 8))
        times = t_s + np.linspace(-exposure_s / 2, exposure_s / 2, n_sub) if n_sub > 1 else [t_s]
        poses = [self.corners(t) for t in times]
        present = [c for c in poses if c is not None]
        if not present:
            return frame
        total = sum(share for *_, share in lit)
        screen = sum(self._screen(j, drawn) * (share / total) for j, drawn, share in lit)  # (h, w)
        frame_w, frame_h = self.frame_wh
        every = np.concatenate(present)  # (4 n, 2)
        x0, y0 = np.clip(np.floor(every.min(axis=0)).astype(int), 0, [frame_w, frame_h])
        x1, y1 = np.clip(np.ceil(every.max(axis=0)).astype(int) + 1, 0, [frame_w, frame_h])
        if x1 <= x0 or y1 <= y0:
            return frame
        width, height = SCREEN_WH
        src = np.float32([[0, 0], [width, 0], [width, height], [0, height]])
        layers = np.dstack(
            [screen * (255.0 * self.brightness), np.ones_like(screen)]
        )  # (h, w, 2) light, coverage
        warped = np.zeros((int(y1 - y0), int(x1 - x0), 2), np.float32)
        for corners in present:
            homography = cv2.getPerspectiveTransform(
                src, (corners - [x0, y0]).astype(np.float32)
            )  # into the box
            warped += cv2.warpPerspective(
                layers, homography, (int(x1 - x0), int(y1 - y0)), flags=cv2.INTER_LINEAR
            )
        warped /= len(poses)
        light, mask = warped[..., :1], warped[..., 1:]  # (bh, bw, 1)
        tint = np.float32([1.0, 0.98, 0.95])  # a slightly warm screen, BGR
        out = frame.copy()
        patch = out[y0:y1, x0:x1].astype(np.float32) * (1.0 - mask) + light * tint
        out[y0:y1, x0:x1] = np.clip(patch, 0, 255).astype(np.uint8)
        return out
