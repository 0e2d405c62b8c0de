"""The render command line with the real Blender scene, through subprocesses (tiny renders)."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
from PIL import Image

from stereo_lightning.dataset.manifest import read_manifest
from tests.helpers import REPO, run_python

SCRIPT = str(REPO / "blender" / "render_sequences.py")
SIDES = ("left", "right")
SPHERE = str(REPO / "configs" / "render" / "sphere-small.yaml")
TINY = ["--resolution", "64x36"]


def render(out, *args, timeout=240):
    result = run_python([SCRIPT, "--config", SPHERE, "--out", str(out), *TINY, *args], timeout)
    assert result.returncode == 0, result.stderr[-3000:]
    return result


def images(root):
    return {p.relative_to(root): p.read_bytes() for p in sorted((root / "images").rglob("*.png"))}


def _stamped(png_bytes) -> bool:
    """Blender's default PNG metadata (date, render time) differs between runs."""
    return b"RenderTime" in png_bytes or b"tEXtDate" in png_bytes


def test_workers_and_shards_give_the_same_dataset(tmp_path):
    together, sharded = tmp_path / "together", tmp_path / "sharded"
    render(together, "--count", "4", "--workers", "2")
    render(sharded, "--count", "4", "--shard", "0/2")
    render(sharded, "--count", "4", "--shard", "1/2", "--resume")
    a, b = read_manifest(together, "sphere-small"), read_manifest(sharded, "sphere-small")
    assert a.num_rows == 4 and a.to_pylist() == b.to_pylist()
    first, second = images(together), images(sharded)
    assert sorted(first) == sorted(second) and len(first) == 8
    for path in first:
        left = np.asarray(Image.open(together / path).convert("RGB"))
        right = np.asarray(Image.open(sharded / path).convert("RGB"))
        assert left.shape == (36, 64, 3) and np.array_equal(left, right), path
    assert not any(_stamped(data) for data in first.values()), "run-dependent PNG metadata"
    assert first == second, "byte-identical image files"


def test_resume_after_sigkill_keeps_complete_frames_and_finishes(tmp_path):
    out = tmp_path / "data"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    args = [sys.executable, SCRIPT, "--config", SPHERE, "--out", str(out), *TINY, "--count", "12"]
    proc = subprocess.Popen(
        [*args, "--workers", "2"],
        cwd=REPO,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # its own process group: the kill reaches the workers too
    )
    deadline = time.monotonic() + 180
    try:
        while time.monotonic() < deadline:
            finished = [p for p in out.glob("images/*/*.png") if not p.name.startswith(".")]
            if len(finished) >= 4 or proc.poll() is not None:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the render ended before it could be killed"
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    complete = {}
    for sequence in (out / "images").iterdir():
        files = {p.name: p.stat().st_mtime_ns for p in sequence.iterdir()}
        if {"00-left.png", "00-right.png"} <= set(files):
            complete.update({sequence / n: t for n, t in files.items() if not n.startswith(".")})
    assert complete and len(complete) < 24
    assert not (out / "manifest").exists()

    result = run_python([*args[1:], "--resume"], timeout=240)
    assert result.returncode == 0, result.stderr[-3000:]
    manifest = read_manifest(out, "sphere-small")
    assert manifest.column("sample_id").to_pylist() == list(range(12))
    for path, mtime in complete.items():
        assert path.stat().st_mtime_ns == mtime, f"{path} was rendered again"
    for row in manifest.to_pylist():
        for column in ("left_path", "right_path"):
            with Image.open(out / row[column]) as image:
                image.load()  # a truncated PNG raises here
                assert image.size == (64, 36)
    assert not list(out.rglob(".tmp-*"))


PROJECTION_CHECK = """
import json, sys
from pathlib import Path
import numpy as np
from PIL import Image
from stereo_lightning.studio.config import load_config, with_overrides
from blender.scene import StudioScene
config = with_overrides(load_config(sys.argv[1]), {"seed": 1, "render.mask": True})
scene = StudioScene(config)
out, found = Path(sys.argv[2]), []
for position in json.loads(sys.argv[3]):
    files = {name: out / f"{name}.png" for name in ("left", "right", "left_mask", "right_mask")}
    scene.render_pair(position=position, **files)
    for side in ("left", "right"):
        rows, cols = np.nonzero(np.asarray(Image.open(files[side + "_mask"])) > 127)
        found.append([cols.mean() + 0.5, rows.mean() + 0.5])
print(json.dumps(found))
"""


