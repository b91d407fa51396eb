"""The metadata of a safetensors weights file, read from its header alone (no torch import)."""

from __future__ import annotations

from pathlib import Path


def read_metadata(path: Path, format: str, what: str, writer: str) -> dict[str, str]:
    """The metadata of safetensors file `path`, which must be of `format` (else a ValueError saying
    it is not `what` and that `writer` writes one)."""
    from safetensors import safe_open

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such {what}")
    with safe_open(str(path), framework="numpy") as handle:
        metadata = handle.metadata() or {}
    if metadata.get("format") != format:
        raise ValueError(
            f"{path}: not a touchwild {what} (metadata format {metadata.get('format')!r}, expected "
            f"{format!r}); write it with {writer}"
        )
    return metadata
