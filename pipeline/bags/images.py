"""Camera messages to model input: decode sensor_msgs Image/CompressedImage to RGB uint8 and resize
to the network's input size with OpenCV, and tell when a recording is far smaller than that size."""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

# encoding -> (channels, OpenCV conversion to RGB or None when already RGB)
_ENCODINGS: dict[str, tuple[int, int | None]] = {
    "rgb8": (3, None),
    "bgr8": (3, cv2.COLOR_BGR2RGB),
    "rgba8": (4, cv2.COLOR_RGBA2RGB),
    "bgra8": (4, cv2.COLOR_BGRA2RGB),
    "mono8": (1, cv2.COLOR_GRAY2RGB),
}


def image_to_rgb(height: int, width: int, encoding: str, step: int, data: np.ndarray) -> np.ndarray:
    """An uncompressed sensor_msgs/Image as (height, width, 3) RGB uint8; ValueError if unsupported."""
    if encoding not in _ENCODINGS:
        raise ValueError(f"image encoding {encoding!r} not supported (supported: {', '.join(_ENCODINGS)})")
    channels, conversion = _ENCODINGS[encoding]
    row_bytes = width * channels
    if step < row_bytes or len(data) < step * height:
        raise ValueError(f"image data of {len(data)} bytes too short for {width}x{height} {encoding}, "
                         f"step {step}")
    # Rows may be padded (step > width * channels); the view drops the padding without a copy.
    pixels = np.asarray(data[: step * height], dtype=np.uint8).reshape(height, step)[:, :row_bytes]
    pixels = pixels.reshape(height, width, channels)
    if conversion is None:
        return pixels
    return cv2.cvtColor(np.ascontiguousarray(pixels), conversion)


def compressed_to_rgb(data: np.ndarray) -> np.ndarray:
    """A sensor_msgs/CompressedImage payload (jpeg or png) as RGB uint8; ValueError if undecodable."""
    bgr = cv2.imdecode(np.asarray(data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ValueError("compressed image is neither a decodable jpeg nor png")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def message_to_rgb(msg: Any, msgtype: str) -> np.ndarray:
    """Either camera message type (a deserialized rosbags message) as RGB uint8."""
    if msgtype == "sensor_msgs/msg/CompressedImage":
        return compressed_to_rgb(msg.data)
    return image_to_rgb(msg.height, msg.width, msg.encoding, msg.step, msg.data)


def resize_to_model(rgb: np.ndarray, width: int, height: int) -> np.ndarray:
    """RGB image at the model's input size; INTER_AREA averages pixels, so shrinking does not alias."""
    if rgb.shape[0] == height and rgb.shape[1] == width:
        return rgb
    return cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA)


UPSCALE_WARNING = 2.0  # recorded images this many times smaller than the model input, in width or height


def much_smaller(recorded: tuple[int, int], model: tuple[int, int]) -> bool:
    """Whether a recorded (width, height) is less than half the model input's in either dimension:
    upscaled that far, the frames carry little of what the network is meant to see (a wrong camera
    topic or a thumbnail stream, most likely)."""
    return any(size * UPSCALE_WARNING < target for size, target in zip(recorded, model, strict=True))
