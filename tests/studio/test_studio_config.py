"""Render configs: strict keys, ranges, overrides, assets."""

import pytest

from stereo_lightning.studio.config import (
    ConfigError,
    check_assets,
    config_from_dict,
    first_difference,
    load_config,
    parse_resolution,
    with_overrides,
)
from tests.helpers import REPO

BASE = {"name": "t", "seed": 1, "count": 10}


def test_defaults_follow_the_contract():
    config = config_from_dict(BASE)
    assert config.camera.hfov_deg == 90.0
    assert config.camera.resolution == (640, 360)
    assert config.scene.ground.depth_below_m == 1000.0
    assert config.splits.counts() == {
        "train": 30338,
        "val": 5353,
        "val_offline": 6299,
        "test": 4666,
        "holdout": 0,
    }
    with pytest.raises(AttributeError):
        config.count = 3  # frozen


def test_splits_are_replaced_as_a_whole():
    config = config_from_dict({**BASE, "splits": {"train": 8, "test": 2}})
    assert config.splits.counts() == {
        "train": 8,
        "val": 0,
        "val_offline": 0,
        "test": 2,
        "holdout": 0,
    }


@pytest.mark.parametrize(
    ("raw", "key"),
    [
        ({"colour": 1}, "colour"),
        ({"camera": {"hfov": 60}}, "camera.hfov"),
        ({"scene": {"ground": {"depth": 3}}}, "scene.ground.depth"),
        ({"splits": {"training": 3}}, "splits.training"),
    ],
)
def test_unknown_keys_are_named(raw, key):
    with pytest.raises(ConfigError, match=rf"^{key}: unknown config key"):
        config_from_dict({**BASE, **raw})


@pytest.mark.parametrize(
    ("raw", "key", "value"),
    [
        ({"count": 0}, "count", "0"),
        ({"count": -5}, "count", "-5"),
        ({"camera": {"hfov_deg": 180}}, "camera.hfov_deg", "180"),
        ({"camera": {"hfov_deg": 0}}, "camera.hfov_deg", "0"),
        ({"camera": {"hfov_deg": -10}}, "camera.hfov_deg", "-10"),
        ({"camera": {"resolution": [0, 36]}}, "camera.resolution", "0"),
        ({"camera": {"baseline_m": -2}}, "camera.baseline_m", "-2"),
        ({"sampling": {"x_range_m": [20, 12]}}, "sampling.x_range_m", "20"),
        ({"sampling": {"x_range_m": [-1, 12]}}, "sampling.x_range_m", "-1"),
        ({"sampling": {"x_range_m": [1e308, 1e308]}}, "sampling.x_range_m", "1e+308"),
        ({"sampling": {"rotation_noise_deg": -1}}, "sampling.rotation_noise_deg", "-1"),
        ({"sampling": {"sphere_grid": {"step_m": 0}}}, "sampling.sphere_grid.step_m", "0"),
        ({"sampling": {"trajectory": {"variant": "9-9"}}}, "sampling.trajectory.variant", "9-9"),
        ({"kind": "video"}, "kind", "video"),
        ({"render": {"engine": "eevee"}}, "render.engine", "eevee"),
        ({"render": {"cycles_samples": 0}}, "render.cycles_samples", "0"),
        ({"render": {"workbench_aa": 8}}, "render.workbench_aa", "8"),
        ({"render": {"workbench_specular": "no"}}, "render.workbench_specular", "no"),
        ({"scene": {"subject": "tanker"}}, "scene.subject", "tanker"),
        ({"scene": {"ground": {"depth_below_m": -1000}}}, "scene.ground.depth_below_m", "-1000"),
        ({"scene": {"sphere_color": [2, 0, 0]}}, "scene.sphere_color", "2"),
        ({"scene": {"receiver": {"model": "a10.stl"}}}, "scene.receiver.model", "a10.stl"),
        ({"splits": {"train": -1, "test": 3}}, "splits.train", "-1"),
        ({"seed": -3}, "seed", "-3"),
        ({"name": "a b"}, "name", "a b"),
        ({"kind": "sphere_grid"}, "scene.subject", "receiver"),
        ({"count": "ten"}, "count", "ten"),
        ({"render": {"depth": 1}}, "render.depth", "1"),
        ({"camera": {"resolution": [640]}}, "camera.resolution", "640"),
    ],
)
def test_out_of_range_values_name_key_and_value(raw, key, value):
    with pytest.raises(ConfigError) as caught:
        config_from_dict({**BASE, **raw})
    message = str(caught.value)
    assert message.startswith(f"{key}:"), message
    assert value in message
    assert "\n" not in message


