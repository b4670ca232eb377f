"""Training-time augmentation: the flip mirrors labels with the image, every photometric and geometric part
keeps shapes, dtype and pixel range, changes the frames as documented, and repeats for a seed."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest
import torch

from pipeline.learning.augment import (
    Augmentation,
    Augmenter,
    binomial_blur,
    flip_horizontal,
    hue_rotation,
    translate_and_zoom,
)
from pipeline.runtime import config

NO_AUGMENTATION = Augmentation(flip=False, hue_deg=0.0, color_gain=0.0, channel_mix=0.0, contrast=0.0,
                               brightness=0.0, blur=0.0, noise_std=0.0, shift_x_px=0.0, shift_y_px=0.0,
                               scale=0.0)
# each part alone, at a strength that must show
PARTS: dict[str, dict[str, Any]] = {
    "flip": {"flip": True}, "hue_deg": {"hue_deg": 90.0}, "color_gain": {"color_gain": 0.3},
    "channel_mix": {"channel_mix": 0.2},
    "contrast": {"contrast": 0.5}, "brightness": {"brightness": 30.0}, "blur": {"blur": 1.0},
    "noise_std": {"noise_std": 10.0}, "shift_x_px": {"shift_x_px": 3.0}, "shift_y_px": {"shift_y_px": 3.0},
    "scale": {"scale": 0.2}}


def augmenter(seed: int = 0, shape: tuple[int, int, int] = (8, 16, 3), batch: int = 64,
              **parts: Any) -> Augmenter:
    return Augmenter(dataclasses.replace(NO_AUGMENTATION, **parts), shape, batch,
                     torch.Generator().manual_seed(seed))


def obstacle_on_the_left(n: int, ranges: int = 4) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    images = torch.zeros(n, 8, 16, 3, dtype=torch.uint8)  # uint8 (N, H, W, 3), as the dataset stores them
    images[:, :, :4] = 200
    labels = torch.zeros(n, 3, ranges, dtype=torch.uint8)
    labels[:, :, 0] = 1
    mask = torch.ones(n, 3, ranges, dtype=torch.bool)
    mask[:, 0, 0] = False  # an unknown cell must travel with its label
    return images, labels, mask


def textured(n: int, height: int = 8, width: int = 16) -> torch.Tensor:
    generator = torch.Generator().manual_seed(1)
    return torch.randint(20, 236, (n, height, width, 3), dtype=torch.uint8, generator=generator)


def test_conf_defaults_are_the_augmentation_fields() -> None:
    # every key of train.augment is a field and every field a key: a new part is documented in conf
    keys = set(config.compose().train.augment)
    assert keys == {field.name for field in dataclasses.fields(Augmentation)} == set(PARTS)


def test_flip_moves_left_obstacle_and_column_zero_to_the_right() -> None:
    images, labels, mask = obstacle_on_the_left(1)
    out_images, out_labels, out_mask = flip_horizontal(images, labels, mask, torch.tensor([True]))
    assert out_images[:, :, -4:].min() == 200 and out_images[:, :, :-4].max() == 0
    assert out_labels[0, :, -1].all() and not out_labels[0, :, :-1].any()
    assert not out_mask[0, 0, -1] and out_mask[0, 0, 0]


def test_random_flip_keeps_every_frame_consistent_with_its_labels() -> None:
    images, labels, mask = obstacle_on_the_left(64)
    out_images, out_labels, out_mask = augmenter(flip=True)(images, labels, mask)
    assert out_images.shape == (64, 3, 8, 16)  # float (N, 3, H, W) for the network
    obstacle_right = out_images[:, :, :, -4:].mean(dim=(1, 2, 3)) > 100
    assert 0 < obstacle_right.sum() < 64  # both cases occur
    assert torch.equal(out_labels[:, 1, -1].bool(), obstacle_right)
    assert torch.equal(out_labels[:, 1, 0].bool(), ~obstacle_right)
    assert torch.equal(~out_mask[:, 0, -1], obstacle_right)


def test_everything_off_is_the_plain_conversion() -> None:
    images, labels, mask = obstacle_on_the_left(4)
    out, out_labels, out_mask = augmenter()(images, labels, mask)
    assert torch.equal(out, images.permute(0, 3, 1, 2).float())
    assert out_labels is labels and out_mask is mask


@pytest.mark.parametrize("part", sorted(PARTS))
def test_each_part_keeps_shape_dtype_range_and_labels_and_repeats_for_a_seed(part: str) -> None:
    images, labels, mask = textured(64), *obstacle_on_the_left(64)[1:]
    out, out_labels, out_mask = augmenter(**PARTS[part])(images, labels, mask)
    assert out.shape == (64, 3, 8, 16) and out.dtype == torch.float32
    assert out.is_contiguous(memory_format=torch.channels_last)  # the layout the network runs in
    assert out.min() >= 0 and out.max() <= 255
    assert not torch.equal(out, images.permute(0, 3, 1, 2).float())  # the part did something
    if part != "flip":  # only the flip touches the labels; the geometric parts keep them (augment.py: why)
        assert torch.equal(out_labels, labels) and torch.equal(out_mask, mask)
    again, _, _ = augmenter(**PARTS[part])(images, labels, mask)
    other, _, _ = augmenter(seed=1, **PARTS[part])(images, labels, mask)
    assert torch.equal(out, again)
    assert not torch.equal(out, other)


def test_default_chain_stays_in_range_and_repeats_for_a_seed() -> None:
    defaults = config.build_settings(Augmentation, config.compose().train.augment, "train.augment")
    images, labels, mask = textured(32, 16, 20), *obstacle_on_the_left(32)[1:]
    first = Augmenter(defaults, (16, 20, 3), 32, torch.Generator().manual_seed(3))(images, labels, mask)[0]
    second = Augmenter(defaults, (16, 20, 3), 32, torch.Generator().manual_seed(3))(images, labels, mask)[0]
    assert torch.equal(first, second) and first.min() >= 0 and first.max() <= 255


def test_contrast_pivots_on_the_frame_mean_and_brightness_offsets_it() -> None:
    grey = torch.full((16, 8, 16, 3), 90, dtype=torch.uint8)
    _, labels, mask = obstacle_on_the_left(16)
    out = augmenter(contrast=0.5)(grey, labels, mask)[0]
    torch.testing.assert_close(out, torch.full_like(out, 90.0))  # a flat frame has no contrast to scale
    shifted = augmenter(brightness=20.0)(grey, labels, mask)[0]
    offsets = shifted.mean(dim=(1, 2, 3)) - 90.0
    assert offsets.abs().max() <= 20.0 and offsets.std() > 1.0  # per frame, within +- brightness
    assert torch.allclose(shifted.std(dim=(1, 2, 3)), torch.zeros(16), atol=1e-4)  # one offset per frame


def test_channel_mix_lends_other_channels_a_bounded_share() -> None:
    red = torch.zeros(32, 8, 16, 3, dtype=torch.uint8)
    red[..., 0] = 200
    _, labels, mask = obstacle_on_the_left(32)
    out = augmenter(channel_mix=0.1)(red, labels, mask)[0]
    green_blue = out[:, 1:]
    assert green_blue.max() > 0 and green_blue.max() <= 0.1 * 200 + 1e-3
    torch.testing.assert_close(out[:, 0], torch.full_like(out[:, 0], 200.0))  # its own gain unchanged


def test_hue_rotation_keeps_greys_and_turns_primaries_into_each_other() -> None:
    third = hue_rotation(torch.deg2rad(torch.tensor([120.0, -120.0])))
    red = torch.tensor([1.0, 0.0, 0.0])
    torch.testing.assert_close(third[0] @ red, torch.tensor([0.0, 1.0, 0.0]), atol=1e-6, rtol=0)
    torch.testing.assert_close(third[1] @ red, torch.tensor([0.0, 0.0, 1.0]), atol=1e-6, rtol=0)
    turns = hue_rotation(torch.linspace(-3.0, 3.0, 7))
    grey = torch.full((3,), 0.4)
    torch.testing.assert_close(turns @ grey, grey.expand(7, 3))
    colour = torch.tensor([0.9, 0.3, 0.1])
    torch.testing.assert_close((turns @ colour).sum(1), torch.full((7,), 1.3))  # the channel sum stays
    torch.testing.assert_close(turns @ turns.transpose(1, 2), torch.eye(3).expand(7, 3, 3))  # a rotation


def test_hue_augmentation_keeps_grey_frames_and_recolours_coloured_ones() -> None:
    _, labels, mask = obstacle_on_the_left(32)
    grey = torch.full((32, 8, 16, 3), 120, dtype=torch.uint8)
    unchanged = augmenter(hue_deg=180.0)(grey, labels, mask)[0]
    torch.testing.assert_close(unchanged, torch.full((32, 3, 8, 16), 120.0))
    red = torch.zeros(32, 8, 16, 3, dtype=torch.uint8)
    red[..., 0] = 200
    out = augmenter(hue_deg=180.0)(red, labels, mask)[0]
    dominant = out.mean(dim=(2, 3)).argmax(1)
    assert set(dominant.tolist()) == {0, 1, 2}  # turned into greens and blues as well


def test_translation_moves_the_content_by_the_given_pixels() -> None:
    frame = torch.zeros(2, 3, 8, 16)
    frame[:, :, :, 6] = 100.0  # a vertical line at column 6
    shift = torch.tensor([[2.0, 0.0], [-3.0, 0.0]])
    out = translate_and_zoom(frame, shift, torch.ones(2))
    expected = torch.zeros(2, 3, 8, 16)
    expected[0, :, :, 8] = expected[1, :, :, 3] = 100.0  # 2 right, 3 left: whole pixels, no interpolation
    torch.testing.assert_close(out, expected)
    row = torch.zeros(1, 3, 8, 16)
    row[:, :, 2] = 50.0
    down = translate_and_zoom(row, torch.tensor([[0.0, 1.5]]), torch.ones(1))
    torch.testing.assert_close(down[0, :, 3:5], torch.full((3, 2, 16), 25.0))  # half-way between 3 and 4


def test_zoom_magnifies_about_the_centre() -> None:
    frame = torch.zeros(1, 3, 16, 16)
    frame[:, :, 6:10, 6:10] = 100.0  # a 4 x 4 square around the centre
    out = translate_and_zoom(frame, torch.zeros(1, 2), torch.tensor([2.0]))
    assert out[0, 0].gt(50.0).sum() == 64  # 8 x 8 after a 2x zoom
    assert out[0, 0, 4:12, 4:12].gt(50.0).all()  # still centred


def test_blur_keeps_flat_frames_and_spreads_a_point_binomially() -> None:
    flat = torch.full((1, 3, 6, 7), 80.0).contiguous(memory_format=torch.channels_last)
    torch.testing.assert_close(binomial_blur(flat), flat)  # edges and corners not darkened
    point = torch.zeros(1, 3, 5, 5)
    point[:, :, 2, 2] = 16.0
    expected = torch.tensor([[1.0, 2.0, 1.0], [2.0, 4.0, 2.0], [1.0, 2.0, 1.0]])
    torch.testing.assert_close(binomial_blur(point)[0, 0, 1:4, 1:4], expected)


def test_mirror_in_the_resampling_is_flipping_first() -> None:
    frames = textured(4).permute(0, 3, 1, 2).float()
    shift = torch.tensor([[1.5, -0.5], [0.0, 0.0], [-2.0, 1.0], [0.3, 0.2]])
    zoom = torch.tensor([1.0, 1.0, 1.1, 0.95])
    mirror = torch.tensor([True, True, False, True])
    flipped_first = torch.where(mirror.view(-1, 1, 1, 1), frames.flip(3), frames)
    torch.testing.assert_close(translate_and_zoom(frames, shift, zoom, mirror),
                               translate_and_zoom(flipped_first, shift, zoom))


def test_flip_with_the_geometric_parts_keeps_every_frame_consistent_with_its_labels() -> None:
    # with a shift on, the flip happens inside the resampling: labels must follow it all the same
    images, labels, mask = obstacle_on_the_left(64)
    out_images, out_labels, out_mask = augmenter(flip=True, shift_x_px=1.0, scale=0.05)(images, labels, mask)
    obstacle_right = out_images[:, :, :, -4:].mean(dim=(1, 2, 3)) > 100
    assert 0 < obstacle_right.sum() < 64
    assert torch.equal(out_labels[:, 1, -1].bool(), obstacle_right)
    assert torch.equal(~out_mask[:, 0, -1], obstacle_right)
