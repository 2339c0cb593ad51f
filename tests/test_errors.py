"""Tests of the exception tree: the file errors share one base that builds their message once."""

from __future__ import annotations

import pickle

import pytest

from fnftsm import errors
from fnftsm.errors import FileError, FnftsmError, InputFileError, OutputError, ReportInputError, ResultFileError

FILE_ERRORS = [
    (errors.OutputError, OSError, "output '/x/y' is not writable; pick another directory"),
    (errors.InputFileError, OSError, "input '/x/y' is not writable; pick another directory"),
    (errors.ReportInputError, ValueError, "'/x/y' is not writable; pick another directory"),
    (
        errors.ResultFileError,
        ValueError,
        "'/x/y' is not a readable saved Result: is not writable; pick another directory",
    ),
    (errors.StudyFileError, ValueError, "study file '/x/y' is not writable; pick another directory"),
]


@pytest.mark.parametrize(("cls", "builtin", "message"), FILE_ERRORS, ids=lambda x: getattr(x, "__name__", ""))
def test_file_errors_share_one_base(cls: type[FileError], builtin: type, message: str) -> None:
    """Each file error is a FileError (and its built-in) with path, reason and fix; str() is its one message."""
    err = cls("/x/y", "is not writable", "pick another directory")
    assert isinstance(err, FileError) and isinstance(err, FnftsmError) and isinstance(err, builtin)
    assert (err.path, err.reason, err.fix) == ("/x/y", "is not writable", "pick another directory")
    assert str(err) == message and err.args == (message,)
    back = pickle.loads(pickle.dumps(err))  # e.g. raised in a worker process
    assert type(back) is cls and str(back) == message and back.path == err.path


def test_file_error_defaults_name_the_fix() -> None:
    """Result and study files say how to get a valid one when no fix is given."""
    assert str(ResultFileError("r.npz", "it is truncated")).endswith("; load files written by Result.save")
    assert str(errors.StudyFileError("s.json", "is empty")).endswith("; pass a file written by StudyResult.to_json")


def test_file_errors_are_caught_as_their_builtins() -> None:
    """Code that catches OSError or ValueError keeps catching them."""
    with pytest.raises(OSError, match="output 'o'"):
        raise OutputError("o", "is a file", "pass a directory")
    with pytest.raises(OSError, match="input 'i'"):
        raise InputFileError("i", "is a FIFO", "pass a regular file")
    with pytest.raises(ValueError, match="'r' holds nothing"):
        raise ReportInputError("r", "holds nothing fnftsm wrote", "pass an output directory")


def test_simulation_interrupted_is_an_interrupt_and_an_fnftsm_error() -> None:
    """SimulationInterrupted is caught by ``except KeyboardInterrupt``, ``except FnftsmError`` and ``except Exception``.

    What its docstring states (it used to claim that ``except Exception`` does not catch it): a handler that
    must let interrupts through has to catch ``KeyboardInterrupt`` first.
    """
    from fnftsm.errors import SimulationInterrupted

    caught = []
    for handler in (KeyboardInterrupt, FnftsmError, Exception):
        try:
            raise SimulationInterrupted(1.5, "SIGTERM")
        except handler as exc:  # an uncaught one would end the test with an error
            caught.append((handler, type(exc), exc.signal_name))
    assert [c[0] for c in caught] == [KeyboardInterrupt, FnftsmError, Exception]
    assert all(c[1] is SimulationInterrupted and c[2] == "SIGTERM" for c in caught)
