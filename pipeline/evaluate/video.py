"""Rollout videos: the camera view with the two pads' tactile images beside it and each paper
column's mark, as H.264 MP4 (browsers play it; the report embeds it)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from touchwild.formats.atomic import atomic_path
from touchwild.formats.preprocess import COLORMAP_LUT
from touchwild.sim.rollout import Frame

VIEW_PX = 288  # the camera view's side in the video
PAD_SCALE = 6  # each taxel as a 6x6 block: a pad (12x32) is 72x192
TEXT = (235, 235, 235)


def compose(frame: Frame, title: str) -> np.ndarray:
    """One video frame (H, W, 3) uint8 RGB: camera | left and right pads | stage marks."""
    view = cv2.resize(frame.image, (VIEW_PX, VIEW_PX), interpolation=cv2.INTER_NEAREST)
    index = np.clip(np.rint(frame.tactile * 255), 0, 255).astype(np.intp)  # (24, 32)
    pads = (COLORMAP_LUT[index] * 255).astype(np.uint8)  # (24, 32, 3) RGB, the training colormap
    pads = np.repeat(np.repeat(pads, PAD_SCALE, axis=0), PAD_SCALE, axis=1)  # (144, 192, 3)
    half = pads.shape[0] // 2
    panel = np.full((VIEW_PX, pads.shape[1] + 24, 3), 30, np.uint8)
    panel[22 : 22 + half, 12:-12] = pads[:half]  # left pad
    panel[44 + half : 44 + 2 * half, 12:-12] = pads[half:]  # right pad
    cv2.putText(panel, "left pad", (12, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.4, TEXT, 1)
    cv2.putText(panel, "right pad", (12, 38 + half), cv2.FONT_HERSHEY_SIMPLEX, 0.4, TEXT, 1)
    for row, (column, passed) in enumerate(frame.stages.items()):
        mark, colour = ("[x]", (120, 230, 120)) if passed else ("[ ]", TEXT)
        y = 60 + 2 * half + 16 * row
        cv2.putText(panel, f"{mark} {column}", (12, y), cv2.FONT_HERSHEY_SIMPLEX, 0.42, colour, 1)
    image = np.concatenate([view, panel], axis=1)
    cv2.putText(image, f"{title}  t={frame.time_s:4.1f} s", (6, VIEW_PX - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.42,
                TEXT, 1)  # fmt: skip
    return image


def write_video(frames: list[Frame], path: Path, fps: float, title: str) -> Path:
    """Atomically write `frames` as an H.264 MP4 at `fps` (a control step per frame)."""
    import av

    if not frames:
        raise ValueError(f"{path}: no frames to write")
    first = compose(frames[0], title)
    height, width = (side + side % 2 for side in first.shape[:2])  # yuv420p needs even sides
    with atomic_path(Path(path)) as tmp, av.open(str(tmp), mode="w", format="mp4") as container:
        stream = container.add_stream("libx264", rate=round(fps))
        stream.width, stream.height, stream.pix_fmt = width, height, "yuv420p"
        stream.options = {"preset": "veryfast", "crf": "23"}
        for frame in frames:
            image = np.zeros((height, width, 3), np.uint8)
            image[: first.shape[0], : first.shape[1]] = compose(frame, title)
            for packet in stream.encode(av.VideoFrame.from_ndarray(image, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return Path(path)
