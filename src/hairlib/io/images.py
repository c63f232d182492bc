"""Image and mask files (PNG/JPEG via OpenCV), returned as RGB uint8 and float masks.

Images are (H, W, 3) uint8 RGB in memory (OpenCV's BGR order is converted at the boundary).
Masks are (H, W) float32 in [0, 1]. Row 0 is the top of the image; pixel (u, v) = (column,
row) with pixel centres at integer coordinates, matching :class:`Camera`.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np


def _decode(path: Path, what: str) -> np.ndarray:
    if not path.is_file():
        raise ValueError(f"{path}: {what} file not found")
    arr = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if arr is None or arr.size == 0:
        raise ValueError(f"{path}: unreadable or corrupt {what} file")
    return arr


def _to_unit(arr: np.ndarray, path: Path) -> np.ndarray:
    """Integer or float samples to float32 in [0, 1]."""
    if arr.dtype == np.uint8:
        return arr.astype(np.float32) / 255.0
    if arr.dtype == np.uint16:
        return arr.astype(np.float32) / 65535.0
    if np.issubdtype(arr.dtype, np.floating):
        a = arr.astype(np.float32)
        if not np.all(np.isfinite(a)) or a.min() < 0 or a.max() > 1:
            raise ValueError(f"{path}: floating-point samples must be finite and in [0, 1]")
        return a
    raise ValueError(f"{path}: unsupported sample type {arr.dtype}")


def read_image(path: str | Path) -> np.ndarray:
    """Read an image as (H, W, 3) uint8 RGB.

    Grey images are replicated to three channels, an alpha channel is dropped, 16-bit
    samples are rounded to 8 bits (x / 257).
    Raises:
        ValueError naming the file when it is missing, corrupt or has an unsupported layout.
    """
    path = Path(path)
    arr = _decode(path, "image")
    if arr.dtype == np.uint16:
        arr = np.round(arr.astype(np.float32) / 257.0).astype(np.uint8)
    elif arr.dtype != np.uint8:
        arr = np.round(_to_unit(arr, path) * 255.0).astype(np.uint8)
    if arr.ndim == 2:
        arr = np.repeat(arr[:, :, None], 3, axis=2)
    elif arr.ndim == 3 and arr.shape[2] == 1:
        arr = np.repeat(arr, 3, axis=2)
    elif arr.ndim == 3 and arr.shape[2] in (3, 4):
        arr = arr[:, :, 2::-1]  # BGR(A) -> RGB
    else:
        raise ValueError(f"{path}: unsupported image layout {arr.shape}")
    return np.ascontiguousarray(arr)


def read_mask(path: str | Path) -> np.ndarray:
    """Read a mask as (H, W) float32 in [0, 1] (8- or 16-bit, grey, RGB or RGBA).

    Channel rule: grey is used as is; RGB uses the first (red) channel; RGBA uses the alpha
    channel when it is not constant, else the red channel. 8-bit values are divided by 255,
    16-bit by 65535.
    Raises:
        ValueError naming the file when it is missing, corrupt or has an unsupported layout.
    """
    path = Path(path)
    arr = _decode(path, "mask")
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if arr.ndim == 3 and arr.shape[2] == 4:
        alpha = arr[:, :, 3]
        arr = alpha if alpha.min() != alpha.max() else arr[:, :, 2]
    elif arr.ndim == 3 and arr.shape[2] == 3:
        arr = arr[:, :, 2]  # OpenCV stores BGR: index 2 is red, the file's first channel
    elif arr.ndim != 2:
        raise ValueError(f"{path}: unsupported mask layout {arr.shape}")
    return np.ascontiguousarray(_to_unit(arr, path))


def image_size(path: str | Path) -> tuple[int, int]:
    """(width, height) of an image file in pixels (decodes the file; errors as read_image)."""
    path = Path(path)
    arr = _decode(path, "image")
    return int(arr.shape[1]), int(arr.shape[0])


def _write(path: Path, arr: np.ndarray, params: list[int]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    ok = cv2.imwrite(str(path), arr, params)
    if not ok:
        raise ValueError(f"{path}: OpenCV could not write this file (unsupported extension?)")


def write_image(path: str | Path, image: np.ndarray, *, jpeg_quality: int = 95) -> None:
    """Write an (H, W, 3) uint8 RGB (or (H, W) grey) image; format from the extension.

    JPEG files use ``jpeg_quality``; PNG files are lossless.
    """
    path = Path(path)
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise ValueError(f"{path}: image must be uint8, got {img.dtype}")
    if img.ndim == 3 and img.shape[2] == 3:
        img = np.ascontiguousarray(img[:, :, ::-1])
    elif img.ndim != 2:
        raise ValueError(f"{path}: image must be (H, W, 3) or (H, W), got {img.shape}")
    if img.shape[0] < 1 or img.shape[1] < 1:
        raise ValueError(f"{path}: empty image {img.shape}")
    params = [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)] if path.suffix.lower() in (".jpg", ".jpeg") else []
    _write(path, img, params)


def write_mask(path: str | Path, mask: np.ndarray) -> None:
    """Write an (H, W) mask (float in [0, 1] or bool) as an 8-bit grey PNG (round(255 m))."""
    path = Path(path)
    m = np.asarray(mask)
    if m.ndim != 2 or m.shape[0] < 1 or m.shape[1] < 1:
        raise ValueError(f"{path}: mask must be a non-empty (H, W) array, got {m.shape}")
    m = m.astype(np.float64)
    if not np.all(np.isfinite(m)) or m.min() < 0 or m.max() > 1:
        raise ValueError(f"{path}: mask values must be finite and in [0, 1]")
    if path.suffix.lower() != ".png":
        raise ValueError(f"{path}: masks are written as PNG only")
    _write(path, np.round(m * 255.0).astype(np.uint8), [])
