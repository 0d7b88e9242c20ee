"""Writing rendered episodes (htspg.figures.render): the GIF encoding, without a renderer."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image, ImageSequence

from htspg.errors import HtspgError
from htspg.figures.render import GIF_COLORS, gif_bytes, gif_name, write_video


def _frames(count: int = 12, size: int = 32) -> list[np.ndarray]:
    """A checkerboard floor under a sky, with a bar moving across: four colours that stay,
    one that moves, as in a Hopper episode."""
    rows, cols = np.indices((size, size))
    frames = []
    for t in range(count):
        frame = np.zeros((size, size, 3), dtype=np.uint8)
        frame[:] = (40, 60, 90)  # sky
        floor = rows >= size // 2
        frame[floor & ((rows + cols) % 4 < 2)] = (230, 230, 230)
        frame[floor & ((rows + cols) % 4 >= 2)] = (20, 20, 20)
        frame[:, t % size] = (200, 120, 40)  # the body
        frames.append(frame)
    return frames


def test_gif_keeps_every_frame_its_timing_and_its_colours(tmp_path: Path) -> None:
    """Every frame, at 1000/fps ms, looping, with one palette of at most GIF_COLORS colours;
    frames of few colours come back exactly."""
    frames = _frames()
    path = tmp_path / "episode.gif"
    path.write_bytes(gif_bytes(frames, fps=20))
    with Image.open(path) as gif:
        assert gif.info["duration"] == 50 and gif.info["loop"] == 0
        decoded = [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(gif)]
    assert len(decoded) == len(frames)
    for original, back in zip(frames, decoded, strict=True):
        assert np.array_equal(original, back)
    colours = {tuple(c) for f in decoded for c in f.reshape(-1, 3)}
    assert len(colours) <= GIF_COLORS


def test_many_coloured_frames_stay_close_to_the_original() -> None:
    """A smooth gradient with more colours than the palette is approximated, not garbled."""
    ramp = np.linspace(0, 255, 48).astype(np.uint8)
    frame = np.stack(np.broadcast_arrays(ramp[None, :], ramp[:, None], 128 + 0 * ramp[None, :]), -1)
    with Image.open(io.BytesIO(gif_bytes([frame, frame[::-1]]))) as gif:
        first = np.asarray(gif.convert("RGB")).astype(int)
    assert np.abs(first - frame.astype(int)).mean() < 12


def test_write_video_writes_the_gif_atomically(tmp_path: Path) -> None:
    """The GIF lands under its name in a new folder, with no temporary file left beside it."""
    path = write_video(_frames(3), tmp_path / "gifs" / gif_name("LOGO (Cauchy), best (seed 0)"))
    assert path.name == "logo-cauchy-best-seed-0.gif" and path.read_bytes()[:6] == b"GIF89a"
    assert [p.name for p in path.parent.iterdir()] == [path.name]


def _fake_mimwrite(monkeypatch: pytest.MonkeyPatch, fail: bool) -> list[Path]:
    """imageio's writer replaced by one that writes a few bytes to the file it is given (and,
    with ``fail``, then breaks off as a crashed encoder would); returns the paths given."""
    import imageio.v2 as imageio

    given: list[Path] = []

    def mimwrite(uri: Any, frames: Any, **kwargs: Any) -> None:
        given.append(Path(uri))
        Path(uri).write_bytes(b"half a video" if fail else b"a whole video")
        if fail:
            raise RuntimeError("ffmpeg ended early")

    monkeypatch.setattr(imageio, "mimwrite", mimwrite)
    return given


def test_write_video_writes_the_mp4_beside_it_then_renames_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "episode.mp4"
    path.write_bytes(b"the old video")
    given = _fake_mimwrite(monkeypatch, fail=False)
    assert write_video(_frames(2), path) == path
    assert given[0].parent == tmp_path and given[0].suffix == ".mp4" and given[0] != path
    assert path.read_bytes() == b"a whole video"
    assert [p.name for p in tmp_path.iterdir()] == ["episode.mp4"]


def test_an_mp4_writer_that_breaks_off_leaves_the_old_video(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "episode.mp4"
    path.write_bytes(b"the old video")
    _fake_mimwrite(monkeypatch, fail=True)
    with pytest.raises(HtspgError, match="ffmpeg ended early"):
        write_video(_frames(2), path)
    assert path.read_bytes() == b"the old video"
    assert [p.name for p in tmp_path.iterdir()] == ["episode.mp4"]
