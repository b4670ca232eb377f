"""Procedural textures (numpy + cv2) written once to a PNG cache, so PyBullet can load them by file.

Each family draws from its own `Palette` (hue bands and patterns): `sparse` and `dense` share one,
`assorted` and `composite` take their hues with patterns of their own, `unknown` and `novel` share none
with them or with each other.
"""

from __future__ import annotations

import colorsys
import hashlib
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

Rgb = tuple[float, float, float]
SIZE = 128

# Hue bands in degrees: the known families (sparse, dense), unknown and novel never overlap (>= 5 deg apart).
KNOWN_HUES = ((0.0, 40.0), (100.0, 140.0), (200.0, 240.0))
UNKNOWN_HUES = ((160.0, 190.0), (270.0, 340.0))
NOVEL_HUES = ((48.0, 92.0), (246.0, 264.0))


def cache_dir() -> Path:
    """Where PNGs go: $SIM_TEXTURE_CACHE or a folder in the system temp dir."""
    path = Path(os.environ.get("SIM_TEXTURE_CACHE", Path(tempfile.gettempdir()) / "sim_textures"))
    path.mkdir(parents=True, exist_ok=True)
    return path


def random_color(rng: np.random.Generator, palette: Palette) -> Rgb:
    """A colour from the palette's hue bands, a grey in `grey_share` of the draws."""
    if palette.grey_share > 0.0 and rng.random() < palette.grey_share:
        v = float(rng.uniform(0.25, 0.9))
        return (v, v, v)
    bands = palette.hues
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


def rings(rng: np.random.Generator, a: Rgb, b: Rgb) -> np.ndarray:
    """Concentric rings around a random centre."""
    n = int(rng.integers(3, 7))
    i, j = np.indices((SIZE, SIZE))
    ci, cj = rng.uniform(0.3, 0.7, 2) * SIZE
    return _two_tone((np.hypot(i - ci, j - cj) * n * 2 // SIZE).astype(int) % 2 == 0, a, b)


def chevron(rng: np.random.Generator, a: Rgb, b: Rgb) -> np.ndarray:
    """Zigzag bands (a herringbone-like V repeated down the texture)."""
    n, teeth = int(rng.integers(3, 7)), int(rng.integers(2, 5))
    i, j = np.indices((SIZE, SIZE))
    zig = np.abs((j * teeth * 2 / SIZE) % 2 - 1) * SIZE / (teeth * 2)
    return _two_tone(((i + zig) * n // SIZE).astype(int) % 2 == 0, a, b)


def mosaic(rng: np.random.Generator, a: Rgb, b: Rgb) -> np.ndarray:
    """Square cells coloured at random between `a` and `b` (a pixelated camouflage)."""
    n = int(rng.integers(4, 10))
    cells = rng.random((n, n)) < 0.5
    i, j = np.indices((SIZE, SIZE)) * n // SIZE
    return _two_tone(cells[i, j], a, b)


def weave(rng: np.random.Generator, a: Rgb, b: Rgb) -> np.ndarray:
    """Basket weave: blocks of horizontal and vertical stripes alternating like a checkerboard."""
    n, stripes = int(rng.integers(2, 5)), 3
    i, j = np.indices((SIZE, SIZE))
    block = (i * n // SIZE + j * n // SIZE) % 2 == 0
    along = np.where(block, i, j) * n * stripes * 2 // SIZE
    return _two_tone(along % 2 == 0, a, b)


def vstripes(rng: np.random.Generator, a: Rgb, b: Rgb) -> np.ndarray:
    n = int(rng.integers(3, 9))
    j = np.indices((SIZE, SIZE))[1] * n * 2 // SIZE
    return _two_tone(j % 2 == 0, a, b)


def plaid(rng: np.random.Generator, a: Rgb, b: Rgb) -> np.ndarray:
    """Crossing bands: `b` where a horizontal and a vertical band meet, half-tones where one passes."""
    n = int(rng.integers(2, 6))
    i, j = np.indices((SIZE, SIZE)) * n * 2 // SIZE
    weight = ((i % 2 == 0).astype(np.float64) + (j % 2 == 0)) / 2.0
    return (weight[..., None] * _u8(b) + (1.0 - weight[..., None]) * _u8(a)).astype(np.uint8)


def speckle(rng: np.random.Generator, a: Rgb, b: Rgb) -> np.ndarray:
    """Fine value noise between `a` and `b`: concrete, carpet, painted plaster."""
    cells = int(rng.integers(16, 48))
    field = cv2.resize(rng.random((cells, cells)), (SIZE, SIZE), interpolation=cv2.INTER_LINEAR)
    return (field[..., None] * _u8(b) + (1.0 - field[..., None]) * _u8(a)).astype(np.uint8)


Pattern = Callable[[np.random.Generator, Rgb, Rgb], np.ndarray]


@dataclass(frozen=True)
class Palette:
    """A family's look: hue bands, the share of greys, obstacle and floor patterns, and the colour of
    every shape when obstacles are not randomized (`default`, by shape; `other` for the rest)."""

    hues: tuple[tuple[float, float], ...]
    grey_share: float
    obstacle_patterns: tuple[Pattern, ...]
    floor_patterns: tuple[Pattern, ...]
    default: dict[str, Rgb]
    other: Rgb


# Brick: dense's brick wall only. Unknown shares no pattern with the known families, novel none with either.
KNOWN = Palette(KNOWN_HUES, 0.15, (checker, hstripes), (tiles, planks),
                {"box": (0.7, 0.2, 0.2), "cylinder": (0.2, 0.3, 0.7), "wall": (0.6, 0.6, 0.6),
                 "brick_wall": (0.6, 0.3, 0.2)}, (0.6, 0.6, 0.6))
# The training family of assorted shapes: the known hues, patterns found in no other family.
ASSORTED = Palette(KNOWN_HUES, 0.15, (vstripes, plaid, speckle), (tiles, planks, speckle), {},
                   (0.6, 0.6, 0.6))
UNKNOWN = Palette(UNKNOWN_HUES, 0.0, (dots, diagonal, blobs), (terrazzo, blobs), {}, (0.6, 0.2, 0.6))
NOVEL = Palette(NOVEL_HUES, 0.0, (rings, chevron, mosaic), (weave, mosaic), {}, (0.75, 0.7, 0.15))
PALETTES: dict[str, Palette] = {"sparse": KNOWN, "dense": KNOWN, "unknown": UNKNOWN, "novel": NOVEL,
                                 "assorted": ASSORTED, "composite": ASSORTED}


def write_png(img: np.ndarray) -> Path:
    """Store an RGB texture under a name from its content hash (atomic: parallel workers share it)."""
    bgr = np.ascontiguousarray(img[..., ::-1])
    path = cache_dir() / f"{hashlib.sha1(bgr.tobytes()).hexdigest()[:20]}.png"
    if not path.exists():
        tmp = path.with_suffix(f".{os.getpid()}.tmp.png")
        cv2.imwrite(str(tmp), bgr)
        os.replace(tmp, path)
    return path
