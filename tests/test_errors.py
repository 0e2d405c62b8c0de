"""The one rule for bad input and unwritable outputs (stereo_lightning/errors.py)."""

import errno
import os
from pathlib import Path

import pytest

from stereo_lightning.errors import (
    InputError,
    check_writable_folder,
    exit_on_input_error,
    unwritable,
)


def test_an_unwritable_output_folder_is_refused_before_any_work(tmp_path, monkeypatch):
    check_writable_folder(tmp_path / "new" / "deeper")  # the nearest existing folder decides
    monkeypatch.setattr(os, "access", lambda path, mode: False)  # root may write anywhere
    with pytest.raises(InputError, match=r"--out .*new: .* is not writable"):
        check_writable_folder(tmp_path / "new")


def test_a_write_error_is_one_line_and_exit_2_other_errors_are_not_hidden(capsys):
    @exit_on_input_error
    def full(kind):
        if kind == "disk":
            raise OSError(errno.ENOSPC, "No space left on device", "/data/x.png")
        raise OSError(errno.ENOENT, "No such file or directory", "/data/y.png")

    assert full("disk") == 2
    assert capsys.readouterr().err == "error: cannot write /data/x.png: No space left on device\n"
    with pytest.raises(FileNotFoundError):  # a bug, not the user's output: the traceback stays
        full("missing")
    assert unwritable(RuntimeError("wrapped")) is None


def test_a_file_where_the_output_folder_should_be_is_one_line(tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    with pytest.raises(InputError, match=r"a-file is a file, not a folder"):
        check_writable_folder(blocker / "out")

    @exit_on_input_error
    def save(where):
        where.mkdir(parents=True, exist_ok=True)  # EEXIST; open() under it would be ENOTDIR
        return 0

    assert save(blocker) == 2
    assert capsys.readouterr().err.strip().endswith("a file stands where a folder is needed")


def test_a_write_error_in_another_thread_is_kept_for_the_one_line_not_printed(capsys):
    import threading

    from stereo_lightning.tasks.cli import ThreadWriteErrors

    def logger_thread():  # TensorBoard's event writer on a full disk
        raise OSError(errno.ENOSPC, "No space left on device")

    before = threading.excepthook
    with ThreadWriteErrors() as threads:
        worker = threading.Thread(target=logger_thread)
        worker.start()
        worker.join()
    assert [e.errno for e in threads.found] == [errno.ENOSPC]
    assert "Traceback" not in capsys.readouterr().err
    assert threading.excepthook is before  # put back as it was


def test_a_short_write_of_the_receiver_cloud_is_a_full_disk_and_leaves_no_temporary(
    tmp_path, monkeypatch
):
    import numpy as np

    from stereo_lightning.studio.model_cloud import receiver_cloud, save_cloud

    def short_write(path, data):
        Path(path).write_bytes(b"\x93NUMPY")
        raise OSError("6112 requested and 0 written")  # numpy's words, no errno

    monkeypatch.setattr(np, "save", short_write)
    with pytest.raises(OSError) as error:
        save_cloud(receiver_cloud(), tmp_path)
    assert error.value.errno == errno.ENOSPC and unwritable(error.value) is error.value
    assert not list(tmp_path.iterdir())


# Jobs whose refusals another layer words: LightningCLI's parser and checks (the training
# jobs), and the render, whose workers report to their parent with exit 1.
OWN_HANDLERS = {"fit", "validate", "test", "predict", "render"}


def test_every_job_is_wrapped_in_the_one_handler():
    import importlib

    from stereo_lightning.console import JOBS

    for job, (module, _) in JOBS.items():
        if job in OWN_HANDLERS:
            continue
        main = importlib.import_module(module).main
        assert getattr(main, "guards_input_errors", False), f"{job}: main is not guarded"


def test_no_module_keeps_a_copy_of_the_rule():
    """One exit status, one base class, one parser, one handler: nothing redefines them."""
    import re

    from tests.helpers import REPO

    copies = re.compile(
        r"^EXIT_INPUT_ERROR = |^class InputError\(|^class OutputError\(|"
        r"^class _?OneLine\w*Parser\(argparse|except \([^)]*\bValueError\) as error:\n\s+print",
        re.M,
    )
    found = []
    for path in [*(REPO / "stereo_lightning").rglob("*.py"), *(REPO / "blender").glob("*.py")]:
        if path.name == "errors.py" and path.parent.name == "stereo_lightning":
            continue
        found += [
            f"{path.relative_to(REPO)}: {m.group(0)!r}" for m in copies.finditer(path.read_text())
        ]
    assert not found, found


def test_an_output_error_is_an_input_error_and_the_parser_refuses_in_one_line(capsys):
    from stereo_lightning.errors import OneLineParser, OutputError

    assert issubclass(OutputError, InputError)
    parser = OneLineParser(prog="stereo-lightning job")
    parser.add_argument("--count", type=int)
    with pytest.raises(SystemExit) as exit_info:
        parser.parse_args(["--count", "many"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("stereo-lightning job: argument --count")
