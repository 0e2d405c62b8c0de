"""The render command line's logic with a fake scene (no Blender): checks, resume, shards.

The real scene is exercised through a subprocess in test_render_cli_blender.py."""

import importlib.util

import numpy as np
import pytest
from PIL import Image

from stereo_lightning.dataset import Dataset
from stereo_lightning.dataset.manifest import read_manifest
from stereo_lightning.studio.config import load_config
from stereo_lightning.studio.plan import build_plan
from tests.helpers import REPO, run_python

_spec = importlib.util.spec_from_file_location(
    "render_sequences", REPO / "blender" / "render_sequences.py"
)
render_sequences = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(render_sequences)

CONFIG = """name: cli-test
seed: 3
count: 6
kind: single
camera: {hfov_deg: 90.0, resolution: [16, 9]}
splits: {train: 4, val: 1, test: 1}
"""


class Killed(BaseException):
    """Stands for SIGKILL: nothing after it runs, no except clause sees it."""


class FakeScene:
    """Writes a tiny PNG whose pixels encode the pose, like a deterministic renderer."""

    blender_version = "fake-1.0"
    calls = 0
    die_after = None  # die while writing the (die_after + 1)-th pair

    def __init__(self, config):
        self.size = config.camera.resolution

    def render_pair(self, position, rotation_deg, *, left, right, **extra):
        if FakeScene.die_after is not None and FakeScene.calls >= FakeScene.die_after:
            left.write_bytes(b"\x89PNG half")  # a truncated temporary file left behind
            raise Killed
        FakeScene.calls += 1
        for path, sign in ((left, 1), (right, -1)):
            value = np.uint8(int(abs(sign * position[1] * 10)) % 256)
            Image.fromarray(np.full((self.size[1], self.size[0], 3), value)).save(path)
        for name, path in extra.items():
            assert path is None or name in ("right_error", "scene_draw", "receiver_family")


@pytest.fixture
def config_path(tmp_path):
    FakeScene.calls, FakeScene.die_after = 0, None
    path = tmp_path / "cli.yaml"
    path.write_text(CONFIG)
    return path


def render(*args, scene=FakeScene):
    return render_sequences.main(
        ["render_sequences.py", *map(str, args)], make_scene=lambda config: lambda: scene(config)
    )


def one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0, err
    return err


def snapshot(root):
    return {
        p: (p.stat().st_mtime_ns, p.read_bytes()) for p in sorted(root.rglob("*")) if p.is_file()
    }


def test_render_writes_card_images_and_manifest(tmp_path, config_path):
    out = tmp_path / "data"
    assert render("--config", config_path, "--out", out) == 0
    plan = build_plan(load_config(config_path))
    manifest = read_manifest(out, "cli-test")
    assert manifest.to_pylist() == plan.to_pylist()
    for row in manifest.to_pylist():
        assert Image.open(out / row["left_path"]).size == (16, 9)
    card = Dataset(out).card()
    assert card["blender_version"] == "fake-1.0" and card["seed"] == 3
    assert card["splits"]["train"]["sequences"] == 4
    assert "stereo rig" in card["intended_use"]
    config = load_config(config_path)
    ground = "one ground texture" if config.scene.ground.enabled else "no ground"
    assert any(note.startswith(ground) for note in card["limitations"])
    assert any("calibration error" in note for note in card["limitations"])
    assert not list(out.rglob(".tmp-*"))


def test_existing_dataset_needs_resume_and_resume_renders_nothing(tmp_path, config_path, capsys):
    out = tmp_path / "data"
    render("--config", config_path, "--out", out)
    before = snapshot(out)
    capsys.readouterr()
    assert render("--config", config_path, "--out", out) == 2
    assert "--resume" in one_line_error(capsys)
    FakeScene.calls = 0
    assert render("--config", config_path, "--out", out, "--resume") == 0
    assert FakeScene.calls == 0
    after = snapshot(out)
    manifest = out / "manifest" / "shard-00000-of-00001.parquet"
    assert {p: v for p, v in after.items() if p != manifest and p.name != "dataset.json"} == {
        p: v for p, v in before.items() if p != manifest and p.name != "dataset.json"
    }


