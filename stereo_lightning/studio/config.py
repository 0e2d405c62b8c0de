"""Render configs: YAML -> frozen, validated, nested dataclasses.

The schema is the dataclasses below: every key has a default, an unknown key is an
error, and attribute access mirrors the YAML (``config.scene.ground.depth_below_m``). Every
problem raises ConfigError whose message starts with the dotted key, so the command line can
print it as the one line that explains a refusal.

``splits`` is the one mapping that is replaced as a whole rather than merged: a YAML that names
``{train, holdout, test}`` means those three splits and no others (missing names count 0).
"""

from __future__ import annotations

import dataclasses
import re
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from stereo_lightning import project_files
from stereo_lightning.errors import InputError
from stereo_lightning.studio.plain_yaml import ConfigRefused, read_plain_yaml
from stereo_lightning.studio.rig_error import RightCameraError

REPO_ROOT = project_files.ROOT  # the checkout, or where a wheel put the project's files
ASSET_DIR = REPO_ROOT / "blend_assets"

KINDS = ("sphere_grid", "single", "sequence")
SPLIT_NAMES = ("train", "val", "val_offline", "test", "holdout")  # SplitsConfig's fields
SUBJECTS = ("receiver", "sphere")
ENGINES = ("workbench", "cycles")
# Blender's Workbench anti-aliasing (scene.display.render_aa): jittered redraws on top of the
# studio's 2×2 supersampling; the default leaves them off (blender/scene/studio.py).
WORKBENCH_AA = ("OFF", "FXAA", "5", "8", "11", "16", "32")
TRAJECTORY_VARIANTS = ("12-50", "12-20")
PROCEDURAL = "procedural"
# The procedural receiver families (stereo_lightning/studio/receivers.py builds each).
FAMILY_NAMES = ("a10", "fighter", "transport")  # what scene.receiver.families may name
MODEL_SUFFIXES = (".blend", ".glb", ".gltf", ".obj", ".fbx")
TEXTURE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".exr", ".hdr", ".webp")
_NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


class ConfigError(InputError):
    """A config that cannot be rendered; the message names the dotted key and the value."""


# The farthest a subject may be placed: a camera 10 km away sees a receiver as a few pixels.
MAX_RANGE_M = 10_000.0
MAX_COUNT = 10_000_000  # 200× the thesis's largest set; the plan holds every sample at once
MAX_RESOLUTION_PX = 8192  # 8K (the thesis rendered 640×360); beyond it the render buffers fail
# A calibration that is off by more than this is a different rig, not a drifted one.
MAX_RIG_ERROR_DEG = 10.0
MAX_BASELINE_ERROR = 0.5


# ---------------------------------------------------------------------------------------------
# Rules beside each field: ``checked(default, rule, …)``; ``_build`` runs a field's rules on its
# value with its dotted key as it reads it. What relates two fields is ``_validate``'s.


def _fail(key: str, value: Any, why: str):
    shown = list(value) if isinstance(value, tuple) else value
    raise ConfigError(f"{key}: {why} (got {shown!r})")


def checked(default=dataclasses.MISSING, *rules, factory=dataclasses.MISSING):
    if factory is not dataclasses.MISSING:
        return field(default_factory=factory, metadata={"rules": rules})
    return field(default=default, metadata={"rules": rules})


def positive(key, value):
    if not value > 0:
        _fail(key, value, "must be > 0")


def at_least_zero(key, value):
    if value < 0:
        _fail(key, value, "must be >= 0")


def within(low: float, high: float, open_ends: bool = False):
    def rule(key, value):
        inside = low < value < high if open_ends else low <= value <= high
        if not inside:
            ends = f"({low:g}, {high:g})" if open_ends else f"[{low:g}, {high:g}]"
            _fail(key, value, f"must lie in {ends}")

    return rule


def fraction_or_null(key, value):
    if value is not None and not 0 < value <= 1:
        _fail(key, value, "must lie in (0, 1] or be null")


def one_of(choices: tuple[str, ...], or_null: bool = False):
    def rule(key, value):
        if value is None and or_null:
            return
        if value not in choices:
            _fail(key, value, f"must be one of {', '.join(choices)}{' or null' * or_null}")

    return rule


def unit_colour(key, colour):
    if not all(0.0 <= c <= 1.0 for c in colour):
        _fail(key, colour, "each channel must lie in [0, 1]")


