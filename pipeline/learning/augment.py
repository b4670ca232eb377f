"""Batched training-time augmentation, vectorized over the batch (no Python loop per sample):

- a left-right flip that mirrors the range axis of the labels;
- photometric: a hue rotation, per-channel gain and a small channel mix (white balance), contrast about
  the frame's mean grey, brightness, a blend toward a 3x3 blur, pixel noise;
- geometric: a random translation of a few pixels and a small zoom, labels unchanged.

Why the labels may stay when the image moves (tiago's camera, 80x64, 58 x 48 degrees, 1 m up, pitched 35
degrees): a column is 0.73 degrees and each of the 5 ranges spans 11.6 degrees (16 columns), so a 2-column
shift moves a point by 1.5 degrees, an eighth of a range: only an obstacle within that of a range boundary
could change range, by as much as the camera's own mounting tolerance moves it. A row is 0.75 degrees of
tilt: on the floor 1 m ahead that is 3 cm, 3 m ahead 13 cm, under the grid's 0.2 m between distances
(16 over 3 m), and a tilt the robot's rocking when it brakes produces as well. A 5 % zoom moves the frame's
edges by the same 1.5 degrees and its centre not at all. Larger moves would stop being label-preserving,
so the defaults stay at this scale (vertical smaller than horizontal: the far rows are the sensitive ones).

Why the hue turns all the way round: what makes an obstacle is its shape against the floor, not its colour,
yet the training families draw their colours from three hue bands (sim/textures.py), so without it a
network may learn that only those hues stand up. A rotation about the grey axis keeps every grey, every
pixel's channel sum and every edge between two colours, so it changes what the colours are, not where
they change.

Cost: the colour steps, composed into one affine map per frame, run on planar float frames (N, 3, H, W),
as one batched (3 x 3) by (3 x H*W) product; on channels-last pixels the same map was a (H*W x 3) by
(3 x 3) product per frame, 9x slower. The blur and the noise run channels-last, the network's layout, where
the depthwise blur is 15x faster than on planar frames. With the geometric parts on, the flip is folded
into the resampling (a mirrored source grid), so no pass over the batch is spent on it. The default chain
costs about 9 ms per batch of 64 frames at 80x64 on one thread, 17 ms before both changes (5 against
10 ms on two); the resampling and the blur are most of what is left (bench/train prints its share of
the loop's step).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor

NOISE_BANK_BATCHES = 4  # the noise bank holds this many batches of N(0, 1) pixels
MEAN_STRIDE = 4         # the contrast pivot (a frame's mean grey) from every 4th row and column
BINOMIAL_3X3 = torch.tensor([[1.0, 2.0, 1.0], [2.0, 4.0, 2.0], [1.0, 2.0, 1.0]]) / 16.0


@dataclass(frozen=True)
class Augmentation:
    """Switches of `cfg.train.augment` (documented in conf/train/default.yaml); a zero turns a part off."""

    flip: bool
    hue_deg: float      # rotation of every colour about the grey axis drawn from +- hue_deg degrees
    color_gain: float   # per-channel gain drawn from 1 +- color_gain
    channel_mix: float  # each channel takes up to +- channel_mix of each other channel
    contrast: float     # scale about the frame's mean grey, 1 +- contrast
    brightness: float   # offset +- brightness, 0..255 units
    blur: float         # blend toward the 3x3 binomial blur, weight drawn from [0, blur]
    noise_std: float    # Gaussian pixel noise, 0..255 units
    shift_x_px: float   # horizontal translation drawn from +- shift_x_px pixels
    shift_y_px: float   # vertical translation drawn from +- shift_y_px pixels
    scale: float        # zoom about the centre drawn from 1 +- scale

    @property
    def colour(self) -> bool:
        return (self.hue_deg > 0 or self.color_gain > 0 or self.channel_mix > 0 or self.contrast > 0
                or self.brightness > 0)

    @property
    def geometric(self) -> bool:
        return self.shift_x_px > 0 or self.shift_y_px > 0 or self.scale > 0


def hue_rotation(angles: Tensor) -> Tensor:
    """(N, 3, 3) rotations of RGB by `angles` (N,) radians about the grey axis (1, 1, 1) / sqrt(3)
    (Rodrigues' formula): greys stay, hues turn."""
    n = angles.shape[0]
    axis = torch.full((3,), 3.0 ** -0.5, device=angles.device)
    cross = axis[0] * torch.tensor([[0.0, -1.0, 1.0], [1.0, 0.0, -1.0], [-1.0, 1.0, 0.0]],
                                   device=angles.device)  # the axis' cross-product matrix
    cos, sin = angles.cos().view(n, 1, 1), angles.sin().view(n, 1, 1)
    return cos * torch.eye(3, device=angles.device) + sin * cross + (1.0 - cos) * torch.outer(axis, axis)


def flip_cells(labels: Tensor, mask: Tensor, which: Tensor) -> tuple[Tensor, Tensor]:
    """Reverse the range axis of the labels and mask (N, P, R) of the frames selected by `which` (N,)
    bool, because column 0 of the labels is the leftmost range."""
    pick = which.view(-1, 1, 1)
    return torch.where(pick, labels.flip(-1), labels), torch.where(pick, mask.flip(-1), mask)


def flip_horizontal(images: Tensor, labels: Tensor, mask: Tensor,
                    which: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Mirror the frames (N, H, W, 3) selected by `which` (N,) bool, image columns and label ranges both."""
    return torch.where(which.view(-1, 1, 1, 1), images.flip(2), images), *flip_cells(labels, mask, which)


def translate_and_zoom(images: Tensor, shift_px: Tensor, zoom: Tensor,
                       mirror: Tensor | None = None) -> Tensor:
    """Float frames (N, 3, H, W) resampled (bilinear, edges repeated) so that the content moves by
    `shift_px` (N, 2) pixels (x right, y down) and is magnified `zoom` (N,) times about the centre; the
    frames selected by `mirror` (N,) bool are mirrored left-right first (their source grid reversed:
    the pixel centres are symmetric about 0, so the mirror is exact)."""
    n, _, height, width = images.shape
    device = images.device

    def source(size: int, shift: Tensor) -> Tensor:
        """(N, size) input coordinates in grid_sample's [-1, 1] units (2 / size per pixel) of each output
        pixel centre: no rotation, so each axis maps on its own and the grid is their broadcast."""
        centres = (2.0 * torch.arange(size, device=device) + 1.0) / size - 1.0
        return centres / zoom.view(-1, 1) - 2.0 * shift.view(-1, 1) / size

    xs, ys = source(width, shift_px[:, 0]), source(height, shift_px[:, 1])
    if mirror is not None:
        xs = torch.where(mirror.view(-1, 1), -xs, xs)
    grid = torch.stack(torch.broadcast_tensors(xs.view(n, 1, width), ys.view(n, height, 1)), dim=-1)
    return F.grid_sample(images, grid, mode="bilinear", padding_mode="border", align_corners=False)


def binomial_blur(images: Tensor) -> Tensor:
    """Float frames (N, 3, H, W) through a 3x3 binomial (Gaussian-like, sigma ~0.85 px) filter. Zero
    padding leaves 3/4 of the weight on a border row or column (the kernel is separable: (1 2 1) / 4 per
    axis), so those are scaled back by 4/3 (corners twice): the border does not darken."""
    kernel = BINOMIAL_3X3.to(images.device).expand(3, 1, 3, 3)
    out = F.conv2d(images, kernel, padding=1, groups=3)
    for axis in (2, 3):
        out.narrow(axis, 0, 1).mul_(4.0 / 3.0)
        out.narrow(axis, out.shape[axis] - 1, 1).mul_(4.0 / 3.0)
    return out


class Augmenter:
    """uint8 batches (N, H, W, 3) -> augmented float (N, 3, H, W) in 0..255 units, channels-last memory.

    Every random draw comes from `generator` in a fixed order, so a seed gives the same batches.
    Noise comes from a bank of Gaussian pixels drawn once: each batch adds a randomly offset contiguous
    slice of it, because drawing a million normals per batch costs as much as a third of the step.
    """

    def __init__(self, aug: Augmentation, frame_shape: tuple[int, int, int], batch_size: int,
                 generator: torch.Generator) -> None:
        self.aug, self.generator = aug, generator
        self.frame_size = frame_shape[0] * frame_shape[1] * frame_shape[2]
        self.noise_bank = torch.empty(0, device=generator.device)
        if aug.noise_std > 0:
            size = NOISE_BANK_BATCHES * batch_size * self.frame_size
            self.noise_bank = torch.randn(size, device=generator.device, generator=generator)

    def __call__(self, images: Tensor, labels: Tensor, mask: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        aug, n = self.aug, images.shape[0]
        mirror = self._uniform(n) < 0.5 if aug.flip else None
        if mirror is not None and aug.geometric:  # the resampling mirrors the frames
            labels, mask = flip_cells(labels, mask, mirror)
        elif mirror is not None:
            images, labels, mask = flip_horizontal(images, labels, mask, mirror)
        if not (aug.colour or aug.geometric or aug.blur > 0 or aug.noise_std > 0):
            return images.float().permute(0, 3, 1, 2), labels, mask  # channels-last memory as it is
        # planar float frames; the layout change is cheap on uint8 (a quarter of the bytes)
        out = images.permute(0, 3, 1, 2).contiguous().float()
        if aug.colour:
            out = self._colour(images, out)
        if aug.geometric:
            shift = torch.tensor([aug.shift_x_px, aug.shift_y_px], device=out.device) * self._spread(n, 2)
            zoom = 1.0 + aug.scale * self._spread(n)
            out = translate_and_zoom(out, shift, zoom, mirror)
        # channels-last from here: what the network runs in, and where the depthwise blur is fast (15x)
        out = out.contiguous(memory_format=torch.channels_last)
        if aug.blur > 0:
            weight = aug.blur * self._uniform(n).view(-1, 1, 1, 1)
            out = torch.lerp(out, binomial_blur(out), weight)
        if aug.noise_std > 0:
            noise = self._noise(n).view(n, *out.shape[2:], 3).permute(0, 3, 1, 2)
            out = out.add_(noise, alpha=aug.noise_std)
        if aug.colour or aug.noise_std > 0:
            out = out.clamp_(0.0, 255.0)
        return out, labels, mask

    def _colour(self, images: Tensor, planar: Tensor) -> Tensor:
        """Hue, gain, channel mix, contrast and brightness of the planar frames (N, 3, H, W) as one affine
        map per frame: out = A x + b with A = contrast * (diag(gain) + mix) hue and b = (1 - contrast) *
        mean grey (of the uint8 `images`) + brightness."""
        aug, n, device = self.aug, images.shape[0], images.device
        colour = torch.diag_embed(1.0 + aug.color_gain * self._spread(n, 3))
        if aug.channel_mix > 0:
            off_diagonal = 1.0 - torch.eye(3, device=device)
            colour = colour + aug.channel_mix * self._spread(n, 3, 3) * off_diagonal
        if aug.hue_deg > 0:  # drawn only when on: a chain without it draws what it drew before hue existed
            colour = colour @ hue_rotation(torch.deg2rad(aug.hue_deg * self._spread(n)))
        contrast = (1.0 + aug.contrast * self._spread(n)).view(-1, 1, 1)
        offset = aug.brightness * self._spread(n).view(-1, 1, 1)
        if aug.contrast > 0:
            grey = images[:, ::MEAN_STRIDE, ::MEAN_STRIDE].float().mean(dim=(1, 2, 3)).view(-1, 1, 1)
            offset = offset + (1.0 - contrast) * grey
        # the offset added after the product: baddbmm would first copy its broadcast into the output
        out = torch.bmm(contrast * colour, planar.view(n, 3, -1)).view(planar.shape)
        return out.add_(offset.view(-1, 1, 1, 1))

    def _uniform(self, *shape: int) -> Tensor:
        return torch.rand(*shape, device=self.generator.device, generator=self.generator)

    def _spread(self, *shape: int) -> Tensor:
        """Uniform draws in [-1, 1)."""
        return 2.0 * self._uniform(*shape) - 1.0

    def _noise(self, n: int) -> Tensor:
        length = n * self.frame_size
        if length > len(self.noise_bank):  # a batch larger than the bank's: draw it fresh
            return torch.randn(length, device=self.noise_bank.device, generator=self.generator)
        high = len(self.noise_bank) - length + 1
        offset = int(torch.randint(high, (1,), device=self.noise_bank.device, generator=self.generator))
        return self.noise_bank[offset:offset + length]
