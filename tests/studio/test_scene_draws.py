"""Per-sequence ground, sun and sky (stereo_lightning/studio/scene_draws.py)."""

import numpy as np
import pytest

from stereo_lightning.dataset.card import build_card
from stereo_lightning.studio.config import ConfigError, config_from_dict
from stereo_lightning.studio.plan import build_plan
from stereo_lightning.studio.scene_draws import MANIFEST_COLUMNS, SceneDraw, draw_for_sequence


def varied(ground=None, sun=None, sky=0.0, count=60):
    return config_from_dict({
        "name": "varied", "seed": 9, "count": count, "camera": {"resolution": [64, 36]},
        "splits": {"train": 50, "test": 10},
        "scene": {"ground": {"per_sequence": ground or {}}, "sun": {"per_sequence": sun or {}},
                  "sky_color_per_sequence": sky},
    })  # fmt: skip


def test_without_variation_every_sequence_gets_the_configs_fixed_scene():
    config = varied()
    draws = {draw_for_sequence(config, 9, i) for i in range(20)}
    assert draws == {
        SceneDraw("procedural:7", 0.0, 0.0, 0.0, 1000.0, 55.0, 30.0, 3.0, 0.45, 0.62, 0.85)
    }
    assert "ground_variation" not in config.degradations()


def test_draws_stay_within_their_half_widths_and_use_every_texture():
    config = varied(
        ground={"offset_m": 300.0, "rotation_deg": 180.0, "depth_below_m": 200.0,
                "texture_seeds": [8, 9]},
        sun={"elevation_deg": 30.0, "azimuth_deg": 90.0, "strength": 2.0}, sky=0.1,
    )  # fmt: skip
    draws = [draw_for_sequence(config, 9, i) for i in range(300)]
    offsets = np.array([[d.ground_offset_x_m, d.ground_offset_y_m] for d in draws])
    assert np.abs(offsets).max() <= 300 and np.abs(offsets).max() > 280
    assert {d.ground_texture for d in draws} == {"procedural:7", "procedural:8", "procedural:9"}
    assert all(800 <= d.ground_depth_m <= 1200 for d in draws)
    assert all(25 <= d.sun_elevation_deg <= 85 and 1 <= d.sun_strength <= 5 for d in draws)
    assert all(abs(d.sky_red - 0.45) <= 0.1 + 1e-12 for d in draws)
    assert {"ground_variation", "light_variation"} <= set(config.degradations())


def test_one_sequences_draw_depends_on_nothing_but_the_seed_and_its_index():
    config = varied(ground={"offset_m": 300.0}, count=60)
    wider = varied(ground={"offset_m": 300.0, "rotation_deg": 10.0}, count=60)
    first, again = draw_for_sequence(config, 9, 17), draw_for_sequence(config, 9, 17)
    assert first == again
    # A new half-width moves only its own quantity: the offsets stay where they were.
    other = draw_for_sequence(wider, 9, 17)
    assert (other.ground_offset_x_m, other.ground_offset_y_m) == (
        first.ground_offset_x_m,
        first.ground_offset_y_m,
    )
    assert draw_for_sequence(config, 10, 17) != first


def test_the_plan_writes_each_sequences_draw_on_every_frame():
    config = varied(ground={"offset_m": 300.0, "texture_seeds": [8]}, count=60)
    rows = build_plan(config).to_pylist()
    for row in rows[:5]:
        assert SceneDraw.from_row(row) == draw_for_sequence(config, 9, row["sequence_id"])
    assert set(MANIFEST_COLUMNS) <= set(rows[0])
    card = build_card(config, None, ["test"])
    assert any("drawn per sequence" in note for note in card["limitations"])


@pytest.mark.parametrize(
    "ground, sun, key",
    [
        ({"offset_m": -1.0}, {}, "scene.ground.per_sequence.offset_m"),
        ({"rotation_deg": 190.0}, {}, "scene.ground.per_sequence.rotation_deg"),
        ({"depth_below_m": 1000.0}, {}, "scene.ground.per_sequence.depth_below_m"),
        ({"textures": ["ground.txt"]}, {}, r"scene.ground.per_sequence.textures\[0\]"),
        ({"texture_seeds": "8"}, {}, "scene.ground.per_sequence.texture_seeds"),
        ({}, {"elevation_deg": 40.0}, "scene.sun.per_sequence.elevation_deg"),
        ({}, {"strength": 4.0}, "scene.sun.per_sequence.strength"),
    ],
)
def test_an_impossible_variation_names_its_key(ground, sun, key):
    with pytest.raises(ConfigError, match=key):
        varied(ground=ground, sun=sun)
