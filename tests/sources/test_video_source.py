"""Videos written with PyAV and read back through every selection path."""

import numpy as np
import pytest

from gapflyt.errors import InvalidInputError
from gapflyt.sources import FrameSelection, open_source, probe_video
from gapflyt.sources.video import default_video_codec, write_video

FPS = 10.0


@pytest.fixture(scope="module")
def videos(tmp_path_factory, textures):
    folder = tmp_path_factory.mktemp("videos")
    return {
        "mp4": write_video(folder / "clip.mp4", textures, FPS),               # H.264 where available
        "mkv": write_video(folder / "clip.mkv", textures, FPS),
        # AVI has no B-frame delay: MPEG-4 part 2 keeps its frame times exact there.
        "avi": write_video(folder / "clip.avi", textures, FPS, codec="mpeg4", bit_rate=2_000_000),
    }


def test_encoder_exists():
    assert default_video_codec() in ("libx264", "h264", "mpeg4")


@pytest.mark.parametrize("kind", ["mp4", "mkv", "avi"])
def test_every_frame_with_its_time(videos, textures, kind):
    source = open_source(videos[kind])
    assert source.source_kind == "video"
    frames = list(source)
    assert [f.index for f in frames] == list(range(len(textures)))
    np.testing.assert_allclose([f.time_s for f in frames], np.arange(len(textures)) / FPS, atol=1e-6)
    for frame, original in zip(frames, textures):
        assert frame.image.shape == original.shape and frame.image.dtype == np.uint8
        assert np.abs(frame.image.astype(int) - original).mean() < 8.0  # lossy but the same picture


@pytest.mark.parametrize("selection, indices", [
    (FrameSelection(start=2), [2, 3, 4, 5, 6, 7, 8, 9]),
    (FrameSelection(start=2, frames=3), [2, 3, 4]),
    (FrameSelection(start=1, step=4), [1, 5, 9]),
    (FrameSelection(start_time_s=0.55, frames=2), [6, 7]),
    (FrameSelection(start_time_s=0.3, step=3), [3, 6, 9]),
])
def test_selection_by_index_and_time(videos, selection, indices):
    frames = list(open_source(videos["mp4"], selection=selection))
    assert [f.index for f in frames] == indices
    np.testing.assert_allclose([f.time_s for f in frames], np.array(indices) / FPS, atol=1e-6)


def test_probe(videos):
    info = probe_video(videos["mp4"])
    assert (info.width, info.height, info.frames) == (64, 48, 10)
    assert info.frame_rate_hz == pytest.approx(FPS)


def test_decoding_stops_after_the_last_selected_frame(videos, monkeypatch):
    from gapflyt.sources import video

    decoded = []
    original = video._decoded

    def counting(container, path):
        for candidate in original(container, path):
            decoded.append(candidate[0])
            yield candidate

    monkeypatch.setattr(video, "_decoded", counting)
    frames = list(open_source(videos["mp4"], selection=FrameSelection(start=1, frames=2, step=2)))
    assert [f.index for f in frames] == [1, 3]
    assert decoded == [0, 1, 2, 3]


def test_start_past_the_end(videos):
    with pytest.raises(InvalidInputError, match="past the end of the video clip.mp4"):
        open_source(videos["mp4"], selection=FrameSelection(start=10))
    with pytest.raises(InvalidInputError, match="past the end"):
        open_source(videos["mp4"], selection=FrameSelection(start_time_s=60.0))
    # MKV gives no frame count up front: the error comes when reading, before any frame.
    with pytest.raises(InvalidInputError, match="which has 10 frames, the last at 0.900 s"):
        list(open_source(videos["mkv"], selection=FrameSelection(start=12)))


@pytest.mark.parametrize("content", [b"", b"this is not a video at all" * 40])
def test_corrupt_video(tmp_path, content):
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(content)
    with pytest.raises(InvalidInputError, match="bad.mp4"):
        open_source(bad)


def test_damaged_video(tmp_path, videos):
    """A video cut short names the file; garbled bytes mid-stream are concealed by the decoder or named, never a crash."""
    data = videos["mp4"].read_bytes()
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(data[: len(data) * 3 // 5])
    with pytest.raises(InvalidInputError, match="cut.mp4"):
        list(open_source(cut))
    garbled = bytearray(data)
    middle = len(garbled) // 3
    garbled[middle:middle + 200] = bytes(b ^ 0xFF for b in garbled[middle:middle + 200])
    bad = tmp_path / "garbled.mp4"
    bad.write_bytes(bytes(garbled))
    try:
        frames = list(open_source(bad))
    except InvalidInputError as exc:
        assert "garbled.mp4" in str(exc)
    else:
        assert all(f.image.shape == (48, 64, 3) for f in frames)


def test_missing_video(tmp_path):
    with pytest.raises(InvalidInputError, match="not found"):
        open_source(tmp_path / "none.mp4")


def test_writer_refuses_bad_frames(tmp_path):
    with pytest.raises(InvalidInputError, match="RGB uint8"):
        write_video(tmp_path / "x.mp4", [np.zeros((48, 64), np.uint8)])
    with pytest.raises(InvalidInputError, match="frame_rate_hz"):
        write_video(tmp_path / "y.mp4", [np.zeros((48, 64, 3), np.uint8)], frame_rate_hz=0)
