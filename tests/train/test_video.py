"""Evaluation videos: H.264 in yuv420p (browsers, VS Code and notebooks play it), large enough to judge."""

import imageio_ffmpeg
import numpy as np
import pytest

from otil.train.video import write_video


@pytest.mark.parametrize("frame, size", [(np.zeros((84, 84), np.uint8), (336, 336)),  # Atari's grey frame
                                         (np.zeros((256, 256, 3), np.uint8), (256, 256)),
                                         (np.zeros((101, 75, 3), np.uint8), (224, 302))])  # x3, odd sides cropped even
def test_frames_become_h264_at_a_size_a_person_can_judge(tmp_path, frame, size):
    path = str(tmp_path / "v.mp4")
    write_video(path, [frame + i for i in range(6)], fps=10)
    reader = imageio_ffmpeg.read_frames(path)
    meta = next(reader)
    assert meta["codec"].startswith("h264") and "yuv420p" in meta["pix_fmt"] and meta["size"] == size
    assert sum(1 for _ in reader) == 6
    assert not (tmp_path / "v.mp4.tmp.mp4").exists()


def test_bad_frames_say_what_is_wrong(tmp_path):
    with pytest.raises(ValueError, match="no frames"):
        write_video(str(tmp_path / "v.mp4"), [])
    with pytest.raises(ValueError, match="uint8"):
        write_video(str(tmp_path / "v.mp4"), [np.zeros((8, 8), np.float32)])
