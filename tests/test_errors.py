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
