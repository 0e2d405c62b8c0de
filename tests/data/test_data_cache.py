"""The decoded memmap cache: contents, reuse, invalidation, and one-line errors on bad data."""

import shutil

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pytest

from stereo_lightning.data import cache
from stereo_lightning.data.cache import CACHE_DIR, DataError, load_split_arrays
from stereo_lightning.dataset.frame_records import append_frame
from stereo_lightning.dataset.manifest import read_manifest
from stereo_lightning.errors import InputError
from stereo_lightning.models import preprocessing
from stereo_lightning.testing import write_card_only, write_fake_dataset, write_manifest

SIZE = (64, 36)


@pytest.fixture
def pairs(tmp_path):
    return write_fake_dataset(tmp_path / "pairs", name="pairs", size=SIZE)


@pytest.fixture
def sequences(tmp_path):
    return write_fake_dataset(tmp_path / "seqs", name="seqs", kind="sequence", size=SIZE)


def _rgb(path):
    return cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)


def test_pairs_cache_holds_the_preprocessed_difference_and_the_labels(pairs):
    arrays = load_split_arrays(pairs, "val", size=(32, 18), dataset_name="pairs")
    table = read_manifest(pairs).filter(pc.equal(read_manifest(pairs)["split"], "val"))
    assert arrays.images.shape == (4, 18, 32, 3) and arrays.images.dtype == np.uint8
    assert isinstance(arrays.images, np.memmap)
    np.testing.assert_array_equal(arrays.sample_ids, table["sample_id"].to_numpy())
    expected_labels = np.stack([table[c].to_numpy() for c in "xyz"], axis=1)
    np.testing.assert_allclose(arrays.labels, expected_labels, rtol=1e-6)
    row = table.slice(2, 1).to_pylist()[0]
    left, right = _rgb(pairs / row["left_path"]), _rgb(pairs / row["right_path"])
    expected = preprocessing.resize_area(preprocessing.difference_image_uint8(left, right), 18, 32)
    np.testing.assert_array_equal(arrays.images[2], expected)
    assert arrays.images[2].max() > 100, "the disc's disparity should show in |L - R|"
    assert 12 <= arrays.x_range[0] <= arrays.x_range[1] <= 20


def test_grayscale_and_single_views(pairs):
    gray = load_split_arrays(pairs, "test", size=SIZE, grayscale=True)
    left = load_split_arrays(pairs, "test", size=SIZE, view="left")
    assert gray.images.shape == (4, 36, 64, 1)
    assert left.images.shape == (4, 36, 64, 3) and left.cache_dir != gray.cache_dir


def test_sequences_are_grouped_in_frame_order_with_the_last_frames_label(sequences):
    table = read_manifest(sequences)
    shuffled = table.take(pa.array(np.random.default_rng(1).permutation(table.num_rows)))
    write_manifest(sequences, shuffled, shards=3)  # row order on disk must not matter
    arrays = load_split_arrays(sequences, "train", size=SIZE, frames=4)
    assert arrays.images.shape == (6, 4, 36, 64, 3)
    last = table.filter(
        pc.and_(pc.equal(table["frame_index"], 3), pc.equal(table["split"], "train"))
    )
    np.testing.assert_array_equal(arrays.sample_ids, last["sample_id"].to_numpy())
    np.testing.assert_allclose(arrays.labels[:, 0], last["x"].to_numpy(), rtol=1e-6)
    first_sequence = table.filter(pc.equal(table["sequence_id"], int(arrays.sequence_ids[0])))
    for frame, row in enumerate(first_sequence.sort_by("frame_index").to_pylist()):
        left, right = _rgb(sequences / row["left_path"]), _rgb(sequences / row["right_path"])
        expected = preprocessing.difference_image_uint8(left, right)
        np.testing.assert_array_equal(arrays.images[0, frame], expected)


def test_cache_is_reused_and_rebuilt_when_the_manifest_changes(pairs, monkeypatch):
    first = load_split_arrays(pairs, "train", size=SIZE)
    calls = []
    monkeypatch.setattr(cache, "_decode", lambda *a: calls.append(a) or cache.np.zeros(1))
    again = load_split_arrays(pairs, "train", size=SIZE)
    assert again.cache_dir == first.cache_dir and not calls, "a current cache is not rebuilt"
    monkeypatch.undo()

    table = read_manifest(pairs)
    moved = table.set_column(
        table.schema.get_field_index("x"), "x", pc.add(table["x"], pa.scalar(0.5))
    )
    write_manifest(pairs, moved)
    rebuilt = load_split_arrays(pairs, "train", size=SIZE)
    assert rebuilt.cache_dir != first.cache_dir
    assert not first.cache_dir.exists(), "the stale cache of the same split/size/view goes"
    np.testing.assert_allclose(rebuilt.labels[:, 0], first.labels[:, 0] + 0.5, rtol=1e-6)
    other_size = load_split_arrays(pairs, "train", size=(32, 18))
    assert rebuilt.cache_dir.exists() and other_size.cache_dir.exists()
    leftovers = [p.name for p in (pairs / CACHE_DIR).iterdir() if p.name.startswith(".")]
    assert leftovers == []


def _one_line_error(root, match, **kwargs):
    kwargs = {"split": "train", "size": SIZE, **kwargs}
    with pytest.raises(InputError, match=match) as error:  # DataError, DatasetError: one line
        load_split_arrays(root, **kwargs)
    message = str(error.value)
    assert "\n" not in message
    if (root / CACHE_DIR).exists():  # a failed build leaves nothing behind
        assert list((root / CACHE_DIR).iterdir()) == []
    return message