def asset_name(suffixes: tuple[str, ...]):
    def rule(key, value):
        if value != PROCEDURAL and Path(value).suffix.lower() not in suffixes:
            _fail(key, value, f"must be {PROCEDURAL!r} or a file ending in {', '.join(suffixes)}")

    return rule


def user_textures(key, names):
    for index, name in enumerate(names):
        asset_name(TEXTURE_SUFFIXES)(f"{key}[{index}]", name)
        if name == PROCEDURAL:
            _fail(f"{key}[{index}]", name, "give procedural tiles as texture_seeds")


def dataset_name(key, value):
    if not _NAME_PATTERN.match(value):
        _fail(key, value, "must be letters, digits, '.', '_' or '-'")


def seed_range(key, value):
    if value is not None and not 0 <= value < 2**63:
        _fail(key, value, "must lie in [0, 2**63)")


def frame_count(key, value):
    positive(key, value)
    if value > MAX_COUNT:
        _fail(key, value, f"must be at most {MAX_COUNT:,}")


def resolution(key, value):
    if min(value) <= 0:
        _fail(key, value, "width and height must be > 0")
    if max(value) > MAX_RESOLUTION_PX:
        _fail(key, value, f"must be at most {MAX_RESOLUTION_PX} px a side")


def range_m(key, value):
    low, high = value
    if not low > 0:
        _fail(key, value, "the nearer end must be > 0")
    if low > high:
        _fail(key, value, "min must not exceed max")
    if high > MAX_RANGE_M:  # also keeps the samplers' arithmetic finite
        _fail(key, value, f"must stay within {MAX_RANGE_M:g} m")


def nearer_than_max_range(key, value):
    if value > MAX_RANGE_M:
        _fail(key, value, f"must stay within {MAX_RANGE_M:g} m")


def distinct_names(choices: tuple[str, ...], noun: str):
    """A rule for a list of names: at least one, each one of ``choices``, none twice (None,
    where the field allows it, passes)."""

    def rule(key, names):
        if names is None:
            return
        if not names:
            _fail(key, names, f"name at least one {noun}")
        for name in names:
            if name not in choices:
                _fail(key, names, f"{name!r} is not one of {', '.join(choices)}")
        if len(set(names)) != len(names):
            _fail(key, names, f"names a {noun} twice")

    return rule


split_names = distinct_names(SPLIT_NAMES, "split")
families = distinct_names(FAMILY_NAMES, "family")


class _OffWhenDefault:
    """A group of values whose defaults (zero spreads, no draws) mean: nothing varies."""

    @property
    def enabled(self) -> bool:
        return self != type(self)()


@dataclass(frozen=True)
class RightErrorSpread:
    """Half-widths of the uniform per-sequence draw added to the fixed error."""

    roll_deg: float = checked(0.0, within(0.0, MAX_RIG_ERROR_DEG))
    pitch_deg: float = checked(0.0, within(0.0, MAX_RIG_ERROR_DEG))
    yaw_deg: float = checked(0.0, within(0.0, MAX_RIG_ERROR_DEG))
    baseline_scale: float = checked(0.0, within(0.0, MAX_BASELINE_ERROR))


@dataclass(frozen=True)
class RightErrorConfig(_OffWhenDefault, RightCameraError):
    """Calibration error: the true right camera against the nominal rig, its fixed part (the
    fields of rig_error.RightCameraError, one shape) plus a per-sequence spread. All zero
    (scale 1): a perfect rig."""

    per_sequence: RightErrorSpread = field(default_factory=RightErrorSpread)


@dataclass(frozen=True)
class CameraConfig:
    hfov_deg: float = checked(90.0, within(0.0, 180.0, open_ends=True))
    resolution: tuple[int, int] = checked((640, 360), resolution)  # width, height in pixels
    baseline_m: float = checked(2.0, positive)
    right_error: RightErrorConfig = field(default_factory=RightErrorConfig)


@dataclass(frozen=True)
class SphereGridConfig:
    x_start_m: float = checked(20.0, positive)
    x_stop_m: float = checked(44.0, nearer_than_max_range)
    step_m: float = checked(4.0, positive)


@dataclass(frozen=True)
class TrajectoryConfig:
    variant: str = checked("12-50", one_of(TRAJECTORY_VARIANTS))


@dataclass(frozen=True)
class SamplingConfig:
    x_range_m: tuple[float, float] = checked((12.0, 20.0), range_m)
    rotation_noise_deg: float = checked(0.0, within(0.0, 90.0))
    sphere_grid: SphereGridConfig = field(default_factory=SphereGridConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)