def test_resume_after_a_kill_renders_only_what_is_missing(tmp_path, config_path):
    out = tmp_path / "data"
    FakeScene.die_after = 3
    with pytest.raises(Killed):
        render("--config", config_path, "--out", out)
    assert not (out / "manifest").exists()  # no manifest until every frame is there
    assert list(out.rglob(".tmp-*"))  # the half-written temporary file
    done = {p: p.stat().st_mtime_ns for p in out.rglob("*.png") if not p.name.startswith(".")}
    assert len(done) == 6  # three complete pairs, no truncated final file
    FakeScene.die_after, FakeScene.calls = None, 0
    assert render("--config", config_path, "--out", out, "--resume") == 0
    assert FakeScene.calls == 3
    assert all(p.stat().st_mtime_ns == t for p, t in done.items())
    ids = read_manifest(out, "cli-test").column("sample_id").to_pylist()
    assert ids == list(range(6))
    assert not list(out.rglob(".tmp-*"))
    for path in out.rglob("*.png"):
        Image.open(path).load()


def test_shards_fill_one_dataset_and_agree_with_one_run(tmp_path, config_path, capsys):
    whole, sharded = tmp_path / "whole", tmp_path / "sharded"
    render("--config", config_path, "--out", whole)
    assert render("--config", config_path, "--out", sharded, "--shard", "1/2") == 0
    assert render("--config", config_path, "--out", sharded, "--shard", "0/2") == 0
    assert sorted(p.name for p in (sharded / "manifest").iterdir()) == [
        "shard-00000-of-00002.parquet",
        "shard-00001-of-00002.parquet",
    ]
    assert read_manifest(sharded, "cli-test").equals(read_manifest(whole, "cli-test"))
    for path in (whole / "images").rglob("*.png"):
        assert path.read_bytes() == (sharded / path.relative_to(whole)).read_bytes()
    capsys.readouterr()
    assert render("--config", config_path, "--out", sharded, "--shard", "0/2") == 2
    assert "--resume" in one_line_error(capsys)
    assert render("--config", config_path, "--out", sharded, "--shard", "0/3", "--resume") == 2
    assert "2 shards" in one_line_error(capsys)


def test_a_folder_of_another_dataset_is_refused_untouched(tmp_path, config_path, capsys):
    out = tmp_path / "data"
    render("--config", config_path, "--out", out)
    before = snapshot(out)
    other = tmp_path / "other.yaml"
    for text, expected in (
        (CONFIG.replace("seed: 3", "seed: 4"), "seed"),
        (CONFIG.replace("count: 6", "count: 7"), "count"),
        (CONFIG.replace("name: cli-test", "name: cli-other"), "cli-other"),
    ):
        other.write_text(text)
        capsys.readouterr()
        assert render("--config", other, "--out", out, "--resume") == 2
        message = one_line_error(capsys)
        assert expected in message and str(out) in message
    capsys.readouterr()
    assert render("--config", config_path, "--out", out, "--seed", "9", "--resume") == 2
    assert "seed" in one_line_error(capsys)
    assert snapshot(out) == before


