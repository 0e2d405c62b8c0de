"""Splits, the plan, shards and the dataset card."""

import json

import numpy as np
import pyarrow as pa
import pytest

from stereo_lightning.dataset import Dataset
from stereo_lightning.dataset.card import build_card, config_mismatch, write_card
from stereo_lightning.dataset.manifest import SCHEMA, read_manifest, schema_for, write_shard
from stereo_lightning.studio.config import SplitsConfig, config_from_dict, load_config
from stereo_lightning.studio.plan import build_plan, shard_sequences, split_counts
from stereo_lightning.studio.splits import assign_splits, split_sizes
from tests.helpers import REPO

CNN = SplitsConfig(30338, 5353, 6299, 4666, 0)
RNN = SplitsConfig(11952, 2110, 0, 1563, 0)
SPHERE = SplitsConfig(184, 0, 0, 23, 23)


def test_split_sizes_are_exact_at_thesis_size():
    assert split_sizes(CNN, 46656) == {
        "train": 30338,
        "val": 5353,
        "val_offline": 6299,
        "test": 4666,
    }
    assert split_sizes(RNN, 15625) == {"train": 11952, "val": 2110, "test": 1563}
    assert split_sizes(SPHERE, 230) == {"train": 184, "test": 23, "holdout": 23}


@pytest.mark.parametrize("total", [1, 2, 7, 100, 229, 301, 9999])
def test_split_sizes_keep_fractions_and_add_up(total):
    for splits in (CNN, RNN, SPHERE):
        sizes = split_sizes(splits, total)
        assert sum(sizes.values()) == total
        for name, size in sizes.items():
            quota = getattr(splits, name) * total / splits.thesis_size
            assert abs(size - quota) < 1.0  # largest remainder: within one of the quota
    tenths = SplitsConfig(8, 0, 0, 1, 1)  # 10 % test, 10 % holdout, the rest train
    assert split_sizes(tenths, 229) == {"train": 183, "test": 23, "holdout": 23}


def test_assignment_is_a_seeded_partition():
    a = assign_splits(2022, CNN, 46656)
    names, counts = np.unique(a.astype(str), return_counts=True)
    assert dict(zip(names, counts, strict=True)) == {
        "train": 30338,
        "val": 5353,
        "val_offline": 6299,
        "test": 4666,
    }
    assert np.array_equal(a, assign_splits(2022, CNN, 46656))
    assert not np.array_equal(a, assign_splits(2023, CNN, 46656))


def _config(**extra):
    raw = {
        "name": "plan-test",
        "seed": 4,
        "count": 24,
        "kind": "sequence",
        "sampling": {"x_range_m": [12.0, 20.0], "trajectory": {"variant": "12-20"}},
        "splits": {"train": 11952, "val": 2110, "test": 1563},
    }
    return config_from_dict({**raw, **extra})


def test_plan_rows_carry_every_manifest_column_and_split_by_sequence():
    plan = build_plan(_config())
    assert plan.schema.names == SCHEMA.names
    assert plan.num_rows == 24 * 4
    rows = plan.to_pylist()
    assert [r["sample_id"] for r in rows] == list(range(96))
    for sequence in range(24):
        frames = [r for r in rows if r["sequence_id"] == sequence]
        assert [r["frame_index"] for r in frames] == [0, 1, 2, 3]
        assert [r["time"] for r in frames] == [0.0, 0.25, 0.5, 0.75]
        assert len({r["split"] for r in frames}) == 1  # never split inside a sequence
        assert len({r["left_path"].rsplit("/", 1)[0] for r in frames}) == 1
    assert rows[0]["left_path"] == "images/000000/00-left.png"
    assert rows[0]["left_depth_path"] is None and rows[0]["degradations"] == ["ground"]