def test_rendered_sphere_lands_where_the_rig_projects_it(tmp_path):
    """camera.py and the Blender rig agree: the sphere's mask centroid sits at the centre of
    the sphere's exact (elliptical, perspective) image, and its disparity is the rig's."""
    import json

    from stereo_lightning.studio.camera import StereoRig
    from stereo_lightning.studio.config import load_config

    positions = [[30.0, 1.0, 0.0], [30.0, -6.0, 3.0], [24.0, 4.0, -4.0]]
    result = run_python(
        ["-c", PROJECTION_CHECK, SPHERE, str(tmp_path), json.dumps(positions)], timeout=120
    )
    assert result.returncode == 0, result.stderr[-3000:]
    centroids = np.array(json.loads(result.stdout.strip().splitlines()[-1])).reshape(-1, 2, 2)
    config = load_config(SPHERE)
    rig, radius = StereoRig.from_config(config.camera), config.scene.sphere_radius_m
    for position, (left, right) in zip(positions, centroids, strict=True):
        exact_left = rig.sphere_image_centre(position, "left", radius)
        exact_right = rig.sphere_image_centre(position, "right", radius)
        assert np.allclose(left, exact_left, atol=0.3), (position, left, exact_left)
        assert np.allclose(right, exact_right, atol=0.3), (position, right, exact_right)
        # The disparity of the two exact images (the rig's f·B/x plus their perspective shifts).
        assert abs((left[0] - right[0]) - (exact_left[0] - exact_right[0])) < 0.3


MISCALIBRATED = """name: sphere-miscalibrated
seed: 11
kind: sphere_grid
count: 8
camera:
  hfov_deg: 63.0
  resolution: [64, 36]
  baseline_m: 2.0
  right_error:
    yaw_deg: 1.0
    baseline_scale: 1.05
    per_sequence: {roll_deg: 3.0, pitch_deg: 2.0, yaw_deg: 2.0, baseline_scale: 0.1}
sampling:
  sphere_grid: {x_start_m: 20.0, x_stop_m: 44.0, step_m: 4.0}
splits: {train: 8}
scene: {subject: sphere, sphere_radius_m: 4.0, sphere_color: [1.0, 0.0, 0.0], boom: false,
        ground: {enabled: false}}
render: {engine: workbench, mask: true}
"""


def test_a_miscalibrated_right_camera_renders_where_the_card_says_it_is(tmp_path):
    """From dataset.json alone (its rule and seed) each sequence's true right camera is
    recovered, and the rendered sphere sits where that camera projects it; the nominal rig
    misses it by pixels. The manifest's columns hold the same error."""
    from stereo_lightning.dataset import Dataset
    from stereo_lightning.studio.rig_error import MANIFEST_COLUMNS, RightCameraError

    config = tmp_path / "miscalibrated.yaml"
    config.write_text(MISCALIBRATED)
    out = tmp_path / "data"
    result = run_python([SCRIPT, "--config", str(config), "--out", str(out)], 240)
    assert result.returncode == 0, result.stderr[-3000:]
    dataset = Dataset(out)
    card = dataset.card()
    assert "calibration" in card["degradations"] and card["calibration_error"]["enabled"]
    nominal_misses = []
    for row in read_manifest(out, "sphere-miscalibrated").to_pylist():
        masks = [np.asarray(Image.open(out / row[f"{s}_mask_path"])) > 127 for s in SIDES]
        if any(m[0].any() or m[-1].any() or m[:, 0].any() or m[:, -1].any() for m in masks):
            continue  # cut by the frame: its centroid is not the sphere's
        rig = dataset.true_rig(row["sequence_id"])
        assert rig.right_error == RightCameraError.from_values(row[c] for c in MANIFEST_COLUMNS)
        assert not rig.right_error.is_nominal
        centre = (row["x"], row["y"], row["z"])
        for side, mask in zip(SIDES, masks, strict=True):
            rows, cols = np.nonzero(mask)
            found = np.array([cols.mean() + 0.5, rows.mean() + 0.5])
            expected = rig.sphere_image_centre(centre, side, 4.0)
            assert np.allclose(found, expected, atol=0.35), (side, row, found, expected)
        nominal = rig.nominal.sphere_image_centre(centre, "right", 4.0)
        nominal_misses.append(np.abs(found - nominal).max())
    assert len(nominal_misses) >= 3 and max(nominal_misses) > 1.0, nominal_misses
