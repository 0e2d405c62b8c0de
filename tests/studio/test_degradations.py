"""Image degradations: each with a known answer, and the degrade command end to end."""

import json
from pathlib import Path

import numpy as np
import pytest

from stereo_lightning.dataset.manifest import read_manifest
from stereo_lightning.studio import degradations as ops
from stereo_lightning.studio.degrade import main as degrade_main
from stereo_lightning.testing import write_fake_dataset


def grey(value: int, size=(36, 64)) -> np.ndarray:
    return np.full((*size, 3), value, dtype=np.uint8)


def test_srgb_round_trip_is_exact_on_every_level():
    levels = np.arange(256, dtype=np.uint8).reshape(1, 256, 1).repeat(3, axis=2)
    assert np.array_equal(ops.linear_to_srgb(ops.srgb_to_linear(levels)), levels)


def test_sensor_noise_has_the_read_noise_it_is_given():
    rng = np.random.default_rng(0)
    noisy = ops.sensor_noise(grey(128, (256, 256)), rng, full_well_e=0, read_sigma_dn=4.0)
    residual = noisy.astype(float) - 128
    assert abs(residual.mean()) < 0.1 and residual.std() == pytest.approx(4.0, rel=0.05)


def test_shot_noise_variance_follows_the_signal():
    """Poisson: in linear light the variance is signal / full_well."""
    rng = np.random.default_rng(1)
    image = grey(200, (256, 256))
    linear = ops.srgb_to_linear(ops.sensor_noise(image, rng, full_well_e=1000, read_sigma_dn=0))
    signal = ops.srgb_to_linear(image).mean()
    assert linear.var() == pytest.approx(signal / 1000, rel=0.1)


def test_exposure_at_unit_gain_and_gamma_is_the_identity_and_gain_scales_light():
    image = np.random.default_rng(2).integers(0, 256, (36, 64, 3), dtype=np.uint8)
    assert np.array_equal(ops.exposure(image, 1.0, 1.0), image)
    half = ops.srgb_to_linear(ops.exposure(grey(180), 0.5))
    assert half.mean() == pytest.approx(0.5 * ops.srgb_to_linear(grey(180)).mean(), rel=0.01)


def test_motion_blur_spreads_a_point_along_its_direction():
    image = grey(0, (41, 41))
    image[20, 20] = 255
    blurred = ops.srgb_to_linear(ops.motion_blur(image, 9, 0.0))
    row = blurred[20, :, 0]
    assert np.count_nonzero(row > 1e-4) == 9 and np.allclose(blurred[19], 0, atol=1e-6)
    assert blurred.sum() == pytest.approx(ops.srgb_to_linear(image).sum(), rel=0.05)
    vertical = ops.srgb_to_linear(ops.motion_blur(image, 9, 90.0))
    assert np.count_nonzero(vertical[:, 20, 0] > 1e-4) == 9
    assert np.array_equal(ops.motion_blur(image, 1.0, 0.0), image)


def test_a_two_pixel_blur_spreads_a_point_as_a_quarter_a_half_and_a_quarter():
    np.testing.assert_allclose(ops.blur_kernel(2.0, 0.0)[2, 1:4], [0.25, 0.5, 0.25])
    diagonal = ops.blur_kernel(6.0, 45.0)
    assert diagonal.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(diagonal, diagonal[::-1, ::-1], atol=1e-12)  # about its centre
    rows, cols = np.nonzero(diagonal > 1e-12)
    assert len(rows) >= 5 and np.all(rows + cols == len(diagonal) - 1)  # up and to the right


def test_haze_at_zero_beta_is_the_identity_and_far_pixels_become_the_airlight():
    image = np.random.default_rng(3).integers(0, 256, (36, 64, 3), dtype=np.uint8)
    depth = np.full((36, 64), 500.0)
    assert np.array_equal(ops.haze(image, depth, 0.0, (0.8, 0.8, 0.8)), image)
    depth[:, 32:] = np.inf  # sky
    hazed = ops.haze(image, depth, 0.01, (0.8, 0.8, 0.8))
    assert np.all(hazed[:, 32:] == round(0.8 * 255))
    expected = np.exp(-0.01 * 500)  # transmission
    linear = ops.srgb_to_linear(hazed[:, :32])
    clear = ops.srgb_to_linear(image[:, :32])
    air = ops.srgb_to_linear(np.array([[[204, 204, 204]]]))
    assert np.allclose(linear, clear * expected + air * (1 - expected), atol=0.01)


