"""Where the project's own files are: render configs, training recipes, the degradation and
robustness sweeps, blend_assets/ and the dataset card's template.

Run from a checkout, they are the checkout's folders, so an edited config is used at once.
Installed from a wheel, they are the copies it carries under ``stereo_lightning/resources/``
(setup.py maps each folder there), laid out as in the checkout: ``ROOT / "configs/render"``
names the same folder either way.

Standard library only: ``stereo-lightning render`` imports this and must never import torch.
"""

from __future__ import annotations

from collections.abc import Sequence
from importlib import resources
from pathlib import Path

CONFIG_FLAGS = ("--config", "-c")

_BESIDE_PACKAGE = Path(__file__).resolve().parents[1]


def is_checkout(folder: Path) -> bool:
    """A source tree of this project, as opposed to the site-packages a wheel unpacks into."""
    return (folder / "pyproject.toml").is_file() and (folder / "configs").is_dir()


def installed_root() -> Path:
    """Where a wheel put its copies of the project's files."""
    return Path(str(resources.files("stereo_lightning") / "resources"))


IN_CHECKOUT = is_checkout(_BESIDE_PACKAGE)
ROOT = _BESIDE_PACKAGE if IN_CHECKOUT else installed_root()


def project_file(path: Path | str) -> Path:
    """A path the user gave, relative to their working folder as always; only where nothing is
    there does one of the project's own files of that name stand in (``configs/render/x.yaml``
    run from any folder)."""
    given = Path(path)
    if given.is_absolute() or given.exists():
        return given
    own = ROOT / given
    return own if own.exists() else given


def with_project_configs(argv: Sequence[str], flags: Sequence[str] = CONFIG_FLAGS) -> list[str]:
    """``argv`` with each config file (``--config X``, ``--config=X``) looked up by
    :func:`project_file`; every other argument as it was."""
    out = list(argv)
    for i, arg in enumerate(out):
        flag, equals, value = arg.partition("=")
        if equals and flag in flags:
            out[i] = f"{flag}={project_file(value)}"
        elif i > 0 and out[i - 1] in flags and not arg.startswith("-"):
            out[i] = str(project_file(arg))
    return out