def test_a_non_empty_folder_without_a_card_is_refused(tmp_path, config_path, capsys):
    out = tmp_path / "data"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert render("--config", config_path, "--out", out) == 2
    assert "dataset.json" in one_line_error(capsys)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--shard", "2/2"], "--shard"),
        (["--shard", "x"], "--shard"),
        (["--workers", "0"], "--workers"),
        (["--resolution", "big"], "camera.resolution"),
        (["--engine", "eevee"], "render.engine"),
        (["--count", "0"], "count"),
        (["--count", "many"], "--count"),
        (["--bogus"], "--bogus"),
    ],
)
def test_bad_options_exit_2_with_one_line(tmp_path, config_path, capsys, args, expected):
    out = tmp_path / "data"
    try:
        code = render("--config", config_path, "--out", out, *args)
    except SystemExit as exit_:  # argparse's own refusals
        code = exit_.code
    assert code == 2
    assert expected in one_line_error(capsys)
    assert not out.exists()


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (lambda t: t + "colour: red\n", "colour: unknown config key"),
        (lambda t: t.replace("hfov_deg: 90.0", "hfov_deg: 190.0"), "camera.hfov_deg"),
        (lambda t: t + "sampling: {x_range_m: [20, 12]}\n", "sampling.x_range_m"),
        (lambda t: t + "scene: {receiver: {model: gone.glb}}\n", "scene.receiver.model"),
    ],
)
def test_bad_configs_exit_2_through_the_real_command(tmp_path, config_path, edit, expected):
    config_path.write_text(edit(CONFIG))
    out = tmp_path / "data"
    result = run_python(
        [
            str(REPO / "blender/render_sequences.py"),
            "--config",
            str(config_path),
            "--out",
            str(out),
        ],
        timeout=60,
    )
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0], result.stderr
    assert not out.exists()


def test_a_config_without_seed_records_the_drawn_seed_and_resume_keeps_it(tmp_path, config_path):
    config_path.write_text(CONFIG.replace("seed: 3\n", ""))
    out = tmp_path / "data"
    FakeScene.die_after = 2
    with pytest.raises(Killed):
        render("--config", config_path, "--out", out)
    seed = Dataset(out).card()["seed"]
    assert isinstance(seed, int)
    FakeScene.die_after = None
    assert render("--config", config_path, "--out", out, "--resume") == 0
    assert Dataset(out).card()["seed"] == seed
    assert render("--config", config_path, "--out", tmp_path / "zero", "--seed", "0") == 0
    assert Dataset(tmp_path / "zero").card()["seed"] == 0  # 0 is a seed, not "draw one"


HELP_WITHOUT_BPY = """
import runpy, sys
sys.argv = ["render_sequences.py", "--help"]
try:
    runpy.run_path(sys.argv_path, run_name="__main__")
except SystemExit as exit_:
    print("exit", exit_.code, "bpy" in sys.modules)
"""


def test_help_works_without_importing_bpy():
    script = str(REPO / "blender/render_sequences.py")
    result = run_python(HELP_WITHOUT_BPY.replace("sys.argv_path", repr(script)), timeout=60)
    assert result.returncode == 0, result.stderr
    for option in (
        "--config",
        "--out",
        "--count",
        "--seed",
        "--resolution",
        "--engine",
        "--shard",
        "--workers",
        "--resume",
    ):
        assert option in result.stdout
    assert "--progress-fd" not in result.stdout
    assert result.stdout.strip().endswith("exit 0 False")


