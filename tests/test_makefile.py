"""The Makefile: every variable declared and listed by `make help`, recipes that leave their
logic to scripts/bench.py and scripts/train_recipe.py, and those two scripts' choices."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests.helpers import REPO, load_script

bench = load_script("scripts/bench.py")
train_recipe = load_script("scripts/train_recipe.py")

MAKEFILE = (REPO / "Makefile").read_text()
MAKE_OWN = {"MAKE", "MAKEFILE_LIST"}


def make(*args: str) -> subprocess.CompletedProcess:
    # Not the variables of a `make test` this runs under: they would override the defaults.
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MAKELEVEL", "MFLAGS")}
    return subprocess.run(["make", "--no-print-directory", *args], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=60)  # fmt: skip


def test_every_variable_a_recipe_reads_is_declared_and_in_the_help():
    used = set(re.findall(r"\$\(([A-Z_]+)\)", MAKEFILE)) - MAKE_OWN
    declared = set(re.findall(r"^([A-Z_]+) [:?]?=", MAKEFILE, re.M)) - {"SHELL"}
    assert used - declared == set(), "used but not declared"
    listed = set(re.findall(r"^  ([A-Z_]+) ", make("help").stdout, re.M))
    assert declared - listed == set(), "declared but not in make help"


def test_no_recipe_is_more_than_a_few_lines():
    long = [name for name, body in re.findall(r"^([a-z-]+):.*\n((?:\t.*\n)+)", MAKEFILE, re.M)
            if body.count("\n") > 4]  # fmt: skip
    assert long == []


@pytest.mark.parametrize(
    ("args", "data"), [((), "datasets/sphere"), (("DATA=datasets/x",), "datasets/x")]
)
def test_train_svr_fits_the_sphere_set_unless_told(args, data):
    dry = make("-n", "train-svr", *args).stdout
    assert f"--data {data} --out runs/svr/{Path(data).name}" in dry


def test_a_missing_recipe_or_dataset_is_one_line_and_exit_2(tmp_path, capsys):
    data = ["--data", str(tmp_path)]
    assert train_recipe.main(["train-cnn", "--recipe", "nope", "--named-by", "ARCH", *data]) == 2
    assert capsys.readouterr().err == (
        "train-cnn: no configs/train/model/nope.yaml; ARCH names a recipe in configs/train/model/"
        " (or pass CONFIG=path)\n"
    )
    recipe = tmp_path / "recipe.yaml"
    recipe.write_text("model: {}\n")
    argv = ["train-rnn", "--recipe", "x", "--named-by", "VARIANT", "--config", str(recipe), *data]
    assert train_recipe.main(argv) == 2
    assert capsys.readouterr().err == (
        f"train-rnn: {tmp_path} holds no dataset; render it first (make render DATASET=…)\n"
    )


def test_the_fit_gets_the_recipe_the_data_the_cnn_and_the_extra_arguments(tmp_path, monkeypatch):
    (tmp_path / "dataset.json").write_text("{}")
    ran = []
    monkeypatch.setattr(train_recipe.subprocess, "call", lambda command: ran.append(command) or 0)
    named = ["--recipe", "transfer-train", "--named-by", "VARIANT", "--config", ""]
    data = ["--data", str(tmp_path), "--cnn-checkpoint", "c.ckpt"]
    assert train_recipe.main(["train-rnn", *named, *data, "--", "--trainer.max_epochs", "2"]) == 0
    fit = [sys.executable, "-m", "stereo_lightning", "fit"]
    fit += ["--config", "configs/train/model/transfer-train.yaml"]
    fit += ["--data.init_args.root", str(tmp_path), "--model.init_args.cnn_checkpoint", "c.ckpt"]
    assert ran == [[*fit, "--trainer.max_epochs", "2"]]


def _checkpoint(root: Path, run: str) -> Path:
    path = root / "runs/keypoints" / run / "run/checkpoints/best_epoch=3.ckpt"
    path.parent.mkdir(parents=True)
    path.touch()
    return path.relative_to(root)


def test_the_hybrid_starts_from_the_whole_split_network_where_there_is_one(tmp_path):
    assert bench.keypoint_network(tmp_path) == (None, None)
    quarter = _checkpoint(tmp_path, "keypoint-train0.2500")
    predictions = tmp_path / "reports/keypoints/train0.25/predictions/keypoint-train0.2500.parquet"
    predictions.parent.mkdir(parents=True)
    predictions.touch()
    assert bench.keypoint_network(tmp_path) == (quarter, predictions.relative_to(tmp_path))
    whole = _checkpoint(tmp_path, "keypoint-train1.0000")
    assert bench.keypoint_network(tmp_path) == (whole, None)  # its own predictions or none


def test_bench_skips_what_needs_another_job_and_stops_at_the_first_failure(tmp_path, capsys):
    steps = bench.steps(tmp_path)
    skipped = [step for step in steps if isinstance(step, str)]
    assert [s.split(":")[0] for s in skipped] == [
        "the live hybrid", "the live estimator's profile", "the bf16 accuracy check",
        "the robustness timing",
    ]  # fmt: skip
    commands = [step for step in steps if not isinstance(step, str)]
    renders = [i for i, c in enumerate(commands) if "render" in c]
    classical = next(i for i, c in enumerate(commands) if "scripts/bench_classical.py" in c)
    assert len(renders) == 2 and max(renders) < classical
    assert bench.environment(commands[2])["OMP_WAIT_POLICY"] == "ACTIVE"

    ran = []

    def run(command, cwd, env):
        ran.append(command)
        return 3 if len(ran) == 2 else 0

    assert bench.main(run) == 3 and len(ran) == 2


def test_bench_profiles_the_shipped_estimator_on_each_rendered_640_set(tmp_path):
    (tmp_path / bench.SHIPPED).parent.mkdir(parents=True)
    (tmp_path / bench.SHIPPED).write_bytes(b"")
    pairs, sequences = bench.PROFILED_SETS
    (tmp_path / pairs).mkdir(parents=True)
    (tmp_path / pairs / "dataset.json").write_text("{}")
    found = bench.profile_steps(tmp_path)
    assert found[0][1:4] == ["scripts/profile_hybrid.py", "--data", str(pairs)]
    assert found[1] == (f"the live estimator's profile on {sequences.name}: "
                        f"make render DATASET={sequences.name}")  # fmt: skip
