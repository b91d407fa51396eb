"""The dataset stage's pieces: params, upstream outputs, calibration, the samples writer, tables, card."""
