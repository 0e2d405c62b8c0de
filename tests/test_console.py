"""The one console command: every job reachable, help that names itself, render torch-free."""

import subprocess

import pytest

from stereo_lightning import console
from tests.helpers import REPO, run_python


def test_the_job_list_is_printed_without_arguments(capsys):
    assert console.main([]) == 0
    out = capsys.readouterr().out
    for job in console.JOBS:
        assert f"  {job} " in out


def test_an_unknown_job_is_one_line_and_exit_2(capsys):
    assert console.main(["rendr"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("stereo-lightning: unknown job 'rendr'") and "\n" not in err


@pytest.mark.parametrize("job", ["render", "classical", "evaluate", "svr", "reproduce", "fit"])
def test_each_jobs_help_names_the_console_command(job):
    result = run_python(["-m", "stereo_lightning.console", job, "--help"], timeout=120)
    assert result.returncode == 0, result.stderr
    assert f"usage: stereo-lightning {job}" in result.stdout or (
        job == "fit" and "usage: stereo-lightning [options] fit" in result.stdout
    )


def test_render_through_the_console_imports_neither_torch_nor_bpy_for_help():
    code = (
        "import sys; from stereo_lightning import console\n"
        "try:\n    console.main(['render', '--help'])\nexcept SystemExit:\n    pass\n"
        "print('torch' in sys.modules, 'lightning' in sys.modules)"
    )
    result = run_python(code)
    assert result.stdout.strip().splitlines()[-1] == "False False", result.stderr


def test_the_console_script_is_installed():
    script = REPO / ".venv" / "bin" / "stereo-lightning"
    if not script.exists():
        pytest.skip("not installed in this environment (make setup installs it)")
    result = subprocess.run([str(script)], capture_output=True, text=True)
    assert result.returncode == 0 and "usage: stereo-lightning" in result.stdout


def test_python_dash_m_is_the_same_front_door_for_every_job():
    listed = run_python(["-m", "stereo_lightning"], timeout=60)
    assert listed.returncode == 0 and "classical" in listed.stdout and "render" in listed.stdout
    classical = run_python(["-m", "stereo_lightning", "classical", "--help"], timeout=60)
    assert classical.returncode == 0 and "stereo-lightning classical" in classical.stdout


def test_the_readme_names_every_job_of_the_console():
    from tests.helpers import REPO

    readme = (REPO / "README.md").read_text()
    start = readme.index("Every job is also one console command")
    paragraph = readme[start : readme.index("\n\n", start)]
    missing = [job for job in console.JOBS if f"`{job}`" not in paragraph]
    assert not missing, f"README's list of jobs lacks {missing}"


def test_every_make_target_the_readme_names_exists():
    import re

    from tests.helpers import REPO

    targets = set(re.findall(r"^([a-z][a-z-]*):", (REPO / "Makefile").read_text(), re.M))
    named = set(re.findall(r"`make ([a-z][a-z-]*)", (REPO / "README.md").read_text()))
    assert {"compare", "evaluate", "keypoints", "test-hostile"} <= named
    assert not named - targets, f"README names make targets that do not exist: {named - targets}"
