"""Procedural textures (numpy + cv2) written once to a PNG cache, so PyBullet can load them by file.

Each family draws from its own patterns and hue bands; `unknown` shares none with `sparse`/`dense`.
"""

from __future__ import annotations

import colorsys
import hashlib
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

Rgb = tuple[float, float, float]
SIZE = 128

# Hue bands in degrees: the known families (sparse, dense) and the unknown one never overlap.
KNOWN_HUES = ((0.0, 40.0), (100.0, 140.0), (200.0, 240.0))
UNKNOWN_HUES = ((160.0, 190.0), (270.0, 340.0))


def cache_dir() -> Path:
    """Where PNGs go: $SIM_TEXTURE_CACHE or a folder in the system temp dir."""
    path = Path(os.environ.get("SIM_TEXTURE_CACHE", Path(tempfile.gettempdir()) / "sim_textures"))
    path.mkdir(parents=True, exist_ok=True)
    return path


def random_color(rng: np.random.Generator, unknown: bool, grey_share: float = 0.15) -> Rgb:
    """A colour from the family's hue bands (known families also get some greys)."""
    if not unknown and rng.random() < grey_share:
        v = float(rng.uniform(0.25, 0.9))
        return (v, v, v)
    bands = UNKNOWN_HUES if unknown else KNOWN_HUES
    lo, hi = bands[int(rng.integers(len(bands)))]
    hue = float(rng.uniform(lo, hi)) / 360.0
    return colorsys.hsv_to_rgb(hue, float(rng.uniform(0.5, 1.0)), float(rng.uniform(0.45, 1.0)))


def _u8(rgb: Rgb) -> np.ndarray:
    return (np.asarray(rgb) * 255).astype(np.uint8)


def _two_tone(mask: np.ndarray, a: Rgb, b: Rgb) -> np.ndarray:
    return np.where(mask[..., None], _u8(a), _u8(b))


def checker(rng: np.random.Generator, a: Rgb, b: Rgb) -> np.ndarray:
    n = int(rng.integers(2, 6))
    i, j = np.indices((SIZE, SIZE)) * n // SIZE
    return _two_tone((i + j) % 2 == 0, a, b)


def hstripes(rng: np.random.Generator, a: Rgb, b: Rgb) -> np.ndarray:
    n = int(rng.integers(3, 9))
    i = np.indices((SIZE, SIZE))[0] * n * 2 // SIZE
    return _two_tone(i % 2 == 0, a, b)


def brick(rng: np.random.Generator, a: Rgb, b: Rgb) -> np.ndarray:
    """Running-bond bricks in shades of `a` with mortar `b` (rows offset by half a brick)."""
    rows, cols, mortar = 8, 4, 3
    i, j = np.indices((SIZE, SIZE))
    row = i * rows // SIZE
    shifted = j + (row % 2) * (SIZE // cols // 2)
    col = shifted * cols // SIZE
    shade = rng.uniform(0.75, 1.15, size=(rows, cols + 1))[row, col % (cols + 1)]
    img = np.clip(_u8(a)[None, None, :] * shade[..., None], 0, 255).astype(np.uint8)
    joint = (i % (SIZE // rows) < mortar) | (shifted % (SIZE // cols) < mortar)
    img[joint] = _u8(b)
    return img


def tiles(rng: np.random.Generator, a: Rgb, b: Rgb) -> np.ndarray:
    n, grout = int(rng.integers(2, 5)), 3
    i, j = np.indices((SIZE, SIZE))
    return _two_tone((i % (SIZE // n) < grout) | (j % (SIZE // n) < grout), b, a)


def planks(rng: np.random.Generator, a: Rgb, b: Rgb) -> np.ndarray:
    """Wood-like floor: bands along x with grain noise."""
    n = int(rng.integers(4, 9))
    i = np.indices((SIZE, SIZE))[0]
    grain = cv2.resize(rng.uniform(0.8, 1.1, size=(SIZE, 8)), (SIZE, SIZE))
    base = np.where(((i * n // SIZE) % 2 == 0)[..., None], _u8(a), _u8(b)).astype(np.float64)
    return np.clip(base * grain[..., None], 0, 255).astype(np.uint8)


def dots(rng: np.random.Generator, a: Rgb, b: Rgb) -> np.ndarray:
    n = int(rng.integers(3, 7))
    cell = SIZE / n
    i, j = np.indices((SIZE, SIZE))
    di, dj = (i % cell) - cell / 2, (j % cell) - cell / 2
    return _two_tone(di * di + dj * dj < (0.3 * cell) ** 2, a, b)


def diagonal(rng: np.random.Generator, a: Rgb, b: Rgb) -> np.ndarray:
    n = int(rng.integers(3, 8))
    i, j = np.indices((SIZE, SIZE))
    return _two_tone(((i + j) * n // SIZE) % 2 == 0, a, b)


def blobs(rng: np.random.Generator, a: Rgb, b: Rgb) -> np.ndarray:
    """Smoothed random noise thresholded into camouflage-like patches."""
    small = rng.random((6, 6))
    field = cv2.resize(small, (SIZE, SIZE), interpolation=cv2.INTER_CUBIC)
    return _two_tone(field > np.median(field), a, b)


def terrazzo(rng: np.random.Generator, a: Rgb, b: Rgb) -> np.ndarray:
    img = np.full((SIZE, SIZE, 3), _u8(a), np.uint8)
    for _ in range(60):
        c = (int(rng.integers(SIZE)), int(rng.integers(SIZE)))
        cv2.circle(img, c, int(rng.integers(1, 4)), tuple(int(v) for v in _u8(b)), -1)
    return img


Pattern = Callable[[np.random.Generator, Rgb, Rgb], np.ndarray]

# Obstacle and floor patterns (brick: dense's brick wall only), keyed by `unknown` (True: unknown family).
OBSTACLE_PATTERNS: dict[bool, tuple[Pattern, ...]] = {
    False: (checker, hstripes), True: (dots, diagonal, blobs)}
FLOOR_PATTERNS: dict[bool, tuple[Pattern, ...]] = {False: (tiles, planks), True: (terrazzo, blobs)}


def write_png(img: np.ndarray) -> Path:
    """Store an RGB texture under a name from its content hash (atomic: parallel workers share it)."""
    bgr = np.ascontiguousarray(img[..., ::-1])
    path = cache_dir() / f"{hashlib.sha1(bgr.tobytes()).hexdigest()[:20]}.png"
    if not path.exists():
        tmp = path.with_suffix(f".{os.getpid()}.tmp.png")
        cv2.imwrite(str(tmp), bgr)
        os.replace(tmp, path)
    return path