def test_a_truncated_or_emptied_frame_is_rendered_again_on_resume(tmp_path, config_path):
    out = tmp_path / "data"
    assert render("--config", config_path, "--out", out) == 0
    pngs = sorted(p for p in out.rglob("*.png"))
    whole = {p: p.read_bytes() for p in pngs}
    pngs[0].write_bytes(whole[pngs[0]][: len(whole[pngs[0]]) // 2])  # cut short
    pngs[3].write_bytes(b"")  # what a full disk leaves
    FakeScene.calls = 0
    assert render("--config", config_path, "--out", out, "--resume") == 0
    assert FakeScene.calls == 2  # exactly the two broken frames
    assert all(p.read_bytes() == whole[p] for p in pngs)


def test_frames_without_records_are_checked_and_adopted(tmp_path, config_path):
    from stereo_lightning.dataset.frame_records import RECORDS_NAME

    out = tmp_path / "data"
    assert render("--config", config_path, "--out", out) == 0
    for records in out.rglob(RECORDS_NAME):  # as rendered before records existed
        records.unlink()
    broken = sorted(out.rglob("*-right.png"))[1]
    broken.write_bytes(broken.read_bytes()[:-4])  # no IEND: truncated
    FakeScene.calls = 0
    assert render("--config", config_path, "--out", out, "--resume") == 0
    assert FakeScene.calls == 1
    assert len(list(out.rglob(RECORDS_NAME))) == 6


class EmptyFileScene(FakeScene):
    """A renderer on a full disk that does not notice: zero-byte files."""

    def render_pair(self, position, rotation_deg, *, left, right, **extra):
        left.write_bytes(b"")
        right.write_bytes(b"")


class NoSpaceScene(FakeScene):
    def render_pair(self, position, rotation_deg, *, left, right, **extra):
        raise OSError(28, "No space left on device", str(left))


@pytest.mark.parametrize("scene", [EmptyFileScene, NoSpaceScene], ids=["silent", "reported"])
def test_a_full_disk_ends_with_one_line_naming_the_folder(
    tmp_path, config_path, capsys, monkeypatch, scene
):
    import shutil
    from collections import namedtuple

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda path: usage(1 << 30, 1 << 30, 0))
    out = tmp_path / "data"
    capsys.readouterr()
    assert render("--config", config_path, "--out", out, scene=scene) == 2  # the user's to fix
    lines = capsys.readouterr().err.strip().splitlines()  # the progress bar, then the error
    err = lines[-1]
    assert not any("Traceback" in line for line in lines)
    assert "cannot write into" in err and str(out / "images") in err
    assert "no space left" in err.lower()
    assert not [p for p in out.rglob("*.png") if not p.name.startswith(".tmp-")]
    assert not (out / "manifest").exists()


def test_a_second_render_into_a_locked_folder_is_refused_and_a_stale_lock_is_taken(
    tmp_path, config_path, capsys
):
    import json
    import os
    import signal
    import socket
    import subprocess
    import sys

    from stereo_lightning.dataset.lock import lock_path
    from tests.helpers import until, wait_until_zombie

    out = tmp_path / "data"
    out.mkdir()
    lock = lock_path(out, (0, 1))
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time\nfrom stereo_lightning.dataset.lock import "
         f"RenderLock\nRenderLock({str(out)!r}, (0, 1)).acquire()\nprint('held', flush=True)\n"
         "time.sleep(60)"],
        stdout=subprocess.PIPE, text=True, cwd=REPO,
    )  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "held"
        capsys.readouterr()
        assert render("--config", config_path, "--out", out) == 2
        assert f"being rendered by process {holder.pid}" in one_line_error(capsys)
        assert not (out / "dataset.json").exists()
        # Killed, and not yet reaped (a zombie answers kill(pid, 0)): the kernel has dropped
        # its lock all the same, so the render takes it over at once.
        os.kill(holder.pid, signal.SIGKILL)
        wait_until_zombie(holder.pid)  # the kill is delivered, not yet reaped
        until(lambda: render("--config", config_path, "--out", out) == 0)
    finally:
        holder.kill()
        holder.wait()
    assert not lock.exists()  # released at the end

    # A lock left by a process of another host is not taken: it may be alive there.
    out = tmp_path / "elsewhere"
    out.mkdir()
    lock = lock_path(out, (0, 1))
    lock.write_text(json.dumps({"host": socket.gethostname() + "-other", "pid": 1, "started": 0}))
    capsys.readouterr()
    assert render("--config", config_path, "--out", out) == 2
    assert "on " + socket.gethostname() + "-other" in one_line_error(capsys)


@pytest.mark.parametrize(
    ("key", "filename", "content", "match"),
    [
        ("ground: {enabled: true, texture: TEXTURE}", "fake.png", b"not an image", "not a PNG"),
        ("receiver: {model: TEXTURE}", "notes.obj", b"hello\n", "needs vertices and faces"),
        ("receiver: {model: TEXTURE}", "out.gltf",
         b'{"meshes": [{}], "buffers": [{"uri": "../../../../../../etc/passwd"}]}',
         "leaves the asset's folder"),
    ],
)  # fmt: skip
def test_a_bad_user_asset_is_refused_before_anything_is_written(
    tmp_path, config_path, capsys, key, filename, content, match
):
    asset = tmp_path / filename
    asset.write_bytes(content)
    config_path.write_text(
        CONFIG + "scene:\n  subject: receiver\n  " + key.replace("TEXTURE", str(asset)) + "\n"
    )
    out = tmp_path / "data"
    capsys.readouterr()
    assert render("--config", config_path, "--out", out) == 2
    err = one_line_error(capsys)
    assert match in err and ("scene.ground.texture" in err or "scene.receiver.model" in err)
    assert not out.exists()


