"""Shards of one plan started at the same instant, as a Slurm array starts them: whichever
comes first writes the card under the card lock, the other waits, finds it and goes on. No
Blender: the start-up step is pure Python, and the scene a stand-in that writes tiny PNGs.

The processes are spawned, never forked: a fork after bpy was imported is not safe."""

import importlib.util
import multiprocessing
import os
import random
import sys
import time

import numpy as np
from PIL import Image

from stereo_lightning.dataset import Dataset
from tests.helpers import REPO

ROUNDS = 20
SHARDS = 2
CARD_WRITE_S = 0.05
CONFIG = """name: race
seed: 5
count: 2
kind: single
camera: {hfov_deg: 90.0, resolution: [16, 9]}
splits: {train: 1, test: 1}
scene: {subject: sphere}
"""


class TinyScene:
    blender_version = "fake-1.0"

    def __init__(self, config):
        self.size = config.camera.resolution

    def render_pair(self, position, rotation_deg, *, left, right, **extra):
        for path in (left, right):
            Image.fromarray(np.zeros((self.size[1], self.size[0], 3), np.uint8)).save(path)


def slow_card_writes() -> None:
    """A card written over CARD_WRITE_S instead of a millisecond: the moment another shard
    sees its temporary file and no card yet, which a loaded machine stretches, is hit often."""
    from stereo_lightning.dataset import card

    write = card._write_atomically

    def slowly(path, text):
        temporary = path.with_name(f".{path.name}.tmp-{os.getpid()}")
        temporary.write_text(text)
        time.sleep(CARD_WRITE_S)
        write(path, text)

    card._write_atomically = slowly


def render_shards_in_rounds(shard: int, config: str, base: str, barrier, results) -> None:
    """One shard of every round's dataset, each round released for all shards at once."""
    spec = importlib.util.spec_from_file_location(
        "render_sequences", REPO / "blender" / "render_sequences.py"
    )
    render_sequences = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(render_sequences)
    sys.stderr = open("/dev/null", "w")  # the child's progress bars
    slow_card_writes()
    jitter = random.Random(shard)
    for round_ in range(ROUNDS):
        barrier.wait()
        time.sleep(jitter.uniform(0, 2 * CARD_WRITE_S))  # the other may be writing the card
        argv = ["render_sequences.py", "--config", config, "--out", f"{base}/round-{round_}",
                "--shard", f"{shard}/{SHARDS}"]  # fmt: skip
        code = render_sequences.main(argv, make_scene=lambda config: lambda: TinyScene(config))
        results.put((round_, shard, code))


def test_shards_started_at_the_same_instant_never_refuse_each_other(tmp_path):
    config = tmp_path / "race.yaml"
    config.write_text(CONFIG)
    context = multiprocessing.get_context("spawn")
    barrier, results = context.Barrier(SHARDS), context.Queue()
    shards = [
        context.Process(
            target=render_shards_in_rounds,
            args=(shard, str(config), str(tmp_path), barrier, results),
        )
        for shard in range(SHARDS)
    ]
    for process in shards:
        process.start()
    codes = [results.get(timeout=120) for _ in range(ROUNDS * SHARDS)]
    for process in shards:
        process.join(timeout=30)
    assert [code for code in codes if code[2] != 0] == []
    for round_ in range(ROUNDS):
        data = Dataset(tmp_path / f"round-{round_}")
        assert len(data.manifest(["sample_id"])) == 2  # every frame, each once, card intact
        assert not list(data.root.glob(".render-*.lock"))
