"""The suite's own limits: a test that runs past its time fails (and the run goes on), so a
path this CPU emulates can never stall CI unseen again."""

import subprocess
import sys
import tomllib

from tests.helpers import REPO


def test_the_default_limit_is_a_minute_per_test():
    options = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["pytest"]
    assert options["ini_options"]["timeout"] == 60


def test_a_test_past_its_limit_fails_and_the_next_one_still_runs(tmp_path):
    (tmp_path / "test_stall.py").write_text(
        "import time\n\n"
        "def test_stalls():\n    time.sleep(30)\n\n"
        "def test_after():\n    assert True\n"
    )
    result = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-o", "timeout=1",
         "--rootdir", str(tmp_path), str(tmp_path)],
        capture_output=True, text=True, timeout=60, cwd=tmp_path,
    )  # fmt: skip
    assert result.returncode == 1, result.stdout
    assert "Timeout" in result.stdout and "1 failed, 1 passed" in result.stdout
