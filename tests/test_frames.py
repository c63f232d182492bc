"""Frame reading and selection of a monocular video (issue #4), on a rendered synthetic orbit video.

The video (36 frames, 320x240, 4 motion-blurred) is rendered once per session into pytest's base
temp folder (or ``$HAIRLIB_VIDEO_CACHE``) and shared with tests/test_colmap.py.
"""

from __future__ import annotations

import os

import cv2
import numpy as np
import pytest

from hairlib.io.images import read_image, write_image
from hairlib.preprocess.frames import (
    FRAMES_CSV,
    blur_flags,
    check_video_input,
    pick_nearest,
    read_frames_csv,
    read_video_frames,
    select_frames,
    video_info,
)
from hairlib.synth.video import cached_orbit_video


@pytest.fixture(scope="module")
def video(tmp_path_factory):
    root = os.environ.get("HAIRLIB_VIDEO_CACHE") or tmp_path_factory.getbasetemp()
    return cached_orbit_video(root)


def _gaps(az: np.ndarray) -> np.ndarray:
    return np.diff(np.sort(az))


def test_blurred_frames_skipped_folder_input(video, tmp_path):
    sel = select_frames(video.frames_dir, tmp_path / "sel", num_frames=20)
    assert len(sel.paths) == 20 and all(p.is_file() for p in sel.paths)
    assert [p.name for p in sel.paths] == [f"{i:03d}.png" for i in range(20)]
    assert not set(sel.indices) & set(video.blurred)
    rows = read_frames_csv(tmp_path / "sel" / FRAMES_CSV)
    assert len(rows) == video.config.num_frames
    for r in rows:
        i = int(r["frame"])
        if i in video.blurred:
            assert r["kept"] == "0" and "blurred" in r["reason"]
        else:  # no sharp frame is mistaken for a blurred one
            assert "blurred" not in r["reason"]
    # evenly in time: the selected frames' indices step by 1 or 2 (35 frames span, 20 picks)
    assert set(np.diff(sel.indices)) <= {1, 2, 3}
    # the written frame is the source frame
    i0 = sel.indices[0]
    assert np.array_equal(read_image(sel.paths[0]), read_image(video.frames_dir / f"{i0:05d}.png"))


def test_mp4_input_and_rotation(video, tmp_path):
    if video.video_path is None:
        pytest.skip("this OpenCV build cannot write mp4v")
    info = video_info(video.video_path)
    assert info["kind"] == "video" and info["num_frames"] == video.config.num_frames
    assert info["orientation_auto"]  # OpenCV applies rotation tags (documented in frames.py)
    assert abs(info["fps"] - video.config.fps) < 1e-6
    sel = select_frames(video.video_path, tmp_path / "sel", num_frames=16, max_height=120)
    assert not set(sel.indices) & set(video.blurred)
    blurred = {r.index for r in sel.records if "blurred" in r.reason}
    assert blurred == set(video.blurred)  # mp4v compression does not hide the motion blur
    assert read_image(sel.paths[0]).shape == (120, 160, 3)
    assert abs(sel.times_s[1] - sel.indices[1] / video.config.fps) < 1e-3
    plain = read_video_frames(video.video_path, indices=[3])[0].image
    turned = read_video_frames(video.video_path, indices=[3], rotate=90)[0].image
    assert turned.shape == (320, 240, 3)
    assert np.array_equal(turned, cv2.rotate(plain, cv2.ROTATE_90_CLOCKWISE))


def test_angle_spread_is_more_even_than_time(video, tmp_path):
    k = 12
    by_time = select_frames(video.frames_dir, tmp_path / "t", num_frames=k)
    by_angle = select_frames(video.frames_dir, tmp_path / "a", num_frames=k, spread="angle", probe_frames=18)
    assert by_angle.spread == "angle"
    assert not set(by_angle.indices) & set(video.blurred)
    az = video.azimuth_deg
    g_time, g_angle = _gaps(az[by_time.indices]), _gaps(az[by_angle.indices])
    # the orbit speeds up and slows down by 40%: equal times give unequal angles; equal angles
    # are limited by the frame spacing (5-10 deg here, for a 21.8 deg target gap)
    ideal = (az.max() - az.min()) / (k - 1)
    assert g_angle.std() < 0.7 * g_time.std(), (g_angle, g_time)
    assert np.abs(g_angle - ideal).max() < 0.6 * np.abs(g_time - ideal).max(), (g_angle, g_time)
    rows = read_frames_csv(by_angle.csv_path)
    assert all(r["azimuth_deg"] != "" for r in rows if "blurred" not in r["reason"])