@dataclass(frozen=True)
class SplitsConfig:
    """Split sizes at the thesis size; at any other size the same fractions are used."""

    train: int = checked(30338, at_least_zero)
    val: int = checked(5353, at_least_zero)
    val_offline: int = checked(6299, at_least_zero)
    test: int = checked(4666, at_least_zero)
    holdout: int = checked(0, at_least_zero)

    def counts(self) -> dict[str, int]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @property
    def thesis_size(self) -> int:
        return sum(self.counts().values())


@dataclass(frozen=True)
class ReceiverConfig:
    model: str = checked(PROCEDURAL, asset_name(MODEL_SUFFIXES))
    # The procedural families to draw from, one per sequence (stereo_lightning/studio/
    # receivers.py): a10, fighter, transport. Ignored for a user's model.
    families: tuple[str, ...] = checked(("a10",), families)
    scale: float = checked(1.0, positive)
    rotation_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    reference_point_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    object_name: str | None = None


@dataclass(frozen=True)
class GroundVariation(_OffWhenDefault):
    """Per-sequence draws that change the ground under the rig (uniform in ± each half-width;
    stereo_lightning/studio/scene_draws.py). All zero and empty: the same ground everywhere."""

    offset_m: float = checked(0.0, at_least_zero)  # the texture slides by up to this along X, Y
    rotation_deg: float = checked(0.0, within(0.0, 180.0))  # and turns by up to this
    depth_below_m: float = checked(0.0, at_least_zero)  # the ground's depth varies by up to this
    texture_seeds: tuple[int, ...] = ()  # more procedural tiles to draw from
    textures: tuple[str, ...] = checked((), user_textures)  # the user's ground images to draw from


@dataclass(frozen=True)
class GroundConfig:
    enabled: bool = True
    depth_below_m: float = checked(1000.0, positive)
    size_m: float = checked(40000.0, positive)
    texture: str = checked(PROCEDURAL, asset_name(TEXTURE_SUFFIXES))
    texture_seed: int = 7
    per_sequence: GroundVariation = field(default_factory=GroundVariation)


@dataclass(frozen=True)
class SunVariation(_OffWhenDefault):
    """Half-widths of per-sequence draws around the sun's fixed values."""

    elevation_deg: float = checked(0.0, at_least_zero)
    azimuth_deg: float = checked(0.0, at_least_zero)
    strength: float = checked(0.0, at_least_zero)


@dataclass(frozen=True)
class SunConfig:
    elevation_deg: float = checked(55.0, within(-90.0, 90.0))
    azimuth_deg: float = 30.0
    strength: float = checked(3.0, at_least_zero)
    per_sequence: SunVariation = field(default_factory=SunVariation)


@dataclass(frozen=True)
class SceneConfig:
    subject: str = checked("receiver", one_of(SUBJECTS))
    sphere_radius_m: float = checked(1.0, positive)
    sphere_color: tuple[float, float, float] = checked((1.0, 0.0, 0.0), unit_colour)
    receiver: ReceiverConfig = field(default_factory=ReceiverConfig)
    boom: bool = False
    ground: GroundConfig = field(default_factory=GroundConfig)
    sun: SunConfig = field(default_factory=SunConfig)
    sky_color: tuple[float, float, float] = checked((0.45, 0.62, 0.85), unit_colour)
    # The half-width of a draw added to each channel.
    sky_color_per_sequence: float = checked(0.0, within(0.0, 1.0))


@dataclass(frozen=True)
class RenderConfig:
    engine: str = checked("workbench", one_of(ENGINES))
    cycles_samples: int = checked(16, positive)
    depth: bool = False
    mask: bool = False
    # Render only the sequences of this split, with the plan's poses unchanged: the same
    # config with another engine and only_split: test is a renderer hold-out test set.
    only_split: str | None = checked(None, one_of(SPLIT_NAMES, or_null=True))
    # Several splits' sequences, the same way: a finish's render at another resolution needs
    # the validation pairs (its calibration) and the test pairs, not the training ones.
    only_splits: tuple[str, ...] | None = checked(None, split_names)
    # With only_split: train, only the fixed random fraction of its pairs that a DataModule's
    # train_fraction of the same value trains on (a Cycles copy of what one fit uses).
    only_fraction: float | None = checked(None, fraction_or_null)
    # More anti-aliasing than the default's, for measuring what aliasing costs (a Workbench
    # render's views agree in their aliasing only while they share a pixel grid).
    workbench_aa: str = checked("OFF", one_of(WORKBENCH_AA))
    # Workbench's specular highlight: view-dependent, so the two cameras see it on different
    # surface points and stereo places a shiny receiver's surface slightly inside it
    # (docs/keypoints.md, "Where it comes from"). Off, for measuring what it costs.
    workbench_specular: bool = True

    def kept_splits(self) -> tuple[str, ...] | None:
        """The splits whose sequences are rendered (None: every split)."""
        return (self.only_split,) if self.only_split is not None else self.only_splits


