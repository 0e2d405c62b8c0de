"""The sizes and checksums a render records beside its frames, and what counts as complete."""

import numpy as np
import pytest
from PIL import Image

from stereo_lightning.dataset.frame_records import (
    RECORDS_NAME,
    BrokenFile,
    append_frame,
    check_image,
    frame_verified,
    load_records,
)


@pytest.fixture
def frame(tmp_path):
    folder = tmp_path / "images" / "000000"
    folder.mkdir(parents=True)
    relatives = ["images/000000/left.png", "images/000000/right.png"]
    for value, relative in zip((10, 200), relatives, strict=True):
        Image.fromarray(np.full((9, 16, 3), value, np.uint8)).save(tmp_path / relative)
    return tmp_path, relatives


def test_a_recorded_frame_is_complete_until_a_file_changes(frame):
    root, relatives = frame
    append_frame(root, relatives)
    records = load_records(root / "images" / "000000")
    assert set(records) == set(relatives)
    assert frame_verified(root, relatives, records)
    left, right = (root / r for r in relatives)
    swapped = left.read_bytes()
    left.write_bytes(right.read_bytes())
    right.write_bytes(swapped)
    assert not frame_verified(root, relatives, records)


def test_a_line_cut_short_by_a_kill_is_ignored(frame):
    root, relatives = frame
    append_frame(root, relatives)
    records_file = root / "images" / "000000" / RECORDS_NAME
    records_file.write_text(records_file.read_text() + '{"images/000000/other.png": [1, ')
    assert set(load_records(records_file.parent)) == set(relatives)


def test_a_frame_without_records_is_adopted_only_when_whole(frame):
    root, relatives = frame
    assert frame_verified(root, relatives, {})
    assert set(load_records(root / "images" / "000000")) == set(relatives)
    (root / relatives[0]).write_bytes((root / relatives[0]).read_bytes()[:20])
    with pytest.raises(BrokenFile, match="truncated or not a PNG"):
        check_image(root / relatives[0])
    (root / relatives[0]).write_bytes(b"")
    with pytest.raises(BrokenFile, match="zero bytes"):
        check_image(root / relatives[0])
