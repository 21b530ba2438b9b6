"""A minimal PNG writer, so ``risky-envs render`` needs no imaging library beyond the env's own deps."""

from __future__ import annotations

import os
import struct
import zlib

import numpy as np

from risky_envs._atomic import atomic_path


def _chunk(tag: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)


def write_png(path: str | os.PathLike, frame: np.ndarray) -> None:
    """Write an ``(H, W, 3)`` uint8 RGB frame to ``path`` atomically."""
    frame = np.asarray(frame)
    if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
        raise ValueError(f"frame must be (H, W, 3) uint8, got shape {frame.shape} dtype {frame.dtype}")
    height, width, _ = frame.shape
    raw = b"".join(b"\x00" + frame[row].tobytes() for row in range(height))
    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    payload = b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", header) + _chunk(b"IDAT", zlib.compress(raw, 6))
    payload += _chunk(b"IEND", b"")
    with atomic_path(path) as tmp:
        tmp.write_bytes(payload)