def test_bad_inputs(tmp_path):
    with pytest.raises(ValueError, match="not found"):
        select_frames(tmp_path / "missing.mp4", tmp_path / "o")
    empty = tmp_path / "empty.mp4"
    empty.write_bytes(b"")
    with pytest.raises(ValueError, match="empty.mp4: empty video"):
        select_frames(empty, tmp_path / "o")
    junk = tmp_path / "junk.mov"
    junk.write_bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    with pytest.raises(ValueError, match="junk.mov: (unreadable|the video holds no)"):
        select_frames(junk, tmp_path / "o")
    (tmp_path / "nothing").mkdir()
    with pytest.raises(ValueError, match="no PNG/JPEG frames"):
        select_frames(tmp_path / "nothing", tmp_path / "o")
    few = tmp_path / "few"
    rng = np.random.default_rng(1)
    for i in range(5):
        write_image(few / f"f{i}.png", rng.integers(0, 256, (60, 80, 3), dtype=np.uint8))
    with pytest.raises(ValueError, match=r"only 5 usable frames of 5.*at least 8"):
        select_frames(few, tmp_path / "o", num_frames=8)
    with pytest.raises(ValueError, match="num_frames"):
        select_frames(few, tmp_path / "o", num_frames=3)
    assert not (tmp_path / "o").exists()  # nothing written on error


def test_blank_frames_dropped_and_natural_order(tmp_path):
    d = tmp_path / "frames"
    rng = np.random.default_rng(2)
    for i in range(12):  # frame2 before frame10; frames 3 and 7 are plain grey
        img = np.full((48, 64, 3), 128, np.uint8) if i in (3, 7) else rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
        write_image(d / f"frame{i}.png", img)
    sel = select_frames(d, tmp_path / "o", num_frames=10)
    assert sel.indices == [0, 1, 2, 4, 5, 6, 8, 9, 10, 11]
    assert "blank" in sel.records[3].reason and "blank" in sel.records[7].reason
    # unrelated noise frames cannot be registered: the angle spread falls back to time, logged
    fallback = select_frames(d, tmp_path / "o2", num_frames=10, spread="angle")
    assert fallback.spread.startswith("time (angle probe failed") and fallback.indices == sel.indices


def test_blur_flags_and_pick_nearest():
    s = np.array([10, 11, 9, 2, 10, 12, 11, 3, 10, 9.0])
    _, ratio, blurred = blur_flags(s, min_sharpness=0.5, blur_quantile=0.0)
    assert np.flatnonzero(blurred).tolist() == [3, 7]
    assert ratio[3] == pytest.approx(0.2)
    _, _, q = blur_flags(s, min_sharpness=0.0, blur_quantile=0.25)
    assert np.flatnonzero(q).tolist() == [3, 7]
    assert pick_nearest(np.array([0.0, 1.0, 2.0, 3.0]), np.array([0.1, 0.2])) == [0, 1]
    assert pick_nearest(np.array([5.0, 180.0, 355.0]), np.array([0.0, 175.0]), period=360.0) == [0, 1]


def test_check_video_input_names_the_file(video, tmp_path):
    info = check_video_input(video.video_path)
    assert info["kind"] == "video" and info["first_frame_hw"] == (video.config.height, video.config.width)
    assert check_video_input(video.frames_dir)["kind"] == "folder"
    empty, junk, text = tmp_path / "empty.mp4", tmp_path / "junk.mov", tmp_path / "notes.txt"
    empty.write_bytes(b"")
    junk.write_bytes(b"\x00garbage" * 50)
    text.write_text("hello")
    (tmp_path / "no_frames").mkdir()
    for path, msg in ((tmp_path / "gone.mp4", "no such video"), (empty, "empty video file"),
                      (junk, "unreadable video"), (text, "is not a video"), (tmp_path / "no_frames", "no PNG/JPEG")):
        with pytest.raises(ValueError, match=msg) as e:
            check_video_input(path)
        assert str(path) in str(e.value)


def test_pick_in_order_slides_instead_of_jumping():
    from hairlib.preprocess.frames import pick_in_order

    v = np.array([0.0, 1.0, 1.1, 1.2, 5.0, 6.0])
    t = np.array([1.0, 1.05, 3.0])
    # greedy takes 1.0 and 1.1 for the first two, leaving 3.0 the nearest of 1.2/5.0; in order too here
    assert pick_in_order(v, t) == sorted(pick_in_order(v, t))
    got = pick_in_order(v, t)
    assert len(set(got)) == 3
    # brute force over all increasing triples gives the same least squared error
    import itertools
    best = min(itertools.combinations(range(len(v)), 3), key=lambda c: float(((v[list(c)] - t) ** 2).sum()))
    assert np.isclose(((v[got] - t) ** 2).sum(), ((v[list(best)] - t) ** 2).sum())
    rng = np.random.default_rng(0)
    for _ in range(20):
        vv = np.sort(rng.uniform(0, 100, 12))
        tt = np.sort(rng.uniform(0, 100, 4))
        g = pick_in_order(vv, tt)
        assert all(a < b for a, b in zip(g, g[1:]))
        b = min(itertools.combinations(range(12), 4), key=lambda c: float(((vv[list(c)] - tt) ** 2).sum()))
        assert np.isclose(((vv[g] - tt) ** 2).sum(), ((vv[list(b)] - tt) ** 2).sum())
    with pytest.raises(ValueError, match="3 targets for 2"):
        pick_in_order(np.array([0.0, 1.0]), np.array([0.0, 1.0, 2.0]))