@dataclass(frozen=True)
class StudioConfig:
    name: str = checked("unnamed", dataset_name)
    seed: int | None = checked(None, seed_range)  # None: drawn by the command line, in the card
    count: int = checked(1, frame_count)
    kind: str = checked("single", one_of(KINDS))
    camera: CameraConfig = field(default_factory=CameraConfig)
    sampling: SamplingConfig = field(default_factory=SamplingConfig)
    splits: SplitsConfig = field(default_factory=SplitsConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)
    render: RenderConfig = field(default_factory=RenderConfig)

    def to_dict(self) -> dict[str, Any]:
        return to_plain(self)

    def degradations(self) -> list[str]:
        """The visual degradations of the thesis this dataset carries (a manifest column)."""
        found = []
        if self.scene.ground.enabled:
            found.append("ground")
        if self.scene.boom:
            found.append("boom")
        if self.sampling.rotation_noise_deg > 0:
            found.append("rotation")
        if self.camera.right_error.enabled:
            found.append("calibration")
        scene = self.scene
        if scene.ground.enabled and scene.ground.per_sequence.enabled:
            found.append("ground_variation")
        if scene.sun.per_sequence.enabled or scene.sky_color_per_sequence > 0:
            found.append("light_variation")
        if scene.subject == "receiver" and len(scene.receiver.families) > 1:
            found.append("receiver_families")
        return found


# ---------------------------------------------------------------------------------------------
# Loading


EXTENDS = "extends"  # a config's base: another config file, beside it or relative to it
MAX_EXTENDS_DEPTH = 8


def load_config(path: Path | str, overrides: dict[str, Any] | None = None) -> StudioConfig:
    """Read a YAML file (merged over the config it ``extends``, if any), apply command-line
    overrides (dotted keys), validate everything."""
    path = Path(path)
    raw = _read_extended(path, chain=())
    if "name" not in raw:
        raise ConfigError(f"{path}: name: missing; every render config names its dataset")
    return config_from_dict(raw, overrides)


def _read_mapping(path: Path) -> dict[str, Any]:
    if not path.exists():
        raise ConfigError(f"config file not found: {path}")
    try:
        raw = read_plain_yaml(path)
    except ConfigRefused as error:
        raise ConfigError(f"{path}: {error}") from None
    except OSError as error:
        raise ConfigError(f"{path}: cannot read ({error.strerror})") from None
    except yaml.YAMLError as error:
        raise ConfigError(f"{path}: not valid YAML ({str(error).splitlines()[0]})") from None
    if raw is None or raw == {}:
        raise ConfigError(f"{path}: an empty config; a render config names at least its dataset")
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: the top level must be a mapping, not {type(raw).__name__}")
    return raw


def _read_extended(path: Path, chain: tuple[Path, ...]) -> dict[str, Any]:
    """A config's mapping with the chain of ``extends:`` bases merged under it: a variant names
    only what it changes. The base path is relative to the variant's folder."""
    resolved = path.resolve()
    if resolved in chain:
        raise ConfigError(f"{path}: {EXTENDS}: a cycle ({' -> '.join(p.name for p in chain)})")
    if len(chain) >= MAX_EXTENDS_DEPTH:
        raise ConfigError(f"{path}: {EXTENDS}: more than {MAX_EXTENDS_DEPTH} levels")
    raw = _read_mapping(path)
    base_name = raw.pop(EXTENDS, None)
    if base_name is None:
        return raw
    if not isinstance(base_name, str) or not base_name.endswith((".yaml", ".yml")):
        raise ConfigError(f"{path}: {EXTENDS}: expected a .yaml file name, got {base_name!r}")
    base = _read_extended(path.parent / base_name, (*chain, resolved))
    return _merged(base, raw)


