"""``pip install .`` outside a checkout: the wheel carries the scene code and the project's
own files, and the console command finds them from any folder."""

import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from stereo_lightning import console, project_files
from stereo_lightning.project_files import ROOT, project_file, with_project_configs
from tests.helpers import REPO

SPHERE = "configs/render/sphere-small.yaml"


def test_run_from_a_checkout_the_projects_files_are_the_checkouts():
    assert project_files.IN_CHECKOUT
    assert ROOT == console.REPO == REPO


def test_site_packages_is_not_a_checkout():
    assert not project_files.is_checkout(Path(project_files.__file__).parents[1] / "tests")
    assert project_files.installed_root().name == "resources"


def test_a_relative_config_that_exists_is_the_users_own(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / SPHERE).parent.mkdir(parents=True)
    (tmp_path / SPHERE).write_text("name: mine\n")
    assert project_file(SPHERE) == Path(SPHERE)


def test_a_config_missing_from_the_working_folder_is_the_projects(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert project_file(SPHERE) == ROOT / SPHERE
    assert project_file("configs/render/no-such.yaml") == Path("configs/render/no-such.yaml")


def test_only_config_arguments_are_looked_up(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = ["--config", SPHERE, "--out", SPHERE, f"--config={SPHERE}", "-c", "x.yaml"]
    own = ROOT / SPHERE
    assert with_project_configs(argv) == [
        "--config", str(own), "--out", SPHERE, f"--config={own}", "-c", "x.yaml",
    ]  # fmt: skip


def _checkout_copy(to: Path) -> Path:
    """The files git would hand over (tracked and unignored new ones): the wheel is built from
    them, never from the datasets, runs or build folders beside them."""
    listed = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
        cwd=REPO, capture_output=True, check=True,
    ).stdout.decode().split("\0")  # fmt: skip
    for name in filter(None, listed):
        source = REPO / name
        if source.is_file():
            (to / name).parent.mkdir(parents=True, exist_ok=True)
            (to / name).write_bytes(source.read_bytes())
    return to


def _fresh_environment(folder: Path, wheel: Path) -> Path:
    """A venv of its own with the wheel installed and, for its dependencies, the pinned set of
    this one on its path (nothing downloaded; the checkout's editable install left out)."""
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(folder)], check=True)
    python = folder / "bin" / "python"
    site = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
        capture_output=True, text=True, check=True,
    ).stdout.strip()  # fmt: skip
    (Path(site) / "pinned-dependencies.pth").write_text(sysconfig.get_path("purelib") + "\n")
    pip = [sys.executable, "-m", "pip", "--python", str(python), "install", "-q", "--no-deps"]
    subprocess.run([*pip, "--no-index", str(wheel)], check=True, capture_output=True)
    return folder / "bin"


def test_the_wheel_renders_and_evaluates_from_another_folder(tmp_path):
    if not (REPO / ".git").exists():
        pytest.skip("git names the files a wheel is built from; this tree is no clone")
    source = _checkout_copy(tmp_path / "source")
    wheels = tmp_path / "wheels"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
         "--no-index", "-w", str(wheels), str(source)],
        check=True, capture_output=True,
    )  # fmt: skip
    bin_dir = _fresh_environment(tmp_path / "env", next(wheels.glob("*.whl")))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}

    def run(*args):
        return subprocess.run(
            [str(bin_dir / "stereo-lightning"), *args],
            cwd=elsewhere, env=env, capture_output=True, text=True, timeout=300,
        )  # fmt: skip

    where = subprocess.run(
        [str(bin_dir / "python"), "-c", "import blender, stereo_lightning as s; print(s.__file__)"],
        cwd=elsewhere, env=env, capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    assert str(tmp_path / "env") in where, where
    rendered = run("render", "--config", SPHERE, "--out", "X", "--count", "2",
                   "--resolution", "16x9")  # fmt: skip
    assert rendered.returncode == 0, rendered.stderr
    out = elsewhere / "X"
    assert (out / "dataset.json").is_file() and (out / "README.md").is_file()
    assert len(list(out.glob("images/*/*-left.png"))) == 2
    helped = run("evaluate", "--help")
    assert helped.returncode == 0 and "usage: stereo-lightning evaluate" in helped.stdout
    assert run("demo").returncode == 2  # its steps need a checkout's folders


def test_a_job_that_needs_a_checkout_says_so_when_installed(monkeypatch, capsys):
    monkeypatch.setattr(project_files, "IN_CHECKOUT", False)
    assert console.main(["demo"]) == 2
    assert capsys.readouterr().err.strip() == (
        "stereo-lightning demo: runs only from a checkout of the project (make demo)"
    )


def test_an_installed_package_finds_a_configs_asset_in_the_working_folder(tmp_path, monkeypatch):
    from stereo_lightning.studio import config

    monkeypatch.chdir(tmp_path)
    (tmp_path / "models").mkdir()
    (tmp_path / "models/a10.glb").write_bytes(b"glTF")
    with pytest.raises(config.ConfigError, match="asset file not found"):
        config.asset_path("models/a10.glb")  # a checkout's assets are its own
    monkeypatch.setattr(project_files, "IN_CHECKOUT", False)
    assert config.asset_path("models/a10.glb") == tmp_path / "models/a10.glb"
