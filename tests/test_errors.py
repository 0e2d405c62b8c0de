"""The one rule for bad input and unwritable outputs (stereo_lightning/errors.py)."""

import errno
import os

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
