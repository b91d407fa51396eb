"""Interop with other formats: the paper's released zarr replay buffers in, LeRobot datasets out."""
