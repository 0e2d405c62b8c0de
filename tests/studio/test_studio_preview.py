"""The preview script: a contact sheet and x/y/z histograms of a rendered dataset."""

import numpy as np
from PIL import Image

from stereo_lightning.dataset.card import build_card, write_card
from stereo_lightning.dataset.manifest import write_shard
from stereo_lightning.studio import preview
from stereo_lightning.studio.config import config_from_dict
from stereo_lightning.studio.plan import build_plan
from stereo_lightning.testing import record_frames


def _fake_dataset(root):
    config = config_from_dict(
        {"name": "preview-test", "seed": 2, "count": 5, "kind": "sequence",
         "camera": {"resolution": [32, 18]},
         "splits": {"train": 3, "val": 1, "test": 1}}
    )  # fmt: skip
    plan = build_plan(config)
    for row in plan.to_pylist():
        for column, value in (("left_path", 40), ("right_path", 200)):
            path = root / row[column]
            path.parent.mkdir(parents=True, exist_ok=True)
            Image.fromarray(np.full((18, 32, 3), value, np.uint8)).save(path)
    write_shard(plan, root / "manifest" / "shard-00000-of-00001.parquet")
    write_card(root, build_card(config, "test", ["test"]))
    record_frames(root)  # as a render records what it wrote
    return plan


def test_preview_writes_both_figures_from_label_frames(tmp_path):
    plan = _fake_dataset(tmp_path / "data")
    labels = preview.label_rows(plan)
    assert [row["frame_index"] for row in labels] == [3] * 5  # the 4th frame is the label
    out = tmp_path / "report"
    assert preview.main(["--data", str(tmp_path / "data"), "--out", str(out)]) == 0
    for name in ("samples.png", "positions.png"):
        with Image.open(out / name) as image:
            assert image.size[0] > 300 and image.size[1] > 150


def test_preview_refuses_a_folder_that_is_not_a_dataset(tmp_path, capsys):
    assert preview.main(["--data", str(tmp_path), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "dataset.json" in err


def test_preview_refuses_a_label_that_is_not_finite_in_one_line(tmp_path, capsys):
    import pyarrow as pa

    from stereo_lightning.dataset.manifest import read_manifest, schema_for
    from stereo_lightning.testing import write_fake_dataset, write_manifest

    data = write_fake_dataset(tmp_path / "inf", name="inf", size=(32, 18))
    table = read_manifest(data)
    x = table.column("x").to_pylist()
    x[1] = float("inf")
    table = table.set_column(table.schema.get_field_index("x"), "x", pa.array(x, pa.float64()))
    write_manifest(data, table.cast(schema_for("inf")))
    out = tmp_path / "preview"
    assert preview.main(["--data", str(data), "--out", str(out)]) == 2
    said = capsys.readouterr().err.strip().splitlines()
    assert len(said) == 1 and "label 'x' is NaN or infinite" in said[0], said
    assert not out.exists()


def test_preview_refuses_an_image_swapped_since_it_was_rendered(tmp_path, capsys):
    plan = _fake_dataset(tmp_path / "data")
    row = plan.to_pylist()[-1]  # a label frame: the contact sheet draws those
    left, right = (tmp_path / "data" / row[k] for k in ("left_path", "right_path"))
    left_bytes, right_bytes = left.read_bytes(), right.read_bytes()
    left.write_bytes(right_bytes)
    right.write_bytes(left_bytes)
    assert preview.main(["--data", str(tmp_path / "data"), "--out", str(tmp_path / "r")]) == 2
    said = capsys.readouterr().err.strip().splitlines()
    assert len(said) == 1 and "not the file the render wrote" in said[0], said