def test_jpeg_loses_more_at_lower_quality():
    image = np.random.default_rng(4).integers(0, 256, (64, 64, 3), dtype=np.uint8)
    error = [np.abs(ops.jpeg(image, q).astype(int) - image).mean() for q in (95, 50, 10)]
    assert error[0] < error[1] < error[2]


def test_distortion_round_trips_through_undistortion_within_a_tenth_of_a_pixel():
    focal = 160.0
    u, v = np.meshgrid(np.linspace(0, 320, 17), np.linspace(0, 180, 9))
    xy = np.stack([(u - 160) / focal, (v - 90) / focal], axis=-1)
    coefficients = (-0.08, 0.01, 0.001, -0.0005)
    back = ops.undistort_points(ops.distort_points(xy, *coefficients), *coefficients)
    assert np.abs(back - xy).max() * focal < 0.1


def test_barrel_distortion_pulls_an_edge_point_toward_the_centre():
    image = grey(0, (180, 320))
    image[90, 300] = 255  # near the right edge, on the horizontal axis
    warped = ops.lens_distortion(image, 160.0, (160.0, 90.0), -0.1, 0.0, 0.0, 0.0)
    column = int(np.argmax(warped[90, :, 0]))
    x = (300.5 - 160) / 160
    expected = 160 + 160 * x * (1 - 0.1 * x * x) - 0.5
    assert abs(column - expected) <= 1.0 and column < 300
    assert np.array_equal(ops.lens_distortion(image, 160, (160, 90), 0, 0, 0, 0), image)


CONFIG = """
seed: 5
degradations:
  - {kind: sensor_noise, full_well_e: [500, 5000], read_sigma_dn: 2.0}
  - {kind: exposure, gain: [0.4, 1.0]}
  - {kind: motion_blur, length_px: [0, 5], angle_deg: [0, 180]}
  - {kind: jpeg, quality: [40, 90]}
  - {kind: lens_distortion, k1: -0.05}
"""


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    return write_fake_dataset(tmp_path_factory.mktemp("d") / "clean", name="clean")


def degrade(clean, tmp_path, config_text, out_name, *extra):
    config = tmp_path / f"{out_name}.yaml"
    config.write_text(config_text)
    out = tmp_path / out_name
    code = degrade_main(["--data", str(clean), "--config", str(config), "--out", str(out), *extra])
    return code, out


def test_a_degraded_copy_keeps_the_labels_records_the_draws_and_ignores_the_workers(
    clean, tmp_path
):
    code, one = degrade(clean, tmp_path, CONFIG, "one")
    assert code == 0
    code, two = degrade(clean, tmp_path, CONFIG, "two", "--workers", "2")
    assert code == 0
    pngs = sorted(p.relative_to(one) for p in one.rglob("*.png"))
    assert pngs and all((one / p).read_bytes() == (two / p).read_bytes() for p in pngs)
    before, after = read_manifest(clean), read_manifest(one, "clean-degraded")
    for column in ("sample_id", "x", "y", "z", "split", "left_path"):
        assert before[column].to_pylist() == after[column].to_pylist()
    params = [json.loads(p) for p in after["degradation_parameters"].to_pylist()]
    gains = [p[1]["gain"] for p in params]
    assert len(set(gains)) == len(gains) and all(0.4 <= g <= 1.0 for g in gains)
    assert after["degradations"].to_pylist()[0][-5:] == [
        "sensor_noise", "exposure", "motion_blur", "jpeg", "lens_distortion"
    ]  # fmt: skip
    card = json.loads((one / "dataset.json").read_text())
    assert card["degraded_from"]["name"] == "clean" and card["degradation_seed"] == 5
    first = pngs[0]
    assert (one / first).read_bytes() != (clean / first).read_bytes()