def test_overrides_go_through_the_same_validation(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("name: t\nseed: 5\ncount: 10\n")
    config = load_config(
        path, {"count": 3, "seed": 0, "camera.resolution": [64, 36], "render.engine": "cycles"}
    )
    assert (config.count, config.seed, config.camera.resolution) == (3, 0, (64, 36))
    assert config.render.engine == "cycles"
    with pytest.raises(ConfigError, match=r"^render.engine: .*'opengl'"):
        load_config(path, {"render.engine": "opengl"})
    with pytest.raises(ConfigError, match=r"^count: must be > 0"):
        with_overrides(config, {"count": 0})
    assert parse_resolution("320x180") == (320, 180)
    with pytest.raises(ConfigError, match=r"^camera.resolution: .*'320-180'"):
        parse_resolution("320-180")


def test_bad_files_are_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "missing.yaml")
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="mapping"):
        load_config(tmp_path / "list.yaml")
    (tmp_path / "broken.yaml").write_text("name: [\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(tmp_path / "broken.yaml")
    for empty in ("", "# nothing\n", "{}\n"):
        (tmp_path / "empty.yaml").write_text(empty)
        with pytest.raises(ConfigError, match=r"empty\.yaml: an empty config"):
            load_config(tmp_path / "empty.yaml")
    (tmp_path / "nameless.yaml").write_text("count: 3\n")
    with pytest.raises(ConfigError, match=r"nameless\.yaml: name: missing"):
        load_config(tmp_path / "nameless.yaml")


def test_a_variant_extends_its_base_naming_only_what_it_changes(tmp_path):
    (tmp_path / "base.yaml").write_text(
        "name: base\nseed: 3\ncount: 40\n"
        "camera: {hfov_deg: 70.0, resolution: [320, 180]}\n"
        "splits: {train: 3, val: 1, test: 1}\n"
        "scene: {boom: true, ground: {enabled: true, texture_seed: 9}}\n"
    )
    (tmp_path / "variants").mkdir()
    (tmp_path / "variants" / "big.yaml").write_text(
        "extends: ../base.yaml\nname: big\ncamera: {resolution: [640, 360]}\n"
        "splits: {train: 1, test: 1}\nscene: {ground: {texture_seed: 4}}\n"
    )
    big = load_config(tmp_path / "variants" / "big.yaml")
    base = load_config(tmp_path / "base.yaml")
    assert (big.name, big.camera.resolution, big.camera.hfov_deg) == ("big", (640, 360), 70.0)
    assert (big.seed, big.count, big.scene.boom, big.scene.ground.enabled) == (3, 40, True, True)
    assert big.scene.ground.texture_seed == 4 and base.scene.ground.texture_seed == 9
    assert big.splits.counts()["val"] == 0  # splits replaced whole, as everywhere
    assert "extends" not in big.to_dict()  # the card records the merged config


def test_extends_refuses_cycles_missing_bases_and_non_yaml(tmp_path):
    (tmp_path / "a.yaml").write_text("extends: b.yaml\nname: a\n")
    (tmp_path / "b.yaml").write_text("extends: a.yaml\nname: b\n")
    with pytest.raises(ConfigError, match="a cycle"):
        load_config(tmp_path / "a.yaml")
    (tmp_path / "c.yaml").write_text("extends: nowhere.yaml\nname: c\n")
    with pytest.raises(ConfigError, match=r"not found: .*nowhere\.yaml"):
        load_config(tmp_path / "c.yaml")
    (tmp_path / "d.yaml").write_text("extends: [a.yaml]\nname: d\n")
    with pytest.raises(ConfigError, match=r"d\.yaml: extends: expected a \.yaml file name"):
        load_config(tmp_path / "d.yaml")


def _alias_bomb(levels: int = 9, width: int = 9, where: str = "name") -> str:
    lines = ["a0: &a0 x"]
    for level in range(1, levels):
        lines.append(f"a{level}: &a{level} [{', '.join([f'*a{level - 1}'] * width)}]")
    return "\n".join([*lines, f"{where}: *a{levels - 1}"]) + "\n"


@pytest.mark.parametrize("where", ["name", "no_such_key"])
def test_an_alias_bomb_is_refused_before_it_expands(tmp_path, where):
    path = tmp_path / "bomb.yaml"
    path.write_text(_alias_bomb(where=where))  # 9^9 nodes if expanded
    with pytest.raises(ConfigError, match=r"line 2: YAML alias \*a0 refused"):
        load_config(path)


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [("count", 10**12, "at most 10,000,000"), ("camera.resolution", [100000, 100000], "8192 px")],
)
def test_sizes_beyond_the_machine_are_refused(key, value, message):
    with pytest.raises(ConfigError, match=f"^{key}: .*{message}"):
        config_from_dict(BASE, {key: value})


def test_missing_assets_are_named():
    config = config_from_dict({**BASE, "scene": {"receiver": {"model": "no_such_a10.blend"}}})
    with pytest.raises(ConfigError, match=r"^scene.receiver.model: asset file not found"):
        check_assets(config)
    config = config_from_dict({**BASE, "scene": {"ground": {"texture": "nowhere.png"}}})
    with pytest.raises(ConfigError, match=r"^scene.ground.texture: asset file not found"):
        check_assets(config)
    check_assets(config_from_dict(BASE))  # procedural needs no file


def test_every_shipped_config_loads():
    shipped = sorted((REPO / "configs" / "render").glob("*.yaml"))
    names = {path.stem for path in shipped}
    for dataset in (
        "sphere",
        "cnn-12-20-bg",
        "cnn-12-20-bg-rot",
        "cnn-12-20-bg-rot-boom",
        "cnn-12-50",
        "rnn-12-20",
        "rnn-12-50",
    ):
        assert {dataset, f"{dataset}-small"} <= names
    for path in shipped:
        config = load_config(path)
        assert config.name == path.stem
        check_assets(config)


def test_first_difference_names_the_dotted_key():
    a = config_from_dict(BASE).to_dict()
    b = config_from_dict({**BASE, "scene": {"sun": {"strength": 1.0}}}).to_dict()
    assert first_difference(a, a) is None
    assert first_difference(a, b) == "scene.sun.strength"