def test_a_python_without_the_projects_packages_gets_one_line(tmp_path, config_path):
    """What Blender's own Python says before `make blender-deps`: no traceback."""
    blocker = tmp_path / "sitecustomize.py"  # make pyarrow unimportable in the child
    blocker.write_text(
        "import sys\nclass Block:\n    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] == 'pyarrow':\n"
        "            raise ModuleNotFoundError(\"No module named 'pyarrow'\", name='pyarrow')\n"
        "sys.meta_path.insert(0, Block())\n"
    )
    import os
    import subprocess
    import sys

    env = {**os.environ, "PYTHONPATH": f"{tmp_path}{os.pathsep}{REPO}"}
    result = subprocess.run(
        [sys.executable, str(REPO / "blender" / "render_sequences.py"), "--config",
         str(config_path), "--out", str(tmp_path / "data")],
        capture_output=True, text=True, env=env,
    )  # fmt: skip
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "has no module 'pyarrow'" in lines[0], result.stderr
    assert not (tmp_path / "data").exists()


def test_a_folder_holding_only_a_git_repository_is_not_written_into(tmp_path, config_path, capsys):
    out = tmp_path / "data"
    (out / ".git").mkdir(parents=True)
    capsys.readouterr()
    assert render("--config", config_path, "--out", out) == 2
    assert "is not empty" in one_line_error(capsys)
    assert sorted(p.name for p in out.iterdir()) == [".git"]


def test_resume_of_a_complete_dataset_writes_nothing(tmp_path, config_path):
    out = tmp_path / "data"
    assert render("--config", config_path, "--out", out) == 0
    before = snapshot(out)
    assert render("--config", config_path, "--out", out, "--resume") == 0
    assert snapshot(out) == before  # not even the manifest or the card


def test_a_truncated_manifest_shard_is_rewritten_on_resume(tmp_path, config_path):
    out = tmp_path / "data"
    assert render("--config", config_path, "--out", out) == 0
    shard = next((out / "manifest").glob("shard-*.parquet"))
    whole = shard.read_bytes()
    shard.write_bytes(whole[:50])
    FakeScene.calls = 0
    assert render("--config", config_path, "--out", out, "--resume") == 0
    assert FakeScene.calls == 0 and shard.read_bytes() == whole


def test_read_only_storage_refuses_a_new_render_and_accepts_a_complete_one(
    tmp_path, config_path, capsys, monkeypatch
):
    import errno

    from stereo_lightning.dataset import lock as render_lock

    out = tmp_path / "data"
    assert render("--config", config_path, "--out", out) == 0
    before = snapshot(out)

    def read_only(self):
        raise OSError(errno.EROFS, "Read-only file system", str(self.path))

    monkeypatch.setattr(render_lock.RenderLock, "acquire", read_only)
    assert render("--config", config_path, "--out", out, "--resume") == 0  # nothing to do
    assert snapshot(out) == before
    capsys.readouterr()
    assert render("--config", config_path, "--out", tmp_path / "fresh") == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith(
        f"render_sequences: cannot write into {tmp_path / 'fresh'}: Read-only file system"
    )


def test_a_card_left_without_blender_version_gets_it_on_resume(tmp_path, config_path):
    import json

    out = tmp_path / "data"
    assert render("--config", config_path, "--out", out) == 0
    from stereo_lightning.dataset.card import write_card

    card = json.loads((out / "dataset.json").read_text())
    card["blender_version"] = None  # killed after the frames, before the card was finished
    write_card(out, card)  # as the render wrote it at its start
    FakeScene.calls = 0
    assert render("--config", config_path, "--out", out, "--resume") == 0
    assert FakeScene.calls == 0  # nothing rendered, so no scene to ask
    version = json.loads((out / "dataset.json").read_text())["blender_version"]
    assert version and version[0].isdigit()  # from the bpy this interpreter has