def _merged(base: dict[str, Any], variant: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """``variant`` over ``base``: mappings merged key by key, every other value (and ``splits``,
    which names its splits as a whole) replaced."""
    merged = _deep_copy(base)
    for key, value in variant.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, dict) and isinstance(merged.get(key), dict) and dotted != "splits":
            merged[key] = _merged(merged[key], value, f"{dotted}.")
        else:
            merged[key] = _deep_copy(value)
    return merged


def config_from_dict(raw: dict[str, Any], overrides: dict[str, Any] | None = None) -> StudioConfig:
    raw = _with_overrides(raw, overrides or {})
    config = _build(StudioConfig, raw, prefix="")
    _validate(config)
    return config


def with_overrides(config: StudioConfig, overrides: dict[str, Any]) -> StudioConfig:
    """A validated copy of ``config`` with dotted-key overrides applied."""
    return config_from_dict(config.to_dict(), overrides)


def parse_resolution(text: str) -> tuple[int, int]:
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not match:
        raise ConfigError(f"camera.resolution: expected WIDTHxHEIGHT such as 320x180, got {text!r}")
    return int(match.group(1)), int(match.group(2))


def _with_overrides(raw: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    merged = _deep_copy(raw)
    for dotted, value in overrides.items():
        if value is None:
            continue
        node = merged
        *parents, leaf = dotted.split(".")
        for part in parents:
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            if not isinstance(child, dict):
                raise ConfigError(f"{dotted}: cannot override inside a non-mapping {part!r}")
            node = child
        node[leaf] = value
    return merged


def _deep_copy(value):
    if isinstance(value, dict):
        return {key: _deep_copy(item) for key, item in value.items()}
    if isinstance(value, list):
        return [_deep_copy(item) for item in value]
    return value


def _build(cls, raw: Any, prefix: str):
    """Construct dataclass ``cls`` from a mapping, type-checking each leaf."""
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise ConfigError(f"{prefix.rstrip('.') or 'config'}: expected a mapping, got {raw!r}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    for key in raw:
        if key not in names:
            raise ConfigError(f"{prefix}{key}: unknown config key")
    values = {}
    for f in dataclasses.fields(cls):
        if f.name not in raw:
            continue
        key = prefix + f.name
        kind = hints[f.name]
        if dataclasses.is_dataclass(kind):
            if kind is SplitsConfig:
                # Replaced as a whole: the named splits and no others.
                defaults = {name: 0 for name in names_of(SplitsConfig)}
                sub = raw[f.name]
                if not isinstance(sub, dict):
                    raise ConfigError(f"{key}: expected a mapping of split sizes, got {sub!r}")
                values[f.name] = _build(kind, {**defaults, **sub}, key + ".")
            else:
                values[f.name] = _build(kind, raw[f.name], key + ".")
        else:
            values[f.name] = _coerce(kind, raw[f.name], key)
            for rule in f.metadata.get("rules", ()):
                rule(key, values[f.name])
    return cls(**values)


def names_of(cls) -> list[str]:
    return [f.name for f in dataclasses.fields(cls)]


def _coerce(kind, value, key: str):
    origin = typing.get_origin(kind)
    args = typing.get_args(kind)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        (inner,) = [arg for arg in args if arg is not type(None)]
        return _coerce(inner, value, key)
    if origin is tuple and len(args) == 2 and args[1] is Ellipsis:  # tuple[X, ...]: a list
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{key}: expected a list, got {value!r}")
        return tuple(_coerce(args[0], item, key) for item in value)
    if origin is tuple:
        if not isinstance(value, list | tuple) or len(value) != len(args):
            raise ConfigError(f"{key}: expected a list of {len(args)} numbers, got {value!r}")
        return tuple(_coerce(arg, item, key) for arg, item in zip(args, value, strict=True))
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {value!r}")
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected an integer, got {value!r}")
        return value
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{key}: expected a number, got {value!r}")
        if value != value or value in (float("inf"), float("-inf")):
            raise ConfigError(f"{key}: expected a finite number, got {value!r}")
        return float(value)
    if kind is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {value!r}")
        return value
    raise TypeError(f"config field {key} has an unsupported type {kind}")


# ---------------------------------------------------------------------------------------------
# Validation: what relates two fields (each field's own range is checked beside it)


def _validate(config: StudioConfig) -> None:
    if config.kind == "sphere_grid" and config.scene.subject != "sphere":
        _fail("scene.subject", config.scene.subject, "kind sphere_grid needs subject sphere")
    grid = config.sampling.sphere_grid
    if grid.x_stop_m < grid.x_start_m:
        _fail("sampling.sphere_grid.x_stop_m", grid.x_stop_m, "must not be below x_start_m")
    if config.splits.thesis_size <= 0:
        _fail("splits", config.splits.counts(), "at least one split must be > 0")
    _validate_right_error(config.camera.right_error)
    _validate_variation(config.scene)
    render = config.render
    if render.only_split is not None and render.only_splits is not None:
        _fail("render.only_splits", list(render.only_splits), "give only_split or only_splits")
    if render.only_fraction is not None and (render.only_split, config.kind) != ("train", "single"):
        _fail("render.only_fraction", render.only_fraction,
              "needs render.only_split: train and kind single (the pairs a train_fraction "
              "draws)")  # fmt: skip


def _validate_variation(scene: SceneConfig) -> None:
    ground, key = scene.ground, "scene.ground.per_sequence"
    if ground.per_sequence.depth_below_m >= ground.depth_below_m:
        _fail(f"{key}.depth_below_m", ground.per_sequence.depth_below_m,
              f"must stay below scene.ground.depth_below_m ({ground.depth_below_m:g})")  # fmt: skip
    sun, key = scene.sun.per_sequence, "scene.sun.per_sequence"
    if abs(scene.sun.elevation_deg) + sun.elevation_deg > 90:
        _fail(f"{key}.elevation_deg", sun.elevation_deg, "would take the sun past the zenith")
    if sun.strength > scene.sun.strength:
        _fail(f"{key}.strength", sun.strength, "must not exceed scene.sun.strength")


def _validate_right_error(error: RightErrorConfig) -> None:
    spread = error.per_sequence
    for name in ("roll_deg", "pitch_deg", "yaw_deg"):
        if abs(getattr(error, name)) + getattr(spread, name) > MAX_RIG_ERROR_DEG:
            _fail(f"camera.right_error.{name}", getattr(error, name),
                  f"with its spread must stay within ±{MAX_RIG_ERROR_DEG:g}°")  # fmt: skip
    if abs(error.baseline_scale - 1.0) + spread.baseline_scale > MAX_BASELINE_ERROR:
        _fail("camera.right_error.baseline_scale", error.baseline_scale,
              f"with its spread must stay within 1 ± {MAX_BASELINE_ERROR:g}")  # fmt: skip


# ---------------------------------------------------------------------------------------------
# Assets and plain forms


def asset_path(value: str, key: str = "asset") -> Path:
    """Resolve an asset named in a config: absolute, else the repo root (an installed package:
    the working folder first), then blend_assets/."""
    path = Path(value).expanduser()
    roots = [REPO_ROOT] if project_files.IN_CHECKOUT else [Path.cwd(), REPO_ROOT]
    candidates = [path] if path.is_absolute() else [*(r / path for r in roots), ASSET_DIR / path]
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    where = " or ".join(str(c) for c in candidates)
    raise ConfigError(f"{key}: asset file not found: {value!r} (looked for {where})")


def check_assets(config: StudioConfig) -> None:
    """Every file the scene will load exists and is what its name says (only for the subject
    and ground actually used): checked before anything is written."""
    from stereo_lightning.studio.asset_check import check_image_file, check_model_file

    scene = config.scene
    checks = []
    if scene.subject == "receiver" and scene.receiver.model != PROCEDURAL:
        checks.append(("scene.receiver.model", scene.receiver.model, check_model_file))
    if scene.ground.enabled and scene.ground.texture != PROCEDURAL:
        checks.append(("scene.ground.texture", scene.ground.texture, check_image_file))
    if scene.ground.enabled:
        for index, name in enumerate(scene.ground.per_sequence.textures):
            key = f"scene.ground.per_sequence.textures[{index}]"
            checks.append((key, name, check_image_file))
    for key, value, check in checks:
        path = asset_path(value, key)
        try:
            check(path)
        except (ValueError, OSError) as error:
            raise ConfigError(f"{key}: {error}") from None


def to_plain(value):
    """Dataclasses -> dicts, tuples -> lists: the JSON/YAML form recorded in the card."""
    if dataclasses.is_dataclass(value):
        return {f.name: to_plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, tuple | list):
        return [to_plain(item) for item in value]
    return value


def first_difference(a: Any, b: Any, prefix: str = "") -> str | None:
    """The first dotted key where two plain config forms differ, or None if they agree."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            found = first_difference(a.get(key), b.get(key), f"{prefix}{key}.")
            if found is not None:
                return found
        return None
    return None if a == b else prefix.rstrip(".")
