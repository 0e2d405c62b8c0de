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