def test_a_split_copy_holds_that_split_only_and_a_limit_keeps_the_first_samples(clean, tmp_path):
    code, out = degrade(clean, tmp_path, CONFIG, "test-only", "--split", "test", "--limit", "3")
    assert code == 0
    clean_test = [
        s for s, split in zip(*read_manifest(clean).select(["sample_id", "split"]).to_pydict()
                              .values(), strict=True) if split == "test"
    ]  # fmt: skip
    copied = read_manifest(out, "clean-degraded")
    assert copied["sample_id"].to_pylist() == sorted(clean_test)[:3]
    assert set(copied["split"].to_pylist()) == {"test"}
    card = json.loads((out / "dataset.json").read_text())
    assert card["splits"] == {"test": {"sequences": 3, "frames": 3}}
    assert len(list(out.rglob("*.png"))) == 6


def test_a_split_the_dataset_lacks_is_refused(clean, tmp_path, capsys):
    code, out = degrade(clean, tmp_path, CONFIG, "nosplit", "--split", "tset")
    assert code == 2 and not out.exists()
    assert "--split tset: not in the dataset" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("degradations: [{kind: fog}]", "unknown degradation 'fog'"),
        ("degradations: [{kind: jpeg}]", "quality: required for jpeg"),
        ("degradations: [{kind: jpeg, quality: 500}]", "outside [1, 100]"),
        ("degradations: [{kind: exposure, gain: [1.0, 0.5]}]", "exceeds high"),
        ("degradations: [{kind: exposure, brightness: 2}]", "unknown key for exposure"),
        ("degrade: []", "degrade: unknown config key"),
        ("degradations: [{kind: haze, beta_per_m: 0.01}]", "haze needs the depth pass"),
        ("degradations: [{kind: lens_distortion, k1: [-0.3, 0]}]", "fold the image back"),
    ],
)
def test_bad_degradation_input_is_one_line_and_writes_nothing(clean, tmp_path, capsys, text, match):
    capsys.readouterr()
    code, out = degrade(clean, tmp_path, text, "bad")
    err = capsys.readouterr().err.strip()
    assert code == 2 and match in err and "\n" not in err
    assert not out.exists()


def test_a_failed_degrade_leaves_nothing_that_blocks_its_retry(clean, tmp_path, capsys):
    import errno
    import shutil

    broken = tmp_path / "broken-source"
    shutil.copytree(clean, broken)
    first = sorted(broken.rglob("*_left.png"))[0]
    good = first.read_bytes()
    first.write_bytes(good[: len(good) // 2])  # a source image cut short
    code, out = degrade(broken, tmp_path, CONFIG, "retry")
    assert code == 2 and "error:" in capsys.readouterr().err
    assert not out.exists() and not list(tmp_path.glob(".retry.tmp-*"))
    first.write_bytes(good)
    code, out = degrade(broken, tmp_path, CONFIG, "retry")
    assert code == 0 and (out / "dataset.json").exists()
    capsys.readouterr()

    # A full disk midway: one line, and again nothing left behind.
    def full_disk(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "x.png"))

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr("stereo_lightning.studio.degrade.write_card", full_disk)
        code, full = degrade(clean, tmp_path, CONFIG, "full")
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.startswith("error: cannot write") and "\n" not in err
    assert not full.exists() and not list(tmp_path.glob(".full.tmp-*"))


def test_a_killed_degrades_hidden_folder_goes_on_the_next_run_a_running_ones_stays(clean, tmp_path):
    import os
    import subprocess
    import sys

    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()  # fmt: skip
    killed = tmp_path / f".dk9.tmp-{gone}"
    running = tmp_path / f".dk9.tmp-{os.getppid()}"  # a process certainly alive
    for staging in (killed, running):
        (staging / "images").mkdir(parents=True)
    code, out = degrade(clean, tmp_path, CONFIG, "dk9")
    assert code == 0 and (out / "dataset.json").exists()
    assert not killed.exists() and running.is_dir()


def test_a_swapped_source_image_is_refused_not_copied(clean, tmp_path, capsys):
    import shutil

    swapped = Path(shutil.copytree(clean, tmp_path / "swapped-source"))
    first, second = sorted(swapped.rglob("*_left.png"))[:2]
    a, b = first.read_bytes(), second.read_bytes()
    first.write_bytes(b)
    second.write_bytes(a)
    code, out = degrade(swapped, tmp_path, CONFIG, "from-swapped")
    err = capsys.readouterr().err.strip()
    assert code == 2 and "not the file the render wrote" in err and "\n" not in err
    assert not out.exists()
