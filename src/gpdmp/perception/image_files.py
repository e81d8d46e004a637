"""Image files for calibration: checked headers (PNG, JPEG, BMP, PNM) before decoding, globs."""

from __future__ import annotations

import glob as _glob
import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from gpdmp.errors import VisionError

#: Largest width or height of an image file, pixels (checked in the header, before decoding).
MAX_IMAGE_SIDE_PX: int = 10_000
#: Largest number of pixels of an image file (checked in the header, before decoding).
MAX_IMAGE_PIXELS: int = 100_000_000
#: Largest image file, bytes.
MAX_IMAGE_FILE_BYTES: int = 1 << 30

_JPEG_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}
_JPEG_NO_LENGTH = {0x01, 0xD8, *range(0xD0, 0xD8)}


def _jpeg_size(fh: Any, name: str) -> tuple[int, int]:
    """(width, height) from a JPEG's first SOF segment."""
    fh.seek(2)
    while True:
        byte = fh.read(1)
        if not byte:
            raise VisionError(f"{name}: JPEG without a frame header (truncated?)")
        if byte != b"\xff":
            continue
        marker = fh.read(1)
        while marker == b"\xff":  # fill bytes
            marker = fh.read(1)
        if not marker:
            raise VisionError(f"{name}: JPEG without a frame header (truncated?)")
        m = marker[0]
        if m in _JPEG_NO_LENGTH or m == 0x00:
            continue
        if m in (0xD9, 0xDA):  # end of image / start of scan before any frame header
            raise VisionError(f"{name}: JPEG without a frame header before its data")
        raw = fh.read(2)
        if len(raw) != 2:
            raise VisionError(f"{name}: truncated JPEG header")
        length = int.from_bytes(raw, "big")
        if length < 2:
            raise VisionError(f"{name}: bad JPEG segment length {length}")
        if m in _JPEG_SOF:
            seg = fh.read(5)
            if len(seg) != 5:
                raise VisionError(f"{name}: truncated JPEG frame header")
            height, width = int.from_bytes(seg[1:3], "big"), int.from_bytes(seg[3:5], "big")
            return width, height
        fh.seek(length - 2, os.SEEK_CUR)


def _pnm_size(head: bytes, name: str) -> tuple[int, int]:
    """(width, height) from a PBM/PGM/PPM header (``P1`` .. ``P6``)."""
    tokens: list[bytes] = []
    for line in head[2:].split(b"\n"):
        tokens.extend(line.split(b"#", 1)[0].split())
        if len(tokens) >= 2:
            break
    try:
        return int(tokens[0]), int(tokens[1])
    except (IndexError, ValueError):
        raise VisionError(f"{name}: bad PNM header") from None


def image_size_from_header(path: str | os.PathLike[str]) -> tuple[int, int]:
    """(width, height) of an image file in pixels, read from its header without decoding it.

    Supports PNG, JPEG, BMP and PBM/PGM/PPM, the formats :func:`read_image` accepts.

    Raises
    ------
    VisionError
        Not a regular file, an unsupported format or a damaged header.
    """
    p = Path(path)
    name = str(p)
    if not p.is_file():
        raise VisionError(
            f"{name}: no such image file" if not p.exists() else f"{name}: not a regular file"
        )
    try:
        with p.open("rb") as fh:
            head = fh.read(64)
            if head.startswith(b"\x89PNG\r\n\x1a\n"):
                if len(head) < 24 or head[12:16] != b"IHDR":
                    raise VisionError(f"{name}: damaged PNG header")
                return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
            if head.startswith(b"\xff\xd8"):
                return _jpeg_size(fh, name)
            if head.startswith(b"BM") and len(head) >= 26:
                dib = int.from_bytes(head[14:18], "little")
                if dib == 12:
                    w, h = (
                        int.from_bytes(head[18:20], "little"),
                        int.from_bytes(head[20:22], "little"),
                    )
                else:
                    w = int.from_bytes(head[18:22], "little", signed=True)
                    h = int.from_bytes(head[22:26], "little", signed=True)
                return abs(w), abs(h)
            if len(head) >= 3 and head[:1] == b"P" and head[1:2] in b"123456":
                return _pnm_size(head + fh.read(1024), name)
    except OSError as exc:
        raise VisionError(f"{name}: cannot read the image ({exc.strerror or exc})") from exc
    raise VisionError(f"{name}: not a readable image (not a PNG, JPEG, BMP or PPM/PGM file)")


def check_image_file(path: str | os.PathLike[str]) -> tuple[int, int]:
    """Check an image file before decoding it: regular, not empty, not too large; (width, height).

    Raises
    ------
    VisionError
        Not a regular file, empty or larger than :data:`MAX_IMAGE_FILE_BYTES`, an
        unsupported format, or a header declaring more than
        :data:`MAX_IMAGE_SIDE_PX` per side or :data:`MAX_IMAGE_PIXELS` pixels.
    """
    p = Path(path)
    if not p.exists():
        raise VisionError(f"{p}: no such image file")
    if not p.is_file():
        raise VisionError(f"{p}: not a regular file")
    size = p.stat().st_size
    if size == 0:
        raise VisionError(f"{p}: empty file")
    if size > MAX_IMAGE_FILE_BYTES:
        raise VisionError(f"{p}: {size / 2**20:.0f} MiB is too large for an image")
    width, height = image_size_from_header(p)
    if width <= 0 or height <= 0:
        raise VisionError(f"{p}: the header declares a {width} x {height} image")
    if max(width, height) > MAX_IMAGE_SIDE_PX or width * height > MAX_IMAGE_PIXELS:
        raise VisionError(
            f"{p}: the header declares a {width} x {height} image, larger than the "
            f"{MAX_IMAGE_SIDE_PX} x {MAX_IMAGE_SIDE_PX} pixels allowed"
        )
    return width, height


def read_image(path: str | os.PathLike[str]) -> np.ndarray:
    """Read an image file as uint8 (grey stays grey, colour becomes RGB).

    The file is checked first (:func:`check_image_file`): its header must declare
    at most :data:`MAX_IMAGE_SIDE_PX` pixels per side, so that a damaged or
    hostile header never makes the decoder allocate gigabytes.
    """
    p = Path(path)
    width, height = check_image_file(p)
    img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    if img is None or img.size == 0:
        raise VisionError(f"{p}: not a readable image")
    if img.shape[:2] not in ((height, width), (width, height)):  # (EXIF rotation)
        raise VisionError(
            f"{p}: the header declares {width} x {height} pixels, the image has "
            f"{img.shape[1]} x {img.shape[0]}"
        )
    if img.dtype != np.uint8:
        raise VisionError(f"{p}: only 8-bit images are supported, got {img.dtype}")
    if img.ndim == 3 and img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
    elif img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    return img


def expand_glob(pattern: str) -> list[Path]:
    """Sorted files matching a glob pattern (``~`` expanded); raise if none."""
    files = sorted(Path(p) for p in _glob.glob(os.path.expanduser(pattern)))
    files = [f for f in files if f.is_file()]
    if not files:
        raise VisionError(f"no files match {pattern!r}")
    return files
