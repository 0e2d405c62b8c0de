"""The manifest's shards: named, read whole and sorted, refused in one line when unusable."""

import pyarrow.parquet as pq
import pytest

from stereo_lightning.dataset.manifest import (
    MANIFEST_DIR,
    SHARD_FILE,
    ManifestError,
    manifest_dataset_name,
    read_manifest,
    shard_is_current,
    shard_name,
)
from stereo_lightning.testing import write_fake_dataset


def test_shard_names_are_what_the_shard_pattern_reads():
    assert shard_name(3, 12) == "shard-00003-of-00012.parquet"
    assert SHARD_FILE.match(shard_name(3, 12)).groups() == ("00003", "00012")
    assert SHARD_FILE.match("shard-00003-of-00012 (copy).parquet") is None


def test_shards_read_as_one_table_sorted_by_sample_id(tmp_path):
    root = write_fake_dataset(tmp_path / "d", name="d", size=(16, 9), shards=3)
    table = read_manifest(root, "d", columns=["sample_id", "split"])
    assert table.column_names == ["sample_id", "split"]
    assert table["sample_id"].to_pylist() == sorted(table["sample_id"].to_pylist())
    assert manifest_dataset_name(root) == "d"
    first = sorted((root / MANIFEST_DIR).glob("shard-*.parquet"))[0]
    assert shard_is_current(first, pq.read_table(first))
    assert not shard_is_current(first, pq.read_table(first).slice(1))


def test_an_unusable_manifest_is_refused_in_one_line(tmp_path):
    root = write_fake_dataset(tmp_path / "d", name="d", size=(16, 9))
    with pytest.raises(ManifestError, match="holds dataset 'd', not 'e'"):
        read_manifest(root, "e")
    first = sorted((root / MANIFEST_DIR).glob("shard-*.parquet"))[0]
    first.write_bytes(first.read_bytes()[:40])
    with pytest.raises(ManifestError, match=r"unreadable manifest shard|truncated or unreadable"):
        read_manifest(root)
    with pytest.raises(ManifestError, match="does not exist"):
        read_manifest(tmp_path / "never-rendered")