def _first_train_row(root):
    table = read_manifest(root)
    return table.filter(pc.equal(table["split"], "train")).slice(3, 1).to_pylist()[0]


def test_missing_image_is_named(pairs):
    row = _first_train_row(pairs)
    (pairs / row["right_path"]).unlink()
    assert row["right_path"] in _one_line_error(pairs, "image missing")


def test_truncated_image_is_named(pairs):
    row = _first_train_row(pairs)
    path = pairs / row["left_path"]
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    assert row["left_path"] in _one_line_error(pairs, "damaged since")  # its checksum


def test_image_of_another_size_than_the_card_is_named(pairs):
    row = _first_train_row(pairs)
    cv2.imwrite(str(pairs / row["left_path"]), np.zeros((18, 32, 3), np.uint8))
    append_frame(pairs, [row["left_path"], row["right_path"]])  # recorded as if rendered so
    message = _one_line_error(pairs, "32x18, the dataset card says 64x36")
    assert row["left_path"] in message


def test_nan_label_is_named(pairs):
    table = read_manifest(pairs)
    z = table["z"].to_numpy().copy()
    z[5] = np.nan
    write_manifest(pairs, table.set_column(table.schema.get_field_index("z"), "z", pa.array(z)))
    _one_line_error(pairs, "label 'z' is NaN or infinite at sample_id 5")


def test_missing_column_is_named(pairs):
    table = read_manifest(pairs)
    write_manifest(pairs, table.drop_columns(["frame_index"]))
    _one_line_error(pairs, "lacks column.*frame_index")


def test_empty_split_is_named(pairs):
    _one_line_error(pairs, "split 'holdout' is empty", split="holdout")


def test_manifest_of_another_dataset_is_refused(pairs):
    _one_line_error(pairs, "holds dataset 'pairs', not 'cnn-12-20-bg'", dataset_name="cnn-12-20-bg")


def test_no_manifest_is_named(tmp_path):
    _one_line_error(tmp_path, "no manifest shards")


def test_a_dataset_not_rendered_yet_says_how_to_render_it(tmp_path):
    _one_line_error(tmp_path / "cnn-12-20-bg", "does not exist .*make render DATASET=cnn-12-20-bg")


def test_sequence_with_a_missing_frame_is_named(sequences):
    table = read_manifest(sequences)
    keep = pc.invert(pc.equal(table["sample_id"], 2))
    write_manifest(sequences, table.filter(keep))
    _one_line_error(sequences, "sequence_id 0 has 3 frames, expected 4", frames=4)


def test_unreadable_card_is_named(pairs):
    (pairs / "dataset.json").write_text("{not json")
    _one_line_error(pairs, "dataset.json: unreadable dataset card")
    write_card_only(pairs, {"name": "pairs"})  # a card without size
    assert load_split_arrays(pairs, "train", size=SIZE).images.shape[0] == 12


def test_a_read_only_dataset_caches_elsewhere(tmp_path, monkeypatch):
    import os

    from stereo_lightning.data.cache import default_cache_root

    root = write_fake_dataset(tmp_path / "ro", name="ro", size=(64, 36))
    assert default_cache_root(root) == root / CACHE_DIR
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.setattr(os, "access", lambda path, mode: False)  # as if mounted read-only
    elsewhere = default_cache_root(root)
    assert elsewhere.parent == tmp_path / "xdg" / "stereo_lightning"
    arrays = load_split_arrays(root, "train", size=(64, 36))
    assert arrays.cache_dir.parent == elsewhere and not (root / CACHE_DIR).exists()


def test_an_unwritable_cache_folder_is_one_line(tmp_path):
    root = write_fake_dataset(tmp_path / "d", name="d", size=(64, 36))
    blocker = tmp_path / "file"
    blocker.write_text("a file where the cache folder should go")
    with pytest.raises(DataError, match="cannot write the decoded cache into"):
        load_split_arrays(root, "train", size=(64, 36), cache_root=blocker / "cache")


def test_two_images_swapped_after_rendering_are_caught_when_the_cache_is_built(pairs):
    from stereo_lightning.dataset.frame_records import append_frame

    table = read_manifest(pairs)
    rows = table.filter(pc.equal(table["split"], "train")).to_pylist()
    for row in rows:  # what a render records beside its frames
        append_frame(pairs, [row["left_path"], row["right_path"]])
    load_split_arrays(pairs, split="train", size=SIZE)  # as rendered: builds
    shutil.rmtree(pairs / CACHE_DIR)
    first, second = (pairs / rows[i]["left_path"] for i in (0, 1))
    a, b = first.read_bytes(), second.read_bytes()
    first.write_bytes(b)
    second.write_bytes(a)
    message = _one_line_error(pairs, "not the file the render wrote")
    assert rows[0]["left_path"] in message or rows[1]["left_path"] in message


def test_a_cache_edited_since_it_was_built_is_rebuilt_from_its_manifest(pairs):
    first = load_split_arrays(pairs, "train", size=SIZE)
    clean = first.labels.copy()
    np.save(first.cache_dir / "labels.npy", clean + 7.0)  # every target 7 m off
    again = load_split_arrays(pairs, "train", size=SIZE)
    assert again.cache_dir == first.cache_dir  # the same manifest's key
    np.testing.assert_array_equal(again.labels, clean)
