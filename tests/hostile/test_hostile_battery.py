"""The hostile user's battery, run as that user runs it: every command a fresh process, from
the console (``python -m stereo_lightning <job>``, ``python blender/render_sequences.py``).

Each trial is a thing a user did that once ended in a traceback, a wrong result with exit 0,
or code run from a data file. Each must now end with exit status 2 and one line naming the
problem, or (where the input was fine) succeed with the right result; no trial may leave a
marker file behind (the proof that a pickle ran) or destroy what was already written.

Slow (about three minutes: each trial imports torch or bpy afresh), so opt-in:
``make test-hostile``. The default suite tests each behaviour in-process.
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import pytest

from stereo_lightning.testing import write_fake_dataset
from tests.helpers import REPO, payload_checkpoint, pickle_payload, tiny_fit_args

pytestmark = pytest.mark.slow

SMALL = (64, 36)
TINY_RENDER = """name: {name}
seed: 3
count: 2
kind: single
camera: {{hfov_deg: 70.0, resolution: [16, 9]}}
splits: {{train: 1, val: 1, test: 0}}
"""


def python(args, cwd: Path, timeout: float = 240) -> subprocess.CompletedProcess:
    """A fresh process of this interpreter in ``cwd`` (a relative path in a config lands
    there, never in the repository)."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env=env, cwd=cwd)  # fmt: skip


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    return tmp_path_factory.mktemp("hostile")


@pytest.fixture
def job(base):
    """One console job, as ``python -m stereo_lightning <job> …`` run in the battery's folder."""
    return lambda *args, timeout=240: python(["-m", "stereo_lightning", *args], base, timeout)


@pytest.fixture
def render(base):
    script = REPO / "blender" / "render_sequences.py"
    return lambda *args, timeout=240: python([script, *args], base, timeout)


# What Lightning says on every start, before a refusal that needs its Trainer (a run folder
# in use is only known once the Trainer names it).
LIGHTNING_BANNER = ("Seed set to", "GPU available", "TPU available", "HPU available", "💡 Tip")


def refused(result, *mentions: str) -> str:
    """Exit 2, no traceback, and one line saying what is wrong (Lightning's banner aside)."""
    said = (result.stderr + result.stdout).strip()
    assert "Traceback" not in said, said[-3000:]
    assert result.returncode == 2, said[-3000:]
    lines = [
        line for line in result.stderr.strip().splitlines()
        if line.strip() and not line.startswith((*LIGHTNING_BANNER, "usage:", "  "))
    ]  # fmt: skip
    assert len(lines) == 1, result.stderr[-3000:]
    for mention in mentions:
        assert mention.lower() in lines[0].lower(), lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def pairs(base):
    return write_fake_dataset(base / "pairs", name="pairs", size=SMALL)


@pytest.fixture(scope="module")
def run(base, pairs):
    """A real tiny fit, whose run folder the trials then misuse."""
    from tests.tiny_fit import fit_config

    return fit_config(base, {
        "model": {"class_path": "stereo_lightning.tasks.PositionRegressionTask",
                  "init_args": {"arch": "tiny", "input_size": list(SMALL)}},
        "data": {"class_path": "stereo_lightning.data.datamodules.StereoPairDataModule",
                 "init_args": {"root": str(pairs), "batch_size": 4}},
        "trainer": {"max_epochs": 1, "enable_progress_bar": False},
    })  # fmt: skip


@pytest.fixture
def evil(tmp_path, run):
    """A checkpoint with the tiny run's real weights and a command in its pickle."""
    import torch

    marker = tmp_path / "payload-ran"
    weights = torch.load(run["ckpt"], weights_only=True)["state_dict"]
    return payload_checkpoint(tmp_path / "evil.ckpt", marker, weights), marker


# -- 0. code from data files ---------------------------------------------------------------
def test_export_stream_and_every_training_job_refuse_a_payload_checkpoint(job, evil, run, tmp_path):
    path, marker = evil
    trials = [
        ["export", path, tmp_path / "m.onnx"],
        ["stream", path, "--data", run["base"], "--out", tmp_path / "s.parquet"],
    ]
    for subcommand in ("fit", "validate", "test", "predict"):
        trials.append([subcommand, "--config", run["config"], "--ckpt_path", path,
                       "--trainer.logger.init_args.save_dir", tmp_path / "runs"])  # fmt: skip
    for args in trials:
        refused(job(*args))
        assert not marker.exists(), args
    assert not (tmp_path / "m.onnx").exists() and not list(tmp_path.glob("*.partial"))


def test_a_cnn_lstm_refuses_a_payload_as_its_cnn_checkpoint(job, evil, tmp_path):
    path, marker = evil
    sequences = write_fake_dataset(tmp_path / "seqs", name="seqs", kind="sequence", size=SMALL)
    result = job(
        "fit", "--model", "stereo_lightning.tasks.SequenceRegressionTask",
        "--model.init_args.cnn_arch", "tiny", "--model.init_args.input_size", "[64, 36]",
        "--model.init_args.cnn_checkpoint", path,
        "--data", "stereo_lightning.data.datamodules.StereoSequenceDataModule",
        "--data.init_args.root", sequences, "--trainer.max_epochs", "1",
        "--trainer.logger.init_args.save_dir", tmp_path / "runs",
    )  # fmt: skip
    refused(result)
    assert not marker.exists()


