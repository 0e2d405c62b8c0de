"""The set-up contract: the pins docs/thesis.md §8 explains; CI runs the README command."""

from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def pinned_versions() -> dict[str, str]:
    pins = {}
    for line in (REPO / "constraints.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if "==" in line:
            name, version = line.split("==", 1)
            pins[name.lower().replace("_", "-")] = version
    return pins


def test_constraints_keep_the_pins_the_spec_explains():
    pins = pinned_versions()
    assert pins["bpy"] == "5.0.1"
    assert pins["numpy"].startswith("1.26.")
    assert pins["pyarrow"] == "25.0.0"
    assert pins["torch"] == "2.13.0"
    lightning = tuple(int(p) for p in pins["lightning"].split(".")[:3])
    assert lightning >= (2, 6, 4)


def test_installed_versions_match_the_constraints():
    from importlib.metadata import version

    pins = pinned_versions()
    for name in ("bpy", "numpy", "pyarrow", "lightning", "torchmetrics", "scikit-learn"):
        assert version(name).split("+")[0] == pins[name], name


def test_ci_runs_the_readme_test_command():
    ci = (REPO / ".ci" / "run").read_text()
    readme = (REPO / "README.md").read_text()
    assert "make test" in readme
    assert any(line.strip() == "make test" for line in ci.splitlines())


def test_make_clean_keeps_runs_and_datasets_and_deleting_runs_needs_confirm(tmp_path):
    import shutil
    import subprocess

    shutil.copy(REPO / "Makefile", tmp_path / "Makefile")
    for kept in ("runs/m/run/checkpoints/best.ckpt", "datasets/d/dataset.json", "reports/r.md"):
        (tmp_path / kept).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / kept).write_text("x")
    (tmp_path / ".pytest_cache").mkdir()

    def make(*args):
        return subprocess.run(["make", "-s", *args], cwd=tmp_path, capture_output=True, text=True)

    assert make("clean").returncode == 0
    assert not (tmp_path / ".pytest_cache").exists()
    assert all((tmp_path / p).is_dir() for p in ("runs/m/run/checkpoints", "datasets/d", "reports"))
    refused = make("clean-runs")
    assert refused.returncode != 0 and "CONFIRM=1" in refused.stderr
    assert (tmp_path / "runs/m/run/checkpoints/best.ckpt").is_file()
    assert make("clean-runs", "CONFIRM=1").returncode == 0 and not (tmp_path / "runs").exists()
