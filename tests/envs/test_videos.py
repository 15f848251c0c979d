"""Video sources: built-in banks, user folders (videos, DAVIS, Kinetics), cache, bad input."""

import os
from pathlib import Path

import av
import numpy as np
import pytest
from PIL import Image

from seex.envs import UnknownDistractorsError, VideoSourceError, make_env, videos
from seex.envs.videos import VideoSource, builtin_source, make_source


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A private cache folder (SEEX_CACHE_DIR) per test."""
    folder = tmp_path / "cache"
    monkeypatch.setenv("SEEX_CACHE_DIR", str(folder))
    return folder / "videos"


def write_jpegs(folder: Path, count: int, seed: int = 0) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    paths = []
    for index in range(count):
        image = np.zeros((96, 128, 3), np.uint8)
        image[:, :, index % 3] = 60 + 40 * index  # one dominant channel per frame
        image += rng.integers(0, 10, image.shape, dtype=np.uint8)
        paths.append(folder / f"{index:05d}.jpg")
        Image.fromarray(image).save(paths[-1], quality=95)
    return paths


def write_mp4(path: Path, count: int, colour=(200, 30, 30)) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with av.open(str(path), "w") as container:
        stream = container.add_stream("mpeg4", rate=10)
        stream.width, stream.height, stream.pix_fmt = 80, 64, "yuv420p"
        for index in range(count):
            image = np.full((64, 80, 3), colour, np.uint8)
            image[:, : 4 * index + 4] = 255
            for packet in stream.encode(av.VideoFrame.from_ndarray(image, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return path


@pytest.mark.parametrize("bank", ["driving", "random"])
def test_builtin_banks(bank):
    source = builtin_source(bank)
    frames = source.frames
    assert frames.dtype == np.uint8 and frames.shape[1:] == (64, 64, 3) and len(frames) > 1500
    spread = np.abs(frames[..., 0].astype(int) - frames[..., 1]) + np.abs(
        frames[..., 1].astype(int) - frames[..., 2])
    if bank == "driving":
        assert spread.max() == 0  # grayscale
    else:
        assert spread.mean() > 20  # colourful
    assert frames.std() > 30 and np.abs(np.diff(frames[:50].astype(int), axis=0)).mean() > 1


def test_banks_share_no_clip():
    names = {bank: {name for name, _, _ in videos.PACKAGED[bank]} for bank in videos.BUILTIN}
    assert not names["driving"] & names["random"]
    assert "carphone_distorted.mp4" not in names["random"]  # the carphone scene again


def test_distractor_frames_reach_the_observation():
    """With "driving" the sky is gray; with "random" it is in colour."""
    for bank, gray in [("driving", True), ("random", False)]:
        env = make_env("toy_reach", distractors=bank, seed=0)
        obs, info = env.reset(seed=0)
        background = ~(info["agent_mask"] | info["distractor_mask"])
        pixels = obs["image"][background].astype(int)
        assert (np.abs(pixels[:, 0] - pixels[:, 1]).max() == 0) == gray


def test_stream_is_a_function_of_seed_and_counter():
    frames = np.arange(7, dtype=np.uint8)[:, None, None, None] * np.ones((1, 64, 64, 3), np.uint8)
    source = VideoSource("ramp", frames)
    a, b = source.stream(3), source.stream(3)
    assert [a.frame(t)[0, 0, 0] for t in range(10)] == [b.frame(t)[0, 0, 0] for t in range(10)]
    assert a.frame(9)[0, 0, 0] == (a.start + 9) % 7
    starts = {source.stream(seed).start for seed in range(30)}
    assert len(starts) > 3


def test_davis_folder_is_used_and_cached(tmp_path, cache, monkeypatch):
    root = tmp_path / "DAVIS"
    write_jpegs(root / "JPEGImages" / "480p" / "bear", 4)
    write_jpegs(root / "JPEGImages" / "480p" / "car", 3, seed=1)
    source = make_source(str(root))
    assert len(source) == 7 and source.frames.dtype == np.uint8
    assert source.frames[0, ..., 0].mean() > source.frames[0, ..., 1].mean() + 30  # red frame
    assert len(list(cache.glob("*.npy"))) == 1

    def no_decoding(*args, **kwargs):
        raise AssertionError("the cache should have been used")

    monkeypatch.setattr(videos, "read_image_sequence", no_decoding)
    assert np.array_equal(make_source(str(root)).frames, source.frames)
    monkeypatch.undo()
    monkeypatch.setenv("SEEX_CACHE_DIR", str(cache.parent))
    write_jpegs(root / "JPEGImages" / "480p" / "dog", 2, seed=2)  # a changed folder is re-read
    assert len(make_source(str(root))) == 9
    assert len(list(cache.glob("*.npy"))) == 2


def test_changed_file_is_re_read(tmp_path, cache):
    paths = write_jpegs(tmp_path / "clip", 3)
    first = make_source(str(tmp_path / "clip")).frames.copy()
    Image.fromarray(np.full((40, 40, 3), 250, np.uint8)).save(paths[0])
    os.utime(paths[0], ns=(10**18, 10**18))
    second = make_source(str(tmp_path / "clip")).frames
    assert not np.array_equal(first[0], second[0]) and second[0].mean() > 240


def test_kinetics_mp4_tree_and_env(tmp_path, cache):
    video = write_mp4(tmp_path / "kinetics" / "train" / "driving_car" / "abc.mp4", 6)
    source = make_source(str(tmp_path / "kinetics" / "train"))
    assert len(source) == 6
    assert source.frames[0, 32, 60, 0] > 150 and source.frames[0, 32, 60, 2] < 90  # red
    gray = make_source("gray:" + str(video))
    assert np.all(gray.frames[..., 0] == gray.frames[..., 2])
    env = make_env("toy_reach", distractors=str(video.parent), seed=0)
    obs, info = env.reset(seed=0)
    background = ~(info["agent_mask"] | info["distractor_mask"])
    assert np.isin(obs["image"][background][:, 0], source.frames[..., 0]).all()


@pytest.mark.parametrize("layout, message", [
    ("missing", "does not exist"),
    ("empty", "is empty"),
    ("text", "is empty: no videos"),
    ("not_video_file", "neither a folder nor a video"),
    ("garbage_video", "cannot decode video|no decodable frames"),
    ("broken_jpeg", "cannot read frame"),
])
def test_bad_folders_raise(tmp_path, cache, layout, message):
    target = tmp_path / layout
    if layout == "empty":
        target.mkdir()
    elif layout == "text":
        target.mkdir()
        (target / "notes.txt").write_text("no videos here")
    elif layout == "not_video_file":
        target = tmp_path / "notes.txt"
        target.write_text("hello")
    elif layout == "garbage_video":
        target.mkdir()
        (target / "clip.mp4").write_bytes(b"\x00not really a video" * 50)
    elif layout == "broken_jpeg":
        target.mkdir()
        (target / "00000.jpg").write_bytes(b"not a jpeg")
    with pytest.raises(VideoSourceError, match=message):
        make_env("toy_reach", distractors=str(target))


def test_unreadable_folder_raises(tmp_path, cache, monkeypatch):
    (tmp_path / "locked").mkdir()
    monkeypatch.setattr(videos.os, "access", lambda path, mode: False)
    with pytest.raises(VideoSourceError, match="not readable"):
        make_source(str(tmp_path / "locked"))


def test_unlistable_subfolder_raises(tmp_path, cache, monkeypatch):
    (tmp_path / "videos").mkdir()

    def walk(root, onerror, followlinks):
        onerror(PermissionError(13, "Permission denied", str(root)))
        return iter(())

    monkeypatch.setattr(videos.os, "walk", walk)
    with pytest.raises(VideoSourceError, match="cannot read video folder.*Permission denied"):
        make_source(str(tmp_path / "videos"))


def test_unknown_name_is_not_taken_for_a_path():
    with pytest.raises(UnknownDistractorsError, match="valid: none, driving, random"):
        make_source("kinetics")


def test_total_frame_cap(tmp_path, cache, monkeypatch):
    monkeypatch.setattr(videos, "MAX_FRAMES", 5)
    write_jpegs(tmp_path / "a", 3)
    write_jpegs(tmp_path / "b", 3)
    write_jpegs(tmp_path / "c", 3)
    assert len(make_source(str(tmp_path))) == 5
