"""A step of make demo / reproduce says where its log is and, while it runs, how far it is."""

import sys

import pytest

from stereo_lightning.pipelines import steps


def test_a_long_step_names_its_log_and_prints_a_heartbeat_with_its_progress(
    tmp_path, monkeypatch, capsys
):
    monkeypatch.setattr(steps, "HEARTBEAT_S", 0.2)
    code = (
        "import time\n"
        "for i in range(4):\n"
        "    print(f'\\r{i}/4 it', end='', flush=True)\n"
        "    time.sleep(0.25)\n"
    )
    log = tmp_path / "logs" / "slow.log"
    steps.run_step("slow thing", [sys.executable, "-c", code], log, program="demo")
    said = capsys.readouterr().out.splitlines()
    assert said[0] == f"[demo] slow thing … (log: {log})"
    beats = [line for line in said if "min so far" in line]
    assert beats and any("/4 it" in line for line in beats)
    assert said[-1].startswith("[demo] slow thing: ")


def test_a_failed_step_stops_with_its_logs_tail(tmp_path):
    log = tmp_path / "fail.log"
    with pytest.raises(steps.StepFailed, match="exit 3"):
        steps.run_step("fails", [sys.executable, "-c", "print('why'); raise SystemExit(3)"], log)
    assert "why" in log.read_text()


def test_every_core_jobs_command_line_is_built_by_its_one_builder():
    """render, fit, predict, classical and evaluate are spelled out in pipelines/steps.py
    alone (render_args, fit_command, predict_command, classical_command, evaluate_command):
    a pipeline that writes such a command line by hand fails here."""
    import re

    from tests.helpers import REPO

    hand_built = re.compile(
        r'"-m",\s*"stereo_lightning(?:\.classical|\.evaluation)?"(?:,\s*"(?:fit|predict)")?'
        r"|render_sequences\.py"
    )
    found = []
    for path in sorted((REPO / "stereo_lightning" / "pipelines").glob("*.py")):
        if path.name == "steps.py":
            continue
        found += [f"{path.name}: {m.group(0)}" for m in hand_built.finditer(path.read_text())]
    assert not found, found


@pytest.mark.parametrize("how", ["SIGTERM", "SIGINT"])
def test_a_stopped_caller_stops_its_steps_child_and_waits_for_it(tmp_path, how):
    """`kill -TERM` (or Ctrl-C) to make reproduce must not leave its render running with
    PPID 1: the stop is passed to the step's process group, and the caller waits for it."""
    import os
    import signal
    import subprocess
    import time

    from tests.helpers import REPO

    pid_file = tmp_path / "child.pid"
    child = f"import os, time; open({str(pid_file)!r}, 'w').write(str(os.getpid())); time.sleep(60)"
    # Ctrl-C reaches a foreground process, which Python gives its KeyboardInterrupt handler;
    # a job started in the background (as a CI runner may start this suite) inherits SIGINT
    # ignored, so the caller takes the foreground's handler back.
    caller = (
        "import signal, sys\nsignal.signal(signal.SIGINT, signal.default_int_handler)\n"
        "from stereo_lightning.pipelines import steps\n"
        f"steps.run_step('render', [sys.executable, '-c', {child!r}], "
        f"__import__('pathlib').Path({str(tmp_path / 'step.log')!r}))\n"
    )
    process = subprocess.Popen([sys.executable, "-c", caller], cwd=REPO,
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)  # fmt: skip
    deadline = time.monotonic() + 30
    while not pid_file.is_file() or not pid_file.read_text():
        assert time.monotonic() < deadline and process.poll() is None
        time.sleep(0.05)
    child_pid = int(pid_file.read_text())
    process.send_signal(getattr(signal, how))
    assert process.wait(timeout=30) != 0
    with pytest.raises(ProcessLookupError):  # gone, and reaped by the caller
        os.kill(child_pid, 0)


def test_a_run_checkpoint_holding_code_is_refused_in_one_line_before_any_step(tmp_path):
    import torch

    from stereo_lightning.errors import InputError
    from tests.helpers import payload_checkpoint, pickle_payload

    (tmp_path / "run" / "checkpoints").mkdir(parents=True)
    (tmp_path / "run" / "config.yaml").write_text("model: {}\n")
    good = tmp_path / "run" / "checkpoints" / "good.ckpt"
    torch.save({"state_dict": {"w": torch.zeros(2)}}, good)
    marker = tmp_path / "payload-ran"
    payload = payload_checkpoint(tmp_path / "run" / "checkpoints" / "payload.ckpt", marker)
    # The pickle's names are read, never unpickled: the good one passes, the payload not.
    with pytest.raises(InputError, match="never as code") as refused:
        steps.check_run_checkpoints([good, payload])
    assert "\n" not in str(refused.value) and str(payload) in str(refused.value)
    assert not marker.exists()
    raw = tmp_path / "run" / "checkpoints" / "raw.ckpt"
    raw.write_bytes(pickle_payload(marker))  # a bare pickle is no torch archive
    with pytest.raises(InputError, match="not a PyTorch checkpoint"):
        steps.check_run_checkpoints([raw])
    assert not marker.exists()
    with pytest.raises(InputError, match="not in a run folder"):
        steps.check_run_checkpoints([payload.rename(tmp_path / "loose.ckpt")])
