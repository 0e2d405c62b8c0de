import json
import subprocess
import sys
import threading

from stereo_lightning.machine.benchrecord import merge_into, record
from stereo_lightning.machine.joblock import exclusive, held, lock_path
from stereo_lightning.pipelines import runs
from stereo_lightning.testing import write_card_only

WAIT_S = 0.3  # long enough for a thread that does not block to finish its work


def started(target) -> threading.Thread:
    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    return thread


def test_a_second_job_waits_while_the_first_holds_the_output(tmp_path, capsys):
    output, order = tmp_path / "runs" / "yolo", []

    def second_job():
        with held(output, "train yolo", "gap"):
            order.append("second")

    with held(output, "train yolo", "curve"):
        waiting = started(second_job)
        waiting.join(WAIT_S)
        assert waiting.is_alive() and order == []
        order.append("first done")
    waiting.join(5)
    assert order == ["first done", "second"]
    assert "train yolo: another job is on it" in capsys.readouterr().err
    assert lock_path(output) == tmp_path / "runs" / ".yolo.lock"  # beside, not inside
    assert not output.exists()


def test_a_killed_holder_leaves_nothing_held(tmp_path):
    output = tmp_path / "datasets" / "pairs"
    holder = (
        "import os, signal, sys\n"
        "from stereo_lightning.machine.joblock import held\n"
        f"with held({str(output)!r}, 'render pairs', 'gap'):\n"
        "    os.kill(os.getpid(), signal.SIGKILL)\n"
    )
    killed = subprocess.run([sys.executable, "-c", holder], check=False)
    assert killed.returncode == -9 and lock_path(output).exists()
    entered = []

    def next_job():
        with held(output, "render pairs", "curve"):
            entered.append(True)

    after = started(next_job)
    after.join(5)
    assert entered and not after.is_alive()


def test_a_fit_another_job_finished_while_this_one_waited_is_not_trained_again(
    tmp_path, monkeypatch
):  # fmt: skip
    calls = []
    monkeypatch.setattr(runs, "run_step", lambda *args: calls.append(args) or 1.0)
    s = runs.Settings(
        "small", runs.SCALES["small"], None, tmp_path / "out", tmp_path / "runs",
        tmp_path / "datasets", 1,
    )  # fmt: skip
    data = tmp_path / "datasets" / "pairs"
    data.mkdir(parents=True)
    write_card_only(data, {"name": "pairs"})
    run_dir = s.runs / "yolo-thesis" / runs.RUN_VERSION

    with held(s.runs / "yolo-thesis", "train yolo-thesis", "gap"):
        waiting = started(lambda: runs.fit(s, "yolo-thesis", "yolo-cfg", data, 5))
        waiting.join(WAIT_S)
        assert waiting.is_alive() and calls == []
        run_dir.mkdir(parents=True)
        (run_dir / runs.FIT_DONE).write_text("done by the other job\n")
    waiting.join(5)
    assert not waiting.is_alive() and calls == []


def test_merging_records_waits_for_a_job_merging_into_the_same_file(tmp_path):
    path = tmp_path / "benchmarks.json"
    merge_into(path, [record("first", 1.0, "ms")])
    with exclusive(path):
        merging = started(lambda: merge_into(path, [record("second", 2.0, "ms")]))
        merging.join(WAIT_S)
        assert merging.is_alive()
        assert [r["name"] for r in json.loads(path.read_text())] == ["first"]
    merging.join(5)
    assert [r["name"] for r in json.loads(path.read_text())] == ["first", "second"]


def test_a_rerun_replaces_its_machines_record_and_keeps_anothers(tmp_path):
    import json

    path = tmp_path / "benchmarks.json"
    amd = {
        **record("latency_ms", 10.0, "ms"),
        "machine": "AMD EPYC (avx512_bf16), 2 cores, Python 3.11.7",
    }
    xeon = {
        **amd,
        "value": 7.0,
        "machine": "Intel(R) Xeon(R) Processor (amx_bf16), 2 cores, Python 3.11.7",
    }
    merge_into(path, [amd, xeon])
    merge_into(path, [{**amd, "value": 9.0, "machine": amd["machine"].replace("3.11.7", "3.11.9")}])
    found = {r["machine"][:5]: r["value"] for r in json.loads(path.read_text())}
    assert found == {"AMD E": 9.0, "Intel": 7.0}
