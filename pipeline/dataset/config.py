"""The `dataset:` section of params.yaml, typed and validated at load."""

from __future__ import annotations

from pydantic import Field

from touchwild.formats.params import Params
from touchwild.formats.preprocess import DEADBAND_COUNTS, IMAGE_SIZE, JPEG_QUALITY, QUIET_SHARE, SCALE_COUNTS


class CalibrationParams(Params):
    """One fixed scale per sensor; a per-taxel baseline fitted per session from contact-free frames."""

    scale_counts: float = Field(
        SCALE_COUNTS, gt=0, description="counts above baseline that read 1.0 (saturation)"
    )
    deadband_counts: float = Field(
        DEADBAND_COUNTS, ge=0, description="counts above baseline still read as no contact"
    )
    quiet_share: float = Field(
        QUIET_SHARE, gt=0, le=1, description="share of a session's quietest pad frames taken as contact-free"
    )
    sensor_scale_counts: dict[str, float] = Field(
        default_factory=dict, description="per-sensor scale overrides, by id"
    )


class DatasetParams(Params):
    """The `dataset:` section of params.yaml (docs/dataset.md)."""

    image_size_px: int = Field(
        IMAGE_SIZE, gt=0, multiple_of=2, description="even: video frames are resized as 4:2:0 planes"
    )
    crop_fraction: float = Field(1.0, gt=0, le=1)
    jpeg_quality: int = Field(JPEG_QUALITY, ge=1, le=100)
    row_group_rows: int = Field(256, gt=0, description="samples per Parquet row group (the shuffle unit)")
    skip_lead_in: bool = Field(
        True, description="leave out the frames of the QR lead-in (counted per episode)"
    )
    lead_in_margin_s: float = Field(
        0.5, ge=0, description="frames also left out after the last one showing a code"
    )
    calibration: CalibrationParams = CalibrationParams()
    contact_sheet_frames: int = Field(8, ge=1, description="frames per demo on the contact sheet")
    workers: int = Field(0, ge=0, description="processes (one per demo); 0 = every core")