def test_a_resume_writes_the_cloud_a_full_disk_left_out(tmp_path, config_path):
    out = tmp_path / "data"
    assert render("--config", config_path, "--out", out) == 0
    cloud = out / "receiver_points.ply"
    whole = cloud.read_bytes()
    cloud.unlink()
    import os
    import time

    stale, fresh = out / ".receiver_points.ply.tmp-123", out / ".receiver_points.ply.tmp-456"
    stale.write_text("half")
    os.utime(stale, (time.time() - 3600,) * 2)  # a killed writer's, an hour ago
    fresh.write_text("another shard writing now")
    assert render("--config", config_path, "--out", out, "--resume") == 0
    assert cloud.read_bytes() == whole and not stale.exists() and fresh.exists()


def test_a_failed_first_attempt_without_frames_is_replaced_by_the_corrected_config(
    tmp_path, config_path
):
    class CannotAllocate(FakeScene):
        def render_pair(self, *args, **kwargs):
            raise RuntimeError("Failed to allocate GPU buffers")

    out = tmp_path / "data"
    too_big = tmp_path / "too-big.yaml"
    too_big.write_text(CONFIG.replace("[16, 9]", "[32, 18]"))
    assert render("--config", too_big, "--out", out, scene=CannotAllocate) != 0
    assert (out / "dataset.json").exists() and not list(out.rglob("*.png"))
    assert render("--config", config_path, "--out", out) == 0  # not "a different dataset"
    assert Dataset(out).card()["camera"]["resolution"] == [16, 9]


def test_a_failed_first_attempt_is_replaced_under_another_name_but_not_while_it_runs(
    tmp_path, config_path, capsys
):
    import json
    import os
    import socket

    from stereo_lightning.dataset.lock import lock_path

    class BadModel(FakeScene):  # what Blender says of a .glb it cannot read
        def __init__(self, config):
            raise RuntimeError("glTF import failed: invalid buffer")

    out = tmp_path / "data"
    assert render("--config", config_path, "--out", out, scene=BadModel) != 0
    assert {"dataset.json", "README.md"} <= {p.name for p in out.iterdir()}
    renamed = tmp_path / "renamed.yaml"
    renamed.write_text(CONFIG.replace("name: cli-test", "name: other"))
    # While another render of that dataset runs (its lock held by a live process), its
    # card is not pulled from under it, even with no frame finished yet.
    held = lock_path(out, (0, 1))
    held.write_text(json.dumps({"host": socket.gethostname(), "pid": os.getppid()}))
    capsys.readouterr()
    assert render("--config", renamed, "--out", out) == 2
    assert "holds dataset 'cli-test', not 'other'" in one_line_error(capsys)
    held.unlink()
    assert render("--config", renamed, "--out", out) == 0  # not "holds dataset 'cli-test'"
    assert Dataset(out).card()["name"] == "other"


def test_workers_are_capped_at_the_sequences_to_render(tmp_path, config_path, monkeypatch):
    from blender import render_job

    monkeypatch.setattr(render_job, "_run_workers", lambda *a: pytest.fail("started workers"))
    out = tmp_path / "data"
    assert render("--config", config_path, "--out", out, "--count", "1", "--workers", "6") == 0
    assert FakeScene.calls == 1  # rendered here: one frame needs no six processes


def test_a_long_plan_shows_its_progress(tmp_path, config_path, monkeypatch, capsys):
    from blender import render_job

    monkeypatch.setattr(render_job, "PLAN_PROGRESS_FROM", 2)  # a count of millions, in small
    capsys.readouterr()
    assert render("--config", config_path, "--out", tmp_path / "data") == 0
    assert "cli-test: planning" in capsys.readouterr().err


def test_an_out_below_a_file_is_one_line_and_the_file_is_kept(tmp_path, config_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    capsys.readouterr()
    assert render("--config", config_path, "--out", blocker / "data") == 2
    assert "a-file is a file, not a folder" in one_line_error(capsys)
    assert blocker.read_text() == "not a folder"
    assert render("--config", config_path, "--out", tmp_path / "data") == 0  # the retry
