
import pytest

from conftest import CLIP_03601, DATA, needs_data
from topview.io.images import ImageError, read_image
from topview.io.video import ClipError, ClipReader, camera_id_from_name, start_time_from_name

FAILING = sorted((DATA / "stills" / "failing_images").glob("*")) if DATA.is_dir() else []


@needs_data
@pytest.mark.parametrize("path", FAILING, ids=lambda p: p.name[:40])
def test_every_failing_still_is_rejected_with_its_name(path):
    with pytest.raises(ImageError) as err:
        read_image(path)
    assert path.name in str(err.value) and err.value.reason


@needs_data
@pytest.mark.parametrize("path", FAILING, ids=lambda p: p.name[:40])
def test_failing_stills_are_not_clips_either(path):
    with pytest.raises(ClipError) as err:
        with ClipReader(path) as reader:
            list(reader.frames())
    assert path.name in str(err.value)


@needs_data
def test_good_stills_read():
    for path in sorted((DATA / "stills" / "time_series").glob("*.jpg"))[:5]:
        assert read_image(path).ndim == 3


@needs_data
def test_real_clip_metadata_and_streaming():
    with ClipReader(CLIP_03601) as reader:
        info = reader.info
        assert (info.width, info.height) == (352, 288)
        assert info.fps == pytest.approx(25.0, abs=0.01)
        assert info.frame_count == 242
        assert info.camera_id == "00001.03601"
        assert info.start_time_utc.isoformat() == "2019-06-28T13:02:35.503167+00:00"
        frames = list(reader.frames(max_frames=10))
    assert [f.index for f in frames] == list(range(10))
    assert frames[3].t_s == pytest.approx(3 / 25)
    assert frames[0].image_bgr.shape == (288, 352, 3)


@needs_data
def test_truncated_clip_is_rejected(tmp_path):
    data = CLIP_03601.read_bytes()
    cut = tmp_path / "cut_00001.03601.mp4"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(ClipError, match="cut_00001.03601.mp4"):
        ClipReader(cut)


@needs_data
def test_corrupt_payload_reports_frames_decoded(tmp_path):
    data = bytearray(CLIP_03601.read_bytes())
    data[60_000:199_000] = bytes(139_000)
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(bytes(data))
    got = []
    with pytest.raises(ClipError, match=r"decoded \d+ of 242"):
        with ClipReader(bad) as reader:
            for frame in reader.frames():
                got.append(frame.index)
    assert 0 < len(got) < 242  # the frames before the damage were still handed over


def test_empty_and_non_video_files(tmp_path, capfd):
    empty = tmp_path / "empty.mp4"
    empty.write_bytes(b"")
    text = tmp_path / "text.mp4"
    text.write_text("not a video at all")
    with pytest.raises(ClipError, match="empty"):
        ClipReader(empty)
    with pytest.raises(ClipError, match="text.mp4: not a readable video"):
        ClipReader(text)
    with pytest.raises(ClipError, match="does not exist"):
        ClipReader(tmp_path / "missing.mp4")
    assert "WARN" not in capfd.readouterr().err  # only the ClipError speaks, not OpenCV beside it


@pytest.mark.parametrize("name, cam", [
    ("2019-06-28_13-02-35.503167_00001.03601.mp4", "00001.03601"),
    ("00001.07450-clip7.mp4", "00001.07450"),
    ("JamCams_00002.00865", "00002.00865"),
    ("clip.mp4", None),
])
def test_camera_id_from_name(name, cam):
    assert camera_id_from_name(name) == cam


def test_start_time_absent():
    assert start_time_from_name("00001.07450-clip7.mp4") is None