def test_plan_is_deterministic_and_shards_partition_it():
    config = _config()
    full = build_plan(config)
    assert full.equals(build_plan(config))
    for count in (2, 3, 5):
        ids = [shard_sequences(config.count, i, count) for i in range(count)]
        assert sorted(np.concatenate(ids).tolist()) == list(range(config.count))
        parts = pa.concat_tables([build_plan(config, part) for part in ids])
        assert parts.sort_by("sample_id").equals(full)
    other = build_plan(_config(seed=5))
    assert not other.column("x").equals(full.column("x"))


def test_a_sample_does_not_depend_on_the_dataset_size():
    small = build_plan(config_from_dict({"name": "a", "seed": 9, "count": 5}))
    large = build_plan(config_from_dict({"name": "a", "seed": 9, "count": 50}))
    for column in ("x", "y", "z", "roll"):
        assert small.column(column).equals(large.column(column).slice(0, 5))


def test_sphere_plan_uses_the_whole_grid_or_a_seeded_subset():
    config = load_config(REPO / "configs/render/sphere-small.yaml")
    plan = build_plan(config)
    assert plan.num_rows == 230
    assert split_counts(config) == {
        "holdout": {"sequences": 23, "frames": 23},
        "test": {"sequences": 23, "frames": 23},
        "train": {"sequences": 184, "frames": 184},
    }
    subset = build_plan(config_from_dict({**config.to_dict(), "count": 10}))
    assert subset.num_rows == 10
    xs = set(
        zip(
            plan.column("x").to_pylist(),
            plan.column("y").to_pylist(),
            plan.column("z").to_pylist(),
            strict=True,
        )
    )
    assert all((r["x"], r["y"], r["z"]) in xs for r in subset.to_pylist())
    with pytest.raises(ValueError, match=r"^count: 500 exceeds"):
        build_plan(config_from_dict({**config.to_dict(), "count": 500}))


def test_plan_round_trips_through_the_manifest(tmp_path):
    config = _config()
    plan = build_plan(config)
    assert plan.schema.equals(schema_for(config.name), check_metadata=True)
    for i in range(2):
        write_shard(
            build_plan(config, shard_sequences(24, i, 2)),
            tmp_path / "manifest" / f"shard-{i:05d}-of-00002.parquet",
        )
    assert read_manifest(tmp_path, config.name).to_pylist() == plan.to_pylist()


def test_card_records_rig_config_and_counts(tmp_path):
    config = _config()
    card = build_card(config, "5.0.1", ["render", "--config", "x.yaml"])
    write_card(tmp_path, card)
    again = Dataset(tmp_path).card()
    assert {k: v for k, v in again.items() if k != "digest"} == json.loads(json.dumps(card))
    assert again["camera"]["K"][0][0] == pytest.approx(320.0)
    assert again["camera"]["pose_left"][1][3] == 1.0 and again["camera"]["pose_right"][1][3] == -1.0
    assert again["camera"]["baseline_m"] == 2.0 and again["seed"] == 4
    assert again["splits"]["train"]["frames"] == 4 * again["splits"]["train"]["sequences"]
    assert again["blender_version"] == "5.0.1" and again["created_by"] == "render --config x.yaml"
    assert config_mismatch(again, config) is None
    assert config_mismatch(again, _config(seed=8)) == "seed"
    assert Dataset(tmp_path / "none").card(required=False) is None
    # The card for people, beside it: the template filled from the same values.
    readme = (tmp_path / "README.md").read_text()
    assert readme.startswith(f"# Dataset card: {card['name']}")
    assert "{" not in readme, "every placeholder of the template is filled"
    for note in card["limitations"]:
        assert f"- {note}" in readme
    assert card["intended_use"] in readme and "render --config x.yaml" in readme


