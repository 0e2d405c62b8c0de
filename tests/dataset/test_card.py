"""dataset.json: written whole with its digest and its README, and told from another config's."""

import json

from stereo_lightning.dataset import Dataset
from stereo_lightning.dataset.card import (
    DIGEST_KEY,
    HUMAN_CARD_NAME,
    build_card,
    card_digest,
    config_mismatch,
    write_card,
)
from stereo_lightning.studio.config import config_from_dict, with_overrides

CONFIG = {
    "name": "card-test",
    "seed": 4,
    "count": 6,
    "kind": "single",
    "camera": {"resolution": [16, 9]},
    "splits": {"train": 4, "val": 1, "test": 1},
}


def test_a_card_is_written_with_its_digest_its_counts_and_a_readme(tmp_path):
    config = config_from_dict(CONFIG)
    write_card(tmp_path, build_card(config, "4.2.0", ["render"]))
    card = Dataset(tmp_path).card()
    assert card[DIGEST_KEY] == card_digest(card)
    assert card["splits"]["train"]["frames"] == 4 and card["frames"] == 6
    assert "card-test" in (tmp_path / HUMAN_CARD_NAME).read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["README.md", "dataset.json"]  # no temps


def test_the_digest_ignores_key_order_and_changes_with_any_value():
    card = {"name": "a", "camera": {"baseline_m": 2.0, "hfov_deg": 90.0}}
    reordered = json.loads(
        json.dumps({"camera": {"hfov_deg": 90.0, "baseline_m": 2.0}, "name": "a"})
    )
    assert card_digest(card) == card_digest(reordered)
    assert card_digest(card) == card_digest({**card, DIGEST_KEY: "sha256:whatever"})
    assert card_digest(card) != card_digest(
        {**card, "camera": {"baseline_m": 4.0, "hfov_deg": 90.0}}
    )


def test_a_card_names_the_first_config_key_that_differs():
    config = config_from_dict(CONFIG)
    card = build_card(config, None, ["render"])
    assert config_mismatch(card, config) is None
    assert config_mismatch(card, with_overrides(config, {"seed": 5})) == "seed"
