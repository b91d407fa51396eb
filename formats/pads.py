"""The pads' taxel geometry and counts, declared once for every floor.

Each pad is a 12x32 grid of taxels, sent and stored row-major (384 values, 10-bit ADC counts).
The dataset stacks the two pads into one 24x32 image: the left pad in rows 0-11, the right pad
in rows 12-23 (768 values, row-major).
"""

from __future__ import annotations

PAD_ROWS = 12
PAD_COLS = 32
PAD_SHAPE = (PAD_ROWS, PAD_COLS)  # one pad's frame
PAD_TAXELS = PAD_ROWS * PAD_COLS  # 384 values per pad frame
ADC_MAX = 1023  # 10-bit counts: 0..1023

PAD_SIDES = ("left", "right")  # stacking order, top to bottom
TACTILE_ROWS = len(PAD_SIDES) * PAD_ROWS  # 24
TACTILE_SHAPE = (TACTILE_ROWS, PAD_COLS)  # (24, 32) stacked image
TACTILE_TAXELS = TACTILE_ROWS * PAD_COLS  # 768 values per sample
