"""Every config is read through one bounded reader: a size limit checked before reading, UTF-8
only, no aliases and no duplicate keys; render, degrade, train_degradations and robustness's
sweeps each refuse what it refuses in one line (an InputError naming the file)."""

from __future__ import annotations

import os

import pytest

from stereo_lightning.errors import InputError
from stereo_lightning.studio.plain_yaml import (
    MAX_CONFIG_BYTES,
    ConfigRefused,
    DuplicateKeyRefused,
    read_plain_yaml,
)

DEGRADATION = "degradations:\n  - {kind: jpeg, quality: 50}\n"
SWEEPS = "sweeps:\n  exposure: {parameter: gain, unit: x, none: 1.0, values: [0.5, 0.25]}\n"


def bad_configs(tmp_path, text: str) -> dict:
    """The ways a config once hung, was misread, or ended in a traceback."""
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)  # opening it would wait for a writer for ever
    paths = {"fifo": fifo, "device": "/dev/zero"}
    for name, content in {
        "utf16": text.encode("utf-16"),
        "binary": b"\x00\xff\xfe" * 100,
        "large": b"a: " + b"x" * MAX_CONFIG_BYTES + b"\n",
        "duplicate": (text + text).encode(),
    }.items():
        paths[name] = tmp_path / f"{name}.yaml"
        paths[name].write_bytes(content)
    return paths


MENTIONS = {"fifo": "not a regular file", "device": "not a regular file", "utf16": "UTF-8",
            "binary": "UTF-8", "large": "1 MiB", "duplicate": "duplicate key"}  # fmt: skip


def test_the_reader_refuses_each_before_parsing(tmp_path):
    for name, path in bad_configs(tmp_path, "name: x\nseed: 1\n").items():
        with pytest.raises(ConfigRefused, match=MENTIONS[name]):
            read_plain_yaml(path)
    with pytest.raises(DuplicateKeyRefused, match=r"line 3: duplicate key 'a' \(first on line 1"):
        read_plain_yaml(_written(tmp_path / "nested.yaml", "a: 1\nb: {c: 1, d: 2}\na: 2\n"))
    with pytest.raises(DuplicateKeyRefused, match="'c'"):
        read_plain_yaml(_written(tmp_path / "inner.yaml", "b:\n  c: 1\n  c: 2\n"))
    assert read_plain_yaml(_written(tmp_path / "ok.yaml", "a: 1\nb: {a: 2}\n")) == {
        "a": 1,
        "b": {"a": 2},
    }


def _written(path, text):
    path.write_text(text)
    return path


def test_render_degrade_train_degradations_and_sweeps_refuse_in_one_line(tmp_path):
    from stereo_lightning.data.randomise import load_train_degradations
    from stereo_lightning.pipelines.robustness import load_sweeps
    from stereo_lightning.studio.config import load_config
    from stereo_lightning.studio.degrade import load_degradation_config

    readers = {
        "render": (load_config, "name: x\ncount: 2\n"),
        "degrade": (load_degradation_config, DEGRADATION),
        "train_degradations": (load_train_degradations, DEGRADATION),
        "sweeps": (load_sweeps, SWEEPS),
    }
    for reader, text in readers.values():
        for name, path in bad_configs(tmp_path / reader.__name__, text).items():
            with pytest.raises(InputError, match=MENTIONS[name]) as refused:
                reader(path)
            assert "\n" not in str(refused.value) and str(path) in str(refused.value)
        reader(_written(tmp_path / reader.__name__ / "good.yaml", text))  # the retry reads


@pytest.fixture(autouse=True)
def _folders(tmp_path):
    for name in ("load_config", "load_degradation_config", "load_train_degradations",
                 "load_sweeps"):  # fmt: skip
        (tmp_path / name).mkdir()