def test_only_split_renders_that_splits_sequences_with_the_full_plans_poses():
    full = build_plan(_config()).to_pylist()
    held_out = _config(render={"only_split": "test", "engine": "cycles"})
    rows = build_plan(held_out).to_pylist()
    assert rows and {r["split"] for r in rows} == {"test"}
    expected = [r for r in full if r["split"] == "test"]
    for key in ("sample_id", "x", "y", "z", "roll", "pitch", "yaw", "left_path"):
        assert [r[key] for r in rows] == [r[key] for r in expected]
    card = build_card(held_out, "5.0.1", ["render"])
    assert set(card["splits"]) == {"test"} and card["frames"] == len(rows)


def test_an_unknown_only_split_is_refused():
    from stereo_lightning.studio.config import ConfigError

    with pytest.raises(ConfigError, match=r"render\.only_split"):
        _config(render={"only_split": "tset"})


def _pairs_config(**render):
    return config_from_dict({
        "name": "pairs-test", "seed": 4, "count": 40, "kind": "single",
        "sampling": {"x_range_m": [12.0, 20.0]},
        "splits": {"train": 30338, "val": 5353, "val_offline": 6299, "test": 4666},
        "render": render,
    })  # fmt: skip


def test_only_fraction_renders_the_train_pairs_a_train_fraction_trains_on():
    from stereo_lightning.studio.splits import train_subset

    full = build_plan(_pairs_config()).to_pylist()
    train = sorted((r for r in full if r["split"] == "train"), key=lambda r: r["sample_id"])
    wanted = [train[i] for i in train_subset(len(train), 0.25)]  # the DataModule's draw
    quarter = _pairs_config(only_split="train", only_fraction=0.25, engine="cycles")
    rows = build_plan(quarter).to_pylist()
    assert len(rows) == len(wanted) == round(len(train) * 0.25) and len(rows) < len(train)
    for key in ("sample_id", "x", "y", "z", "roll", "left_path"):
        assert [r[key] for r in rows] == [r[key] for r in wanted]
    sharded = [build_plan(quarter, shard_sequences(40, i, 3)) for i in range(3)]
    ids = sorted(i for table in sharded for i in table["sample_id"].to_pylist())
    assert ids == [r["sample_id"] for r in rows]  # the draw is over the split, not a shard
    assert split_counts(quarter) == {"train": {"sequences": len(rows), "frames": len(rows)}}


def test_only_fraction_outside_a_pair_sets_train_split_is_refused():
    from stereo_lightning.studio.config import ConfigError

    with pytest.raises(ConfigError, match=r"render\.only_fraction: needs render\.only_split"):
        _pairs_config(only_split="test", only_fraction=0.5)
    with pytest.raises(ConfigError, match=r"render\.only_fraction: needs .* kind single"):
        _config(render={"only_split": "train", "only_fraction": 0.5})
    with pytest.raises(ConfigError, match=r"render\.only_fraction: must lie in \(0, 1\]"):
        _pairs_config(only_split="train", only_fraction=1.5)


def test_only_splits_renders_several_splits_sequences_with_the_full_plans_poses():
    from stereo_lightning.studio.config import ConfigError

    full = build_plan(_config()).to_pylist()
    scored = _config(render={"only_splits": ["val", "test"]})
    rows = build_plan(scored).to_pylist()
    expected = [r for r in full if r["split"] in ("val", "test")]
    assert rows and {r["split"] for r in rows} == {"val", "test"}
    for key in ("sample_id", "x", "y", "z", "roll", "pitch", "yaw", "left_path"):
        assert [r[key] for r in rows] == [r[key] for r in expected]
    card = build_card(scored, "5.0.1", ["render"])
    assert set(card["splits"]) == {"val", "test"} and card["frames"] == len(rows)
    refused = [
        ({"only_splits": ["val", "tset"]}, "'tset' is not one of"),
        ({"only_splits": ["val", "val"]}, "names a split twice"),
        ({"only_splits": []}, "name at least one split"),
        ({"only_splits": ["val"], "only_split": "test"}, "give only_split or"),
    ]
    for bad, message in refused:
        with pytest.raises(ConfigError, match=message):
            _config(render=bad)
