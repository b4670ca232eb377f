"""The drive videos are H.264 MP4s (yuv420p, even sizes) that browsers play: read back with PyAV, every
frame is there, and a failed write leaves the earlier file and no temporary one."""

from __future__ import annotations

from pathlib import Path

import av
import numpy as np
import pytest

from pipeline.driving.video import Mp4Writer


def frames(n: int, height: int = 61, width: int = 83) -> list[np.ndarray]:
    """A bright square moving across a dark frame: odd sizes, content that changes every frame."""
    out = []
    for i in range(n):
        rgb = np.full((height, width, 3), 20, np.uint8)
        rgb[10:30, 2 * i: 2 * i + 20] = (250, 200, 40)
        out.append(rgb)
    return out


def read_back(path: Path) -> tuple[str, str, int, int, list[np.ndarray]]:
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        codec, pix_fmt = stream.codec_context.name, stream.codec_context.pix_fmt
        width, height = stream.codec_context.width, stream.codec_context.height
        decoded = [frame.to_ndarray(format="rgb24") for frame in container.decode(stream)]
    assert pix_fmt is not None
    return codec, pix_fmt, width, height, decoded


def write(path: Path, written: list[np.ndarray], fps: float = 10.0) -> int:
    with Mp4Writer(path, fps) as writer:
        for rgb in written:
            writer.write(rgb)
    return writer.frames


def test_video_is_h264_yuv420p_with_every_frame_and_even_sizes(tmp_path: Path) -> None:
    path = tmp_path / "drive.mp4"
    written = frames(12)
    assert write(path, written) == 12
    codec, pix_fmt, width, height, decoded = read_back(path)
    assert (codec, pix_fmt) == ("h264", "yuv420p")
    assert (width, height) == (82, 60)  # the odd last column and row dropped, not the frame
    assert len(decoded) == 12
    # lossy, but the picture is the one written: the square is where it was, frame by frame
    for i in (0, 5, 11):
        error = np.abs(decoded[i].astype(int) - written[i][:60, :82].astype(int)).mean()
        assert error < 6, i
    assert [p.name for p in tmp_path.iterdir()] == ["drive.mp4"]  # no temporary file left
    # the same frames give the same bytes (the encoder's threads do not change the stream)
    write(tmp_path / "again.mp4", written)
    assert (tmp_path / "again.mp4").read_bytes() == path.read_bytes()


def test_a_failed_write_keeps_the_earlier_video_and_no_temporary_file(tmp_path: Path) -> None:
    path = tmp_path / "drive.mp4"
    path.write_bytes(b"an earlier run's")
    with pytest.raises(ValueError, match=r"drive\.mp4: frame 2 is 40x30, the video 82x60"), \
            Mp4Writer(path, fps=10.0) as writer:
        for rgb in [*frames(2), np.zeros((30, 40, 3), np.uint8)]:
            writer.write(rgb)
    assert path.read_bytes() == b"an earlier run's"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["drive.mp4"]


def test_no_frames_write_no_file_and_bad_frames_are_named(tmp_path: Path) -> None:
    with Mp4Writer(tmp_path / "drive.mp4", fps=10.0):
        pass
    assert not list(tmp_path.iterdir())
    with pytest.raises(ValueError, match=r"drive\.mp4: frames must be uint8 RGB"), \
            Mp4Writer(tmp_path / "drive.mp4", fps=10.0) as writer:
        writer.write(np.zeros((20, 20, 3), np.float32))
    assert not list(tmp_path.iterdir())