def test_the_pair_predictor_and_the_svr_refuse_pickles(job, evil, tmp_path):
    path, marker = evil
    code = (f"from stereo_lightning.models.registry import load_model\n"
            f"load_model({str(path)!r})")  # fmt: skip
    loaded = python(["-c", code], tmp_path)
    assert loaded.returncode != 0 and "never as code" in loaded.stderr and not marker.exists()
    folder = tmp_path / "svr-model"
    folder.mkdir()
    (folder / "model.joblib").write_bytes(pickle_payload(marker))
    refused(job("svr", "predict", "--model", folder / "model.joblib", "--data", tmp_path,
                "--out", tmp_path / "svr.parquet"))  # fmt: skip
    assert not marker.exists()


# -- 1. configs that used to hang, render defaults, or allocate terabytes ------------------
def _alias_bomb(where: str) -> str:
    lines = ["a0: &a0 x"] + [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]" for i in range(1, 9)]
    return "\n".join([*lines, f"{where}: *a8"]) + "\n"


@pytest.mark.parametrize(
    "text, mention",
    [
        (_alias_bomb("name"), "alias"),
        (_alias_bomb("no_such_key"), "alias"),
        ("", "empty"),
        ("# nothing but a comment\n", "empty"),
        ("count: 3\n", "name"),
        ("name: x\ncount: 1000000000000\n", "count"),
        ("name: x\ncamera: {resolution: [100000, 100000]}\n", "resolution"),
        ("name: x\ncamera: {hfov_deg: .nan}\n", "hfov_deg"),
        ("name: x\nno_such_key: 1\n", "no_such_key"),
        ("name: ../../escape\n", "name"),
        ("name: !!python/object/apply:os.system ['touch pwned']\n", ""),
    ],
    ids=["alias-name", "alias-unknown", "empty", "comment-only", "nameless", "count",
         "resolution", "nan", "unknown-key", "traversal", "python-tag"],
)  # fmt: skip
def test_a_bad_render_config_is_refused_before_anything_is_written(render, tmp_path, text, mention):
    config = tmp_path / "bad.yaml"
    config.write_text(text)
    out = tmp_path / "out"
    refused(render("--config", config, "--out", out, timeout=60), mention)
    assert not out.exists() and not (REPO / "pwned").exists()


def _png(width: int, height: int, pixels: bytes, damage_idat: bool = False) -> bytes:
    def chunk(kind: bytes, body: bytes) -> bytes:
        return (
            struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))
        )

    idat = chunk(b"IDAT", zlib.compress(pixels))
    if damage_idat:
        idat = idat[:-5] + bytes([idat[-5] ^ 0xFF]) + idat[-4:]
    header = chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
    return b"\x89PNG\r\n\x1a\n" + header + idat + chunk(b"IEND", b"")


@pytest.mark.parametrize("damage", ["idat-crc", "huge-header", "truncated"])
def test_a_corrupt_ground_image_is_refused_before_anything_is_written(render, tmp_path, damage):
    rows = b"".join(b"\x00" + bytes(range(48)) for _ in range(16))  # 16×16 RGB, filter 0
    content = {
        "idat-crc": _png(16, 16, rows, damage_idat=True),
        "huge-header": _png(60000, 60000, rows),
        "truncated": _png(16, 16, rows)[:60],
    }[damage]
    image = tmp_path / "ground.png"
    image.write_bytes(content)
    config = tmp_path / "ground.yaml"
    config.write_text(
        TINY_RENDER.format(name="ground") + f"scene: {{ground: {{texture: {image}}}}}\n"
    )
    out = tmp_path / "out"
    refused(render("--config", config, "--out", out, timeout=60), "ground.png")
    assert not out.exists()


# -- 2. silently wrong ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def rendered(base):
    """A real render (bpy), small: its card has a digest and its frames SHA-256 records."""
    config = base / "rendered.yaml"
    config.write_text(TINY_RENDER.format(name="rendered").replace("[16, 9]", "[64, 36]")
                      .replace("count: 2", "count: 4").replace("test: 0", "test: 2"))  # fmt: skip
    out = base / "rendered"
    made = python([REPO / "blender" / "render_sequences.py", "--config", config, "--out", out],
                  base, timeout=600)  # fmt: skip
    assert made.returncode == 0, made.stderr[-2000:]
    return out


def _copy(dataset: Path, where: Path) -> Path:
    import shutil

    return Path(shutil.copytree(dataset, where, ignore=shutil.ignore_patterns("cache")))


def swap_first_two_left_images(data: Path) -> None:
    """Exchange two pairs' left images: each file intact, each at the other's place."""
    lefts = sorted((data / "images").rglob("*left*.png"))
    first, second = lefts[0].read_bytes(), lefts[1].read_bytes()
    lefts[0].write_bytes(second)
    lefts[1].write_bytes(first)


def test_swapped_images_are_refused_when_read_for_training(job, rendered, tmp_path):
    data = _copy(rendered, tmp_path / "swapped")
    swap_first_two_left_images(data)
    refused(job(*tiny_fit_args(data, tmp_path / "runs")), "not the file the render wrote")


def test_a_card_edited_after_rendering_is_refused(job, rendered, tmp_path):
    data = _copy(rendered, tmp_path / "edited")
    card = json.loads((data / "dataset.json").read_text())
    card["camera"]["baseline_m"] = 2 * card["camera"]["baseline_m"]
    (data / "dataset.json").write_text(json.dumps(card))
    refused(job("classical", "--data", data, "--out", tmp_path / "c.parquet"), "dataset.json")
    assert not (tmp_path / "c.parquet").exists()


