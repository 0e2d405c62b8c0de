"""Dataset(root): every job's one reader, and the checks it makes before a job trusts a
dataset: the card's digest, the manifest's rows and shards, and each image's checksum."""

import json
import time

import numpy as np
import pyarrow as pa
import pytest

from stereo_lightning.dataset import Dataset, DatasetError
from stereo_lightning.dataset.card import DIGEST_KEY
from stereo_lightning.dataset.frame_records import RECORDS_NAME
from stereo_lightning.dataset.manifest import CARD_NAME, MANIFEST_DIR, read_manifest
from stereo_lightning.testing import write_card_only, write_fake_dataset, write_manifest


@pytest.fixture
def data(tmp_path):
    return write_fake_dataset(tmp_path / "pairs", name="pairs", size=(32, 18))


def refused(call, match: str) -> str:
    with pytest.raises(DatasetError, match=match) as error:
        call()
    assert "\n" not in str(error.value)
    return str(error.value)


def edited_card(root, **changes):
    card = json.loads((root / CARD_NAME).read_text())
    card.update(changes)
    return card


def test_a_whole_dataset_reads_as_written(data):
    dataset = Dataset(data)
    assert dataset.name == "pairs" and dataset.resolution() == (32, 18)
    assert dataset.split_counts() == {"test": 4, "train": 12, "val": 4, "val_offline": 4}
    assert dataset.manifest(["sample_id"]).column_names == ["sample_id"]
    assert dataset.labels("val")["x"].shape == (4,)


def test_a_card_edited_by_hand_or_without_its_digest_is_refused(data):
    card = edited_card(data)
    card["camera"]["baseline_m"] *= 2  # what a doubled baseline would do to every range
    (data / CARD_NAME).write_text(json.dumps(card))
    refused(Dataset(data).card, "edited after it was written")
    del card[DIGEST_KEY]
    (data / CARD_NAME).write_text(json.dumps(card))
    refused(Dataset(data).card, "has no digest")
    refused(Dataset(data).manifest, "has no digest")  # whatever a job reads first


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda t: t.set_column(t.schema.get_field_index("split"), "split",
                                pa.array(["bogus", *t["split"].to_pylist()[1:]])),
         "split 'bogus' is not one of train"),
        (lambda t: t.set_column(t.schema.get_field_index("x"), "x",
                                pa.array([np.nan, *t["x"].to_pylist()[1:]])),
         "label 'x' is NaN or infinite at sample_id 0"),
        (lambda t: pa.concat_tables([t, t.slice(3, 1)]),
         "sample_id 3 appears more than once"),
    ],
    ids=["unknown split", "NaN label", "duplicated row"],
)  # fmt: skip
def test_a_manifest_with_rows_a_job_cannot_trust_is_refused(data, edit, match):
    write_manifest(data, edit(read_manifest(data)))
    refused(Dataset(data).manifest, match)
    refused(lambda: Dataset(data).manifest(["sample_id"], split="test"), match)  # any read


def test_a_copied_or_missing_shard_is_refused(data):
    folder = data / MANIFEST_DIR
    first, second = sorted(folder.glob("shard-*.parquet"))
    copy = folder / "shard-00000-of-00002 (copy).parquet"
    copy.write_bytes(first.read_bytes())
    refused(Dataset(data).manifest, "not a shard of this manifest")
    copy.unlink()
    second.rename(folder / "shard-00001-of-00003.parquet")
    refused(Dataset(data).manifest, "shards of 2 and of 3 side by side")
    (folder / "shard-00001-of-00003.parquet").unlink()
    refused(Dataset(data).manifest, "shard 1 of 2 is missing")


def test_a_deleted_row_is_refused_where_the_card_records_the_splits_sizes(data):
    counts = Dataset(data).split_counts()
    write_card_only(data, edited_card(data, splits={n: {"frames": c} for n, c in counts.items()}))
    assert Dataset(data).split_counts() == counts
    table = read_manifest(data)
    write_manifest(data, table.slice(1))  # sample 0, a train row, gone
    refused(Dataset(data).manifest, "split 'train' has 11 frame.s., the card records 12")


def test_an_image_is_read_only_as_the_render_recorded_it(data):
    dataset = Dataset(data)
    rows = read_manifest(data).to_pylist()
    left, right = rows[0]["left_path"], rows[0]["right_path"]
    assert dataset.image_bytes(left) == (data / left).read_bytes()
    # Two images swapped: each a whole PNG, neither the one its row was rendered as.
    a, b = (data / left).read_bytes(), (data / right).read_bytes()
    (data / left).write_bytes(b)
    (data / right).write_bytes(a)
    refused(lambda: Dataset(data).image_bytes(left), "not the file the render wrote")
    (data / left).write_bytes(a)
    (data / right).write_bytes(b)
    refused(lambda: dataset.image_bytes("/etc/hostname"), "leaves the dataset folder")
    refused(lambda: dataset.image_bytes("images/../../x.png"), "leaves the dataset folder")
    (data / left).unlink()
    (data / left).symlink_to(data / right)
    refused(lambda: dataset.image_bytes(left), "a symbolic link")


def test_images_without_frame_records_are_refused(data):
    left = read_manifest(data).to_pylist()[0]["left_path"]
    (data / left).parent.joinpath(RECORDS_NAME).unlink()
    refused(lambda: Dataset(data).image_bytes(left), "no frame record")


def test_checking_each_image_as_it_is_read_costs_one_hash(data):
    """The check's cost: one SHA-256 of bytes the job reads anyway (and each folder's
    records read once), measured here against reading the same files."""
    dataset = Dataset(data)
    paths = [row["left_path"] for row in read_manifest(data).to_pylist()]
    started = time.perf_counter()
    for path in paths:
        (data / path).read_bytes()
    plain = time.perf_counter() - started
    started = time.perf_counter()
    for path in paths:
        dataset.image_bytes(path)
    checked = time.perf_counter() - started
    assert checked < plain * 20 + 0.05, (plain, checked)
