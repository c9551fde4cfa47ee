"""Atomic output: write to a temporary file beside the target, then rename.

A crash, a full disk or Ctrl-C never leaves a half-written file under the final
name, and an output path that is one of the inputs is refused before any work.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import signal
import threading
from collections.abc import Iterable, Iterator
from pathlib import Path

from printprep.errors import InputError

__all__ = ["atomic_output", "check_output_path", "check_readable", "output_folder", "signals_interrupt"]


def check_readable(path: Path) -> Path:
    """The path of an input file, or an InputError saying why it cannot be read."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file")
    if path.is_dir():
        raise InputError(f"{path}: is a directory, expected a file")
    if not os.access(path, os.R_OK):
        raise InputError(f"{path}: permission denied (not readable)")
    if path.stat().st_size == 0:
        raise InputError(f"{path}: the file is empty")
    return path


def output_folder(folder: Path) -> Path:
    """An output folder, created with its missing parents as ``mkdir -p`` would; an InputError
    when the path (or a parent) is a file, or the folder is not writable."""
    folder = Path(folder) if str(folder) else Path(".")
    for part in (folder, *folder.parents):
        if part.exists() and not part.is_dir():
            raise InputError(f"{part}: is a file, expected an output folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{folder}: could not create the output folder ({exc.strerror or exc})") from exc
    if not os.access(folder, os.W_OK):
        raise InputError(f"{folder}: output folder is not writable")
    return folder


def check_output_path(path: Path, *, inputs: Iterable[Path] = ()) -> Path:
    """Refuse an output file that is an input, is a folder, or whose folder is missing or not
    writable (a command given an output *folder* creates it: ``output_folder``)."""
    path = Path(path)
    for src in inputs:
        if Path(src).exists() and path.exists() and path.resolve() == Path(src).resolve():
            raise InputError(f"{path}: the output path is the input file; choose another name")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"{folder}: output folder does not exist")
    if not os.access(folder, os.W_OK):
        raise InputError(f"{folder}: output folder is not writable")
    if path.is_dir():
        raise InputError(f"{path}: is a directory, expected a file name")
    return path


@contextlib.contextmanager
def atomic_output(path: Path) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; rename it to ``path`` on success.

    On any exception (KeyboardInterrupt included) the temporary file is removed and
    the final name is left as it was.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    with signals_interrupt():
        tmp = _create_temporary(folder, path.name)
        try:
            yield tmp
            os.chmod(tmp, 0o644)
            os.replace(tmp, path)
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            raise InputError(f"{path}: could not write ({exc.strerror or exc})") from exc
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        finally:
            _WRITING.discard(tmp)


# The temporary files being written. The signal handler removes them itself: a KeyboardInterrupt raised
# in contextlib's own code (entering or leaving the ``with``, before the generator is resumed) would
# otherwise skip the clean-up above and leave one behind.
_WRITING: set[Path] = set()


def _create_temporary(folder: Path, name: str) -> Path:
    """A new empty file ``.<name>.<random>.part`` in ``folder``, registered in _WRITING before it exists
    (tempfile.mkstemp would leave it behind when the interrupt lands between its open and its return)."""
    while True:
        tmp = folder / f".{name}.{secrets.token_hex(4)}.part"
        _WRITING.add(tmp)
        try:
            os.close(os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600))
            return tmp
        except FileExistsError:
            _WRITING.discard(tmp)
        except BaseException:  # an OSError created nothing; an interrupt's handler has removed it
            _WRITING.discard(tmp)
            raise


def _interrupt(signum: int, frame: object) -> None:
    for tmp in list(_WRITING):
        tmp.unlink(missing_ok=True)
    raise KeyboardInterrupt


@contextlib.contextmanager
def signals_interrupt() -> Iterator[None]:
    """While a file is written (or a batch waits for its workers), SIGINT and SIGTERM raise
    KeyboardInterrupt (so the temporary file is removed, the summary written) instead of ending
    the process where it stands."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    # the handlers in place are recorded before any is replaced: a signal that lands between two
    # installations then still finds them put back
    old = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        for sig in old:
            signal.signal(sig, _interrupt)
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, signal.SIG_DFL if handler is None else handler)  # None: installed outside Python