def test_an_ensemble_never_overwrites_its_own_input(job, run, tmp_path):
    predictions = tmp_path / "p.parquet"
    made = job("predict", "--config", run["config"], "--ckpt_path", run["ckpt"],
               "--trainer.logger", "false", "--prediction_writer.output", predictions)  # fmt: skip
    assert made.returncode == 0, made.stderr[-2000:]
    before = predictions.read_bytes()
    refused(job("ensemble", "--predictions", predictions, predictions, "--out", predictions,
                "--overwrite"))  # fmt: skip
    assert predictions.read_bytes() == before


def test_testing_a_run_with_its_own_config_works_and_leaves_the_config_as_it_was(job, run):
    config = run["run_dir"] / "config.yaml"
    before = config.read_bytes()
    result = job("test", "--config", config, "--ckpt_path", run["ckpt"])
    assert result.returncode == 0 and "Traceback" not in result.stderr, result.stderr[-2000:]
    assert config.read_bytes() == before


# -- 3. half-made outputs -------------------------------------------------------------------
def test_a_truncated_source_leaves_no_degraded_folder_and_the_retry_works(job, tmp_path):
    data = write_fake_dataset(tmp_path / "clean", name="clean", size=SMALL)
    image = sorted((data / "images").rglob("*right*.png"))[0]
    whole = image.read_bytes()
    image.write_bytes(whole[: len(whole) // 2])
    degrade_config = sorted((REPO / "configs" / "degrade").glob("*.yaml"))[0]
    out = tmp_path / "degraded"
    refused(job("degrade", "--data", data, "--config", degrade_config, "--out", out))
    assert not out.exists() or not any(out.iterdir())
    image.write_bytes(whole)
    retried = job("degrade", "--data", data, "--config", degrade_config, "--out", out)
    assert retried.returncode == 0, retried.stderr[-2000:]


def test_outputs_under_a_file_are_one_line_and_leave_nothing(job, run, pairs, tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    refused(job("export", run["ckpt"], blocker / "m.onnx"), "a-file")
    refused(job("classical", "--data", pairs, "--out", blocker / "c.parquet"), "a-file")
    data = write_fake_dataset(tmp_path / "clean", name="clean", size=SMALL)
    degrade_config = sorted((REPO / "configs" / "degrade").glob("*.yaml"))[0]
    refused(job("degrade", "--data", data, "--config", degrade_config, "--out", blocker / "d"))
    assert blocker.read_text() == "not a folder"


def test_a_second_fit_into_a_run_folder_in_use_is_refused(job, run):
    lock = run["run_dir"] / ".fit.lock"
    lock.write_text(json.dumps({"host": "elsewhere", "pid": 1, "started": 0}))
    try:
        result = job("fit", "--config", run["config"],
                     "--trainer.logger.init_args.save_dir", run["base"] / "runs",
                     "--trainer.logger.init_args.version", run["run_dir"].name)  # fmt: skip
    finally:
        lock.unlink()
    refused(result, "elsewhere")


def tmpfs(mount: Path, options: str) -> Path:
    """A tmpfs mounted at ``mount`` (made here) with ``options``; the test is skipped where
    this machine cannot mount one. The caller unmounts it."""
    mount.mkdir()
    made = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(mount)],
                          capture_output=True, text=True)  # fmt: skip
    if made.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {made.stderr.strip() or made.returncode}")
    return mount


# -- 4. a full disk, for real (a tmpfs; needs root and mount, as CI's machine has) ----------
@pytest.fixture
def full_disk(tmp_path):
    """An 8 MiB tmpfs, filled but for ``free`` bytes (``fill(free)``); unmounted afterwards
    (the receiver cloud alone is 2.5 MB)."""
    import contextlib

    mount = tmpfs(tmp_path / "disk", "size=8m")

    def fill(free: int) -> Path:
        ballast = mount / "ballast"
        with contextlib.suppress(OSError), ballast.open("wb") as handle:
            handle.write(b"\0" * (os.statvfs(mount).f_bavail * os.statvfs(mount).f_frsize - free))
        return mount

    try:
        yield fill
    finally:
        subprocess.run(["umount", str(mount)], capture_output=True)


def test_degrade_and_export_into_a_full_disk_leave_nothing_and_say_so(
    job, run, full_disk, tmp_path
):
    disk = full_disk(free=16 * 1024)
    data = write_fake_dataset(tmp_path / "clean", name="clean", size=SMALL)
    degrade_config = sorted((REPO / "configs" / "degrade").glob("*.yaml"))[0]
    refused(job("degrade", "--data", data, "--config", degrade_config, "--out", disk / "d"),
            "No space left")  # fmt: skip
    assert not (disk / "d").exists() or not any((disk / "d").iterdir())
    refused(job("export", run["ckpt"], disk / "m.onnx"), "No space left")
    assert sorted(p.name for p in disk.iterdir()) in (["ballast"], ["ballast", "d"])
    retried = job("degrade", "--data", data, "--config", degrade_config, "--out", tmp_path / "d")
    assert retried.returncode == 0, retried.stderr[-2000:]


def test_a_render_that_ran_out_of_disk_resumes_whole_once_there_is_space(
    render, full_disk, tmp_path
):
    disk = full_disk(free=40 * 1024)
    config = tmp_path / "disk.yaml"
    config.write_text(TINY_RENDER.format(name="disk").replace("[16, 9]", "[64, 36]")
                      .replace("count: 2", "count: 6").replace("test: 0", "test: 4"))  # fmt: skip
    out = disk / "data"
    refused(render("--config", config, "--out", out, timeout=600), "No space left", "--resume")
    (disk / "ballast").unlink()  # space again, a few minutes later:
    for temporary in out.glob(".*.tmp-*"):  # (a younger one may be a live shard's)
        os.utime(temporary, (temporary.stat().st_atime - 300, temporary.stat().st_mtime - 300))
    resumed = render("--config", config, "--out", out, "--resume", timeout=600)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert (out / "receiver_points.ply").is_file() and (out / "receiver_points.npy").is_file()
    assert not [p.name for p in out.rglob("*") if ".tmp" in p.name]
    from stereo_lightning.dataset import Dataset

    assert Dataset(out).manifest().num_rows == 6


def test_a_fit_whose_run_folder_fills_up_says_so_in_one_line(job, pairs, full_disk):
    disk = full_disk(free=16 * 1024)
    result = job(*tiny_fit_args(pairs, disk / "runs", epochs=2))
    # The fit had started (its summary and warnings are said): no traceback, from any thread,
    # and its last word is the one line of the rule.
    said = result.stderr + result.stdout
    assert result.returncode == 2 and "Traceback" not in said, said[-3000:]
    last = result.stderr.strip().splitlines()[-1]
    assert last.startswith("error: cannot write") and "No space left" in last, last


# -- 5. the render array, datasets and predictions checked, retries unblocked (issue 39) ---
def test_shards_of_one_plan_started_at_the_same_instant_both_render(base, tmp_path):
    """As a Slurm array starts them: whichever comes first writes the card, the other waits."""
    config = tmp_path / "array.yaml"
    config.write_text(TINY_RENDER.format(name="array"))
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    script = REPO / "blender" / "render_sequences.py"
    for round_ in range(3):
        out = tmp_path / f"round-{round_}"
        shards = [subprocess.Popen([sys.executable, script, "--config", config, "--out", out,
                                    "--shard", f"{i}/2"], cwd=base, env=env, text=True,
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE)
                  for i in range(2)]  # fmt: skip
        said = [shard.communicate(timeout=240)[1] for shard in shards]
        assert [shard.returncode for shard in shards] == [0, 0], said
        from stereo_lightning.dataset import Dataset

        assert Dataset(out).manifest().num_rows == 2


def _rewritten(data: Path, edit) -> Path:
    """The manifest of ``data`` through ``edit`` (a table → table), its shards as they were."""
    from stereo_lightning.dataset.manifest import read_manifest, schema_for
    from stereo_lightning.testing import write_manifest

    shards = len(list((data / "manifest").glob("shard-*.parquet")))
    table = edit(read_manifest(data))
    write_manifest(data, table.cast(schema_for(json.loads((data / "dataset.json").read_text())
                                               ["name"])), shards)  # fmt: skip
    return data


def test_a_dataset_is_checked_before_classical_trusts_it(job, rendered, tmp_path):
    import pyarrow as pa

    def checksums(folder: Path) -> dict:
        return {p: p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}

    from stereo_lightning.dataset.manifest import read_manifest

    # classical reads the test split's images (and checks those): two of them swapped,
    # one a link to the other.
    test = [r["left_path"] for r in read_manifest(rendered).to_pylist() if r["split"] == "test"]
    swapped = _copy(rendered, tmp_path / "swapped")
    first, second = (swapped / test[0]).read_bytes(), (swapped / test[1]).read_bytes()
    (swapped / test[0]).write_bytes(second)
    (swapped / test[1]).write_bytes(first)
    linked = _copy(rendered, tmp_path / "linked")
    (linked / test[0]).unlink()
    (linked / test[0]).symlink_to(rendered / test[1])
    undigested = _copy(rendered, tmp_path / "undigested")
    card = json.loads((undigested / "dataset.json").read_text())
    del card["digest"]
    card["camera"]["baseline_m"] *= 2
    (undigested / "dataset.json").write_text(json.dumps(card))

    def column(table, name, values):
        return table.set_column(table.schema.get_field_index(name), name, pa.array(values))

    nan = _rewritten(
        _copy(rendered, tmp_path / "nan"),
        lambda t: column(t, "x", [float("nan"), *t["x"].to_pylist()[1:]]),
    )
    bogus = _rewritten(
        _copy(rendered, tmp_path / "bogus"),
        lambda t: column(t, "split", ["bogus", *t["split"].to_pylist()[1:]]),
    )
    deleted = _rewritten(_copy(rendered, tmp_path / "deleted"), lambda t: t.slice(1))
    doubled = _copy(rendered, tmp_path / "doubled")
    shard = next((doubled / "manifest").glob("shard-*.parquet"))
    (doubled / "manifest" / "shard-00000-of-00001 (copy).parquet").write_bytes(shard.read_bytes())
    for data, mention in [(swapped, "not the file the render wrote"),
                          (linked, "symbolic link"), (undigested, "has no digest"),
                          (nan, "NaN"), (bogus, "'bogus'"), (deleted, "the card records"),
                          (doubled, "not a shard of this manifest")]:  # fmt: skip
        before = checksums(data)
        out = tmp_path / f"{data.name}.parquet"
        refused(job("classical", "--data", data, "--out", out), mention)
        assert not out.exists() and checksums(data) == before


def test_fit_refuses_swapped_images_whose_frame_records_were_deleted(job, rendered, tmp_path):
    data = _copy(rendered, tmp_path / "unrecorded")
    swap_first_two_left_images(data)
    for records in (data / "images").rglob(".frames.jsonl"):
        records.unlink()
    refused(job(*tiny_fit_args(data, tmp_path / "runs")), "no frame record")


def test_a_training_cache_edited_since_it_was_built_is_rebuilt(job, tmp_path):
    import numpy as np

    data = write_fake_dataset(tmp_path / "cached", name="cached", size=SMALL)
    args = [*tiny_fit_args(data, tmp_path / "runs"), "--trainer.enable_progress_bar", "false"]
    assert job(*args).returncode == 0
    labels = next((data / "cache").glob("train-*/labels.npy"))
    clean = np.load(labels)
    np.save(labels, clean + 7.0)
    again = job(*args)
    assert again.returncode == 0, again.stderr[-2000:]
    np.testing.assert_array_equal(np.load(next((data / "cache").glob("train-*/labels.npy"))),
                                  clean)  # fmt: skip


def test_predictions_short_of_the_split_or_absurd_are_refused(job, pairs, tmp_path):
    import numpy as np
    import pyarrow.parquet as pq

    from stereo_lightning.dataset.manifest import read_manifest
    from stereo_lightning.evaluation.predictions import predictions_table

    test = [r for r in read_manifest(pairs).to_pylist() if r["split"] == "test"]
    true = np.array([[r["x"], r["y"], r["z"]] for r in test])
    ids = [r["sample_id"] for r in test]
    short, absurd = tmp_path / "short.parquet", tmp_path / "absurd.parquet"
    pq.write_table(predictions_table(ids[1:], true[1:], true[1:], "test"), short)
    pq.write_table(predictions_table(ids, np.add(true, [1e300, 0, 0]), true, "test"), absurd)
    out = tmp_path / "report"
    refused(
        job("evaluate", "--data", pairs, "--predictions", short, "--split", "test", "--out", out),
        "1 of the 4 sequences (pairs) of split 'test' have no prediction",
    )
    refused(job("evaluate", "--data", pairs, "--predictions", absurd, "--out", out), "beyond")
    refused(job("classical", "--data", pairs, "--start-from", absurd, "--split", "test",
                "--out", tmp_path / "hybrid.parquet"), "beyond")  # fmt: skip
    assert not out.exists() and not (tmp_path / "hybrid.parquet").exists()


def test_a_resume_right_after_a_kill_9_is_not_told_the_dead_render_runs(base, render, tmp_path):
    import time

    config = tmp_path / "killed.yaml"
    config.write_text(TINY_RENDER.format(name="killed").replace("count: 2", "count: 40")
                      .replace("test: 0", "test: 38"))  # fmt: skip
    out = tmp_path / "killed"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    first = subprocess.Popen([sys.executable, REPO / "blender" / "render_sequences.py",
                              "--config", config, "--out", out], cwd=base, env=env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while not list((out / "images").rglob("*.png")) if (out / "images").is_dir() else True:
            assert time.monotonic() < deadline and first.poll() is None
            time.sleep(0.1)
        first.kill()  # and not reaped yet: a zombie, whose pid still answers
        time.sleep(0.5)
        resumed = render("--config", config, "--out", out, "--resume", timeout=600)
    finally:
        first.wait()
    assert resumed.returncode == 0, resumed.stderr[-2000:]


def test_a_render_that_failed_in_blender_does_not_block_a_retry_under_another_config(
    render, tmp_path
):
    model = tmp_path / "broken.glb"
    model.write_bytes(b"glTF" + struct.pack("<II", 2, 28) + b"\0" * 16)  # a header, no scene
    bad = tmp_path / "bad.yaml"
    bad.write_text(TINY_RENDER.format(name="first") + f"scene: {{receiver: {{model: {model}}}}}\n")
    out = tmp_path / "data"
    failed = render("--config", bad, "--out", out)
    assert failed.returncode != 0
    good = tmp_path / "good.yaml"
    good.write_text(TINY_RENDER.format(name="second"))
    retried = render("--config", good, "--out", out)
    assert retried.returncode == 0, retried.stderr[-2000:]
    assert json.loads((out / "dataset.json").read_text())["name"] == "second"


def test_a_cnn_lstm_run_folder_left_by_a_sanity_check_takes_the_corrected_retry(job, tmp_path):
    """What a CNN-LSTM fit that died in its sanity check leaves: config.yaml, no checkpoint."""
    sequences = write_fake_dataset(tmp_path / "seqs", name="seqs", kind="sequence", size=SMALL)
    args = ["fit", "--model", "stereo_lightning.tasks.SequenceRegressionTask",
            "--model.init_args.cnn_arch", "tiny", "--model.init_args.input_size", "[64, 36]",
            "--model.init_args.variant", "full-train",
            "--data", "stereo_lightning.data.datamodules.StereoSequenceDataModule",
            "--data.init_args.root", sequences, "--trainer.max_epochs", "1",
            "--trainer.logger.init_args.save_dir", tmp_path / "runs",
            "--trainer.logger.init_args.name", "lstm",
            "--trainer.logger.init_args.version", "v"]  # fmt: skip
    run_dir = tmp_path / "runs" / "lstm" / "v"
    run_dir.mkdir(parents=True)
    (run_dir / "config.yaml").write_text("model: {class_path: a.config.that.failed}\n")
    result = job(*args)
    assert result.returncode == 0, result.stderr[-2000:]
    assert (run_dir / "checkpoints" / "last.ckpt").is_file()


def test_a_killed_degrade_leaves_no_hidden_folder_after_the_next_run(job, tmp_path):
    import signal
    import time

    data = write_fake_dataset(tmp_path / "clean", name="clean", size=SMALL)
    degrade_config = sorted((REPO / "configs" / "degrade").glob("*.yaml"))[0]
    out = tmp_path / "dk9"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    killed = subprocess.Popen([sys.executable, "-m", "stereo_lightning", "degrade", "--data",
                               data, "--config", degrade_config, "--out", out], env=env,
                              cwd=tmp_path, stderr=subprocess.DEVNULL)  # fmt: skip
    deadline = time.monotonic() + 120
    while not list(tmp_path.glob(".dk9.tmp-*")):
        assert time.monotonic() < deadline and killed.poll() is None
        time.sleep(0.05)
    killed.send_signal(signal.SIGKILL)
    killed.wait()
    retried = job("degrade", "--data", data, "--config", degrade_config, "--out", out)
    assert retried.returncode == 0, retried.stderr[-2000:]
    assert not list(tmp_path.glob(".dk9.tmp-*"))


def test_a_terminated_reproduce_leaves_no_render_running(tmp_path):
    import signal
    import time

    env = {**os.environ, "PYTHONPATH": str(REPO)}
    reproduce = subprocess.Popen(
        [sys.executable, "-m", "stereo_lightning.pipelines.reproduce", "--scale", "small",
         "--out", tmp_path / "out", "--runs", tmp_path / "runs", "--datasets",
         tmp_path / "datasets", "--workers", "1"],
        cwd=tmp_path, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    children = Path(f"/proc/{reproduce.pid}/task/{reproduce.pid}/children")
    deadline = time.monotonic() + 120
    while not children.read_text().split():
        assert time.monotonic() < deadline and reproduce.poll() is None
        time.sleep(0.1)
    step = int(children.read_text().split()[0])
    reproduce.send_signal(signal.SIGTERM)
    assert reproduce.wait(timeout=60) != 0
    with pytest.raises(ProcessLookupError):
        os.killpg(step, 0)  # the step's whole group gone, none left with PPID 1


def test_one_frame_is_rendered_by_one_process_and_a_huge_count_says_it_is_planning(
    base, render, tmp_path
):
    import time

    config = tmp_path / "count.yaml"
    config.write_text(TINY_RENDER.format(name="count"))
    one = render("--config", config, "--out", tmp_path / "one", "--count", "1", "--workers", "6")
    assert one.returncode == 0, one.stderr[-2000:]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    huge = subprocess.Popen([sys.executable, REPO / "blender" / "render_sequences.py",
                             "--config", config, "--out", tmp_path / "huge",
                             "--count", "10000000"], cwd=base, env=env, text=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)  # fmt: skip
    started = time.monotonic()
    try:
        said = ""
        while "planning" not in said and time.monotonic() - started < 60:
            said += huge.stderr.read(1)
    finally:
        huge.kill()
        huge.wait()
    assert "count: planning" in said


# -- 5. issue 39: what a command is given, it never destroys ------------------------------
def _digests(*paths: Path) -> dict:
    """SHA-256 of every file under each path (a file or a folder)."""
    import hashlib

    files = [f for p in paths for f in ([p] if p.is_file() else sorted(p.rglob("*")))]
    return {f: hashlib.sha256(f.read_bytes()).hexdigest() for f in files if f.is_file()}


def test_no_command_writes_over_its_own_input_a_dataset_or_a_checkpoint(job, run, pairs, tmp_path):
    import shutil

    checkpoint = Path(shutil.copy(run["ckpt"], tmp_path / "C.ckpt"))
    data = _copy(pairs, tmp_path / "D")
    shard = sorted((data / "manifest").glob("*.parquet"))[0]
    start = tmp_path / "S.parquet"
    made = job("classical", "--data", data, "--out", start, "--limit", "2")
    assert made.returncode == 0, made.stderr[-2000:]
    before = _digests(checkpoint, data, start, run["config"])
    predict = ["predict", "--config", run["config"], "--ckpt_path", checkpoint,
               "--trainer.logger", "false", "--prediction_writer.overwrite", "true"]  # fmt: skip
    trials = [
        (["export", checkpoint, checkpoint, "--overwrite"], "is the input"),
        (["stream", checkpoint, "--data", data, "--out", checkpoint, "--overwrite"], "input"),
        ([*predict, "--prediction_writer.output", checkpoint], "is the input"),
        ([*predict, "--prediction_writer.output", run["config"]], "is the input"),
        ([*predict, "--data.init_args.root", data, "--prediction_writer.output", shard],
         "inside the dataset"),
        (["classical", "--data", data, "--out", shard, "--overwrite"], "inside the dataset"),
        (["classical", "--data", data, "--start-from", start, "--out", start, "--overwrite"],
         "is the input"),
        (["evaluate", "--data", data, "--predictions", start, "--out", data, "--overwrite"],
         "inside the dataset"),
    ]  # fmt: skip
    for args, mention in trials:
        refused(job(*args), mention)
    assert _digests(checkpoint, data, start, run["config"]) == before
    retried = job("classical", "--data", data, "--start-from", start, "--limit", "2",
                  "--out", tmp_path / "hybrid.parquet")  # fmt: skip
    assert retried.returncode == 0, retried.stderr[-2000:]


def test_configs_are_bounded_utf8_and_without_duplicate_keys_or_callables(
    job, render, run, pairs, tmp_path
):
    good_render = TINY_RENDER.format(name="bounded")
    configs = {
        "duplicate.yaml": (good_render + "seed: 4\n").encode(),
        "utf16.yaml": good_render.encode("utf-16"),
        "large.yaml": b"name: x\nnote: " + b"x" * (50 << 20) + b"\n",
        "fit-duplicate.yaml": (run["config"].read_text() + "trainer: {max_epochs: 2}\n").encode(),
        "lambda.yaml": run["config"].read_text().replace(
            "trainer:", "trainer:\n  callbacks:\n  - class_path: lightning.pytorch.callbacks."
            "LambdaCallback\n    init_args: {on_fit_start: os.system}", 1).encode(),
    }  # fmt: skip
    for name, content in configs.items():
        (tmp_path / name).write_bytes(content)
    before = _digests(tmp_path, pairs)
    out, runs = tmp_path / "out", tmp_path / "runs"
    degrade_config = sorted((REPO / "configs" / "degrade").glob("*.yaml"))[0]
    fit = ["fit", "--trainer.logger.init_args.save_dir", runs]
    for args, mention in [
        ([render, "duplicate.yaml"], "duplicate key 'seed'"),
        ([render, "utf16.yaml"], "UTF-8"),
        ([render, "large.yaml"], "1 MiB"),
        ([job, "degrade", "--data", pairs, "--out", out, "--config"], "/dev/zero"),
        ([job, "robustness", "--data", pairs, "--out", out, "--work", tmp_path / "w",
          "--sweeps"], "/dev/zero"),
        ([job, *fit, "--config", run["config"], "--data.init_args.train_degradations"],
         "/dev/zero"),
        ([job, *fit, "--config"], "/dev/zero"),
        ([job, *fit, "--config", tmp_path / "large.yaml"], "1 MiB"),
        ([job, *fit, "--config", tmp_path / "fit-duplicate.yaml"], "duplicate key 'trainer'"),
        ([job, *fit, "--config", tmp_path / "lambda.yaml"], "LambdaCallback"),
        ([job, *fit, "--config", run["config"], "--trainer.callbacks",
          "[{class_path: os.system}]"], "os.system"),
    ]:  # fmt: skip
        runner, *rest = args
        if runner is render:
            rest = ["--config", tmp_path / rest[0], "--out", out]
        elif rest[-1] in ("--config", "--sweeps", "--data.init_args.train_degradations"):
            rest = [*rest, "/dev/zero"]
        refused(runner(*rest, timeout=120), mention)
        assert not out.exists() and not runs.exists()
    assert _digests(tmp_path, pairs) == before
    (tmp_path / "duplicate.yaml").write_text(good_render)
    retried = render("--config", tmp_path / "duplicate.yaml", "--out", out)
    assert retried.returncode == 0, retried.stderr[-2000:]
    retried = job("degrade", "--data", pairs, "--config", degrade_config, "--out", tmp_path / "d")
    assert retried.returncode == 0, retried.stderr[-2000:]


_TRIANGLE = {
    "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
    "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
    "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 36}],
    "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                   "min": [0, 0, 0], "max": [10, 8, 0]}],
}  # fmt: skip


def test_a_gltf_receiver_reading_a_file_outside_its_folder_is_refused(render, tmp_path):
    asset = tmp_path / "asset"
    asset.mkdir()
    (asset / "triangle.bin").write_bytes(struct.pack("<9f", 0, 0, 0, 10, 0, 0, 0, 8, 0))
    model = asset / "receiver.gltf"
    config = tmp_path / "gltf.yaml"
    receiver = f"scene: {{receiver: {{model: {model}}}}}\n"
    config.write_text(TINY_RENDER.format(name="gltf") + receiver)
    out = tmp_path / "out"
    for uri in ("../../../../../../etc/passwd", "/etc/passwd", "%2E%2E/%2E%2E/etc/passwd"):
        model.write_text(json.dumps({**_TRIANGLE, "buffers": [{"uri": uri, "byteLength": 36}]}))
        refused(render("--config", config, "--out", out, timeout=60), "uri", "asset")
        assert not out.exists()
    model.write_text(json.dumps({**_TRIANGLE, "buffers": [{"uri": "triangle.bin",
                                                           "byteLength": 36}]}))  # fmt: skip
    retried = render("--config", config, "--out", out, timeout=600)
    assert retried.returncode == 0, retried.stderr[-3000:]


# -- 6. issue 39: several lines or a traceback, now one line -------------------------------
def test_what_ended_in_a_traceback_or_several_lines_is_one_line(job, render, run, tmp_path):
    one = write_fake_dataset(tmp_path / "one", name="one", size=SMALL,
                             splits={"train": 4, "val": 1, "test": 1})  # fmt: skip
    refused(job("fit", "--config", run["config"], "--data.init_args.root", one,
                "--data.init_args.dataset_name", "one",
                "--trainer.logger.init_args.save_dir", tmp_path / "runs"),
            "holds one sample")  # fmt: skip
    refused(job("test", "--config", run["config"], "--ckpt_path", run["ckpt"],
                "--data.init_args.root", one, "--data.init_args.dataset_name", "one",
                "--trainer.logger", "false"), "holds one sample")  # fmt: skip
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    config = tmp_path / "r.yaml"
    config.write_text(TINY_RENDER.format(name="blocked"))
    refused(render("--config", config, "--out", blocker / "data", timeout=60), "a-file")
    assert blocker.read_text() == "not a folder"
    retried = render("--config", config, "--out", tmp_path / "data", timeout=600)
    assert retried.returncode == 0, retried.stderr[-2000:]


def test_payloads_and_raw_pickles_are_one_line_everywhere(job, run, evil, pairs, tmp_path):
    import shutil

    path, marker = evil
    raw = tmp_path / "raw.ckpt"
    raw.write_bytes(pickle_payload(marker))
    # A run folder whose last.ckpt is the payload: resumed with --ckpt_path last, compared,
    # swept for robustness.
    runs = tmp_path / "runs"
    run_dir = runs / "evil" / "v0"
    shutil.copytree(run["run_dir"], run_dir, ignore=shutil.ignore_patterns(".fit.lock"))
    for old in (run_dir / "checkpoints").glob("*.ckpt"):
        old.unlink()
    shutil.copy(path, run_dir / "checkpoints" / "last.ckpt")
    before = _digests(run_dir)
    for args in [
        ["fit", "--config", run["config"], "--ckpt_path", "last",
         "--trainer.logger.init_args.save_dir", runs, "--trainer.logger.init_args.name", "evil",
         "--trainer.logger.init_args.version", "v0", "--trainer.max_epochs", "2"],
        ["compare", "--data", pairs, "--ckpts", run_dir / "checkpoints" / "last.ckpt",
         "--out", tmp_path / "compare"],
        ["robustness", "--data", pairs, "--ckpts", run_dir / "checkpoints" / "last.ckpt",
         "--out", tmp_path / "robustness", "--work", tmp_path / "work"],
        ["export", raw, tmp_path / "m.onnx"],
        ["stream", raw, "--data", pairs, "--out", tmp_path / "s.parquet"],
    ]:  # fmt: skip
        refused(job(*args), "never as code")
        assert not marker.exists()
    assert _digests(run_dir) == before
    assert not (tmp_path / "compare").exists() and not (tmp_path / "robustness").exists()
    retried = job("export", run["ckpt"], tmp_path / "m.onnx")
    assert retried.returncode == 0, retried.stderr[-2000:]


def test_an_edited_svr_model_a_non_finite_label_and_a_truncated_image_are_one_line(job, tmp_path):
    import numpy as np
    import pyarrow as pa

    from stereo_lightning.dataset.manifest import read_manifest, schema_for
    from stereo_lightning.svr import model_file
    from stereo_lightning.svr.pipeline import build_pipeline
    from stereo_lightning.testing import write_manifest

    data = write_fake_dataset(tmp_path / "clean", name="clean", size=SMALL)
    rng = np.random.default_rng(0)
    images = rng.integers(0, 255, size=(12, SMALL[1], SMALL[0], 3), dtype=np.uint8)
    pipeline = build_pipeline(
        {
            "hog__colour": "rgb",
            "hog__cell_size": 8,
            "hog__bins": 5,
            "hog__cells_per_block": 2,
            "reduce__variance": None,
            "model__family": "linear",
        }
    ).fit(images, rng.normal(size=(12, 3)))
    folder = tmp_path / "svr"
    model_file.save(pipeline, {"params": {}, "view": "left", "size": list(SMALL)}, folder)
    params = folder / model_file.PARAMS_FILE
    whole = params.read_text()
    edited = json.loads(whole)
    edited["fitted"]["hog"]["cell_size"] = "eight"
    params.write_text(json.dumps(edited))
    out = tmp_path / "svr.parquet"
    refused(job("svr", "predict", "--model", folder, "--data", data, "--out", out), "edited")
    params.write_text(whole)
    retried = job("svr", "predict", "--model", folder, "--data", data, "--out", out)
    assert retried.returncode == 0, retried.stderr[-2000:]

    infinite = _copy(data, tmp_path / "infinite")
    table = read_manifest(infinite)
    x = table.column("x").to_pylist()
    x[0] = float("inf")
    write_manifest(
        infinite,
        table.set_column(table.schema.get_field_index("x"), "x", pa.array(x, pa.float64())).cast(
            schema_for("clean")
        ),
    )
    refused(job("preview", "--data", infinite, "--out", tmp_path / "preview"), "NaN or infinite")
    assert not (tmp_path / "preview").exists()
    retried = job("preview", "--data", data, "--out", tmp_path / "preview")
    assert retried.returncode == 0, retried.stderr[-2000:]

    first = next(r for r in table.to_pylist() if r["split"] == "test")
    image = data / first["left_path"]
    png = image.read_bytes()
    image.write_bytes(png[:-40])
    # A dataset's image is checked against its frame record before libpng sees it.
    refused(job("classical", "--data", data, "--out", tmp_path / "c.parquet"),
            "not the file the render wrote", first["left_path"])  # fmt: skip
    image.write_bytes(png)
    retried = job("classical", "--data", data, "--out", tmp_path / "c.parquet")
    assert retried.returncode == 0, retried.stderr[-2000:]


def test_predicting_into_a_read_only_folder_is_one_line(job, run, tmp_path):
    mount = tmpfs(tmp_path / "read-only", "size=1m,ro")
    try:
        refused(job("predict", "--config", run["config"], "--ckpt_path", run["ckpt"],
                    "--trainer.logger", "false",
                    "--prediction_writer.output", mount / "p.parquet"), "not writable")  # fmt: skip
    finally:
        subprocess.run(["umount", str(mount)], capture_output=True)
    retried = job(
        "predict",
        "--config",
        run["config"],
        "--ckpt_path",
        run["ckpt"],
        "--trainer.logger",
        "false",
        "--prediction_writer.output",
        tmp_path / "p.parquet",
    )
    assert retried.returncode == 0, retried.stderr[-2000:]
