"""Output files and folders that are checked before the work starts and written atomically."""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO

from .errors import FtqpError, InputError, OutputError

__all__ = ["atomic_savefig", "atomic_write", "atomic_write_text", "check_new_output_dir", "check_output_dir",
           "output_dir", "staged_files", "staged_output_dir"]


def check_output_dir(path) -> Path:
    """Check, leaving nothing behind, that files can be written into the folder ``path``.

    ``path`` may be a folder (a probe file is created in it and removed) or
    missing and creatable (it is created and removed). The folder itself is
    made by :func:`output_dir` when the first file goes into it.

    Raises
    ------
    InputError
        ``path`` is a file, or cannot be created or written, with the reason.
    """
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise InputError(f"output path {str(out)!r} exists and is not a directory")
    if not out.is_dir():
        _check_creatable(out)
        return out
    try:
        with tempfile.NamedTemporaryFile(dir=out, prefix=".ftqp-probe-", delete=True):
            pass
    except OSError as exc:
        raise InputError(f"output directory {str(out)!r} is not writable: {exc.strerror or exc}") from None
    return out


def _check_creatable(out: Path) -> None:
    """Create the missing folders of ``out`` and remove them again: the test that holds on every filesystem.

    Permission bits alone do not say it (root, read-only mounts, /proc).
    """
    absent = _missing(out)
    existing = next((p for p in out.absolute().parents if p.exists()), None)
    if existing is not None and not existing.is_dir():
        raise InputError(f"cannot create output directory {str(out)!r}: {str(existing)!r} is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create output directory {str(out)!r}: {exc.strerror or exc}") from None
    finally:
        _remove_empty(absent)


@contextlib.contextmanager
def output_dir(path) -> Iterator[Path]:
    """The folder ``path`` for the body to write files into, created (with its parents) if missing.

    When the body raises (an error, Ctrl-C), the folders this call created are
    removed again if they are still empty: a failed write leaves no empty
    folder behind. An ``OSError`` becomes :class:`~ftqp.errors.OutputError`, one line.
    """
    out = Path(path)
    absent = _missing(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        _remove_empty(absent)
        raise OutputError(f"cannot create output directory {str(out)!r}: {exc.strerror or exc}") from exc
    try:
        yield out
    except BaseException as exc:
        _remove_empty(absent)
        if isinstance(exc, OSError) and not isinstance(exc, FtqpError):
            raise OutputError(f"cannot write into {str(out)!r}: {_reason(exc)}") from exc
        raise


def _missing(out: Path) -> list[Path]:
    """The folders of ``out`` and its parents that do not exist yet, deepest first (what a mkdir would create)."""
    return [p for p in (out.absolute(), *out.absolute().parents) if not p.exists()]


def _remove_empty(created: list[Path]) -> None:
    """Remove the folders of ``created`` (deepest first) that exist and are empty."""
    for folder in created:
        try:
            folder.rmdir()
        except OSError:  # not empty, or gone: what is left stays
            return


def atomic_write(path, write: Callable[[IO], None], binary: bool = False, fsync: bool = True) -> Path:
    """Write a file through ``write(fileobj)`` under a temporary name, then rename it to ``path``.

    The temporary file is removed if ``write`` raises (an error, Ctrl-C);
    ``path`` then does not change. ``fsync=False`` leaves the flush to disk to
    the system, for files that are written again after a crash anyway.

    Raises
    ------
    OutputError
        The file cannot be written (a missing folder, a full disk, no permission),
        one line with the reason; ``path`` is as it was.
    """
    path = Path(path)
    # Mode 0o666 with O_EXCL: the permissions open() would give (the umask applies), without touching the
    # process's umask, and no other writer can share the temporary name.
    tmp = path.parent / f".{path.name}.{secrets.token_hex(6)}.tmp"
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    except OSError as exc:
        exc.filename = str(path)  # the file asked for, not its temporary name
        raise OutputError(f"cannot write {str(path)!r}: {exc.strerror or exc}") from exc
    try:
        with os.fdopen(fd, "wb" if binary else "w", **({} if binary else {"newline": "", "encoding": "utf-8"})) as f:
            write(f)
            f.flush()
            if fsync:
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and not isinstance(exc, FtqpError):
            if getattr(exc, "filename", None) == str(tmp):
                exc.filename = str(path)
            # From the OSError: a caller that writes a set of files reports the reason for the whole set.
            raise OutputError(f"cannot write {str(path)!r}: {exc.strerror or exc}") from exc
        raise
    return path


def atomic_write_text(path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` through :func:`atomic_write`."""
    return atomic_write(path, lambda f: f.write(text))


def atomic_savefig(fig, path, **savefig) -> Path:
    """Save the matplotlib figure ``fig`` as ``path`` through :func:`atomic_write`, in the format of its suffix."""
    path = Path(path)
    savefig.setdefault("format", path.suffix.lstrip(".") or "png")
    return atomic_write(path, lambda f: fig.savefig(f, **savefig), binary=True)


@contextlib.contextmanager
def staged_files(folder, names) -> Iterator[dict[str, Path]]:
    """Temporary paths in ``folder`` for the files ``names``, renamed into place together when the body returns.

    The body writes each file it produces to its temporary path (a name it
    leaves unwritten keeps its previous file). When the body raises (an error,
    Ctrl-C), every temporary file is removed and the previous files stay: a
    failure never leaves a new table beside an old text. An ``OSError`` becomes
    :class:`~ftqp.errors.OutputError`.
    """
    folder = Path(folder)
    token = secrets.token_hex(6)
    # The final name last: writers that read the format from the suffix (savefig, gzip) see the real one.
    parts = {name: folder / f".tmp-{token}-{name}" for name in names}
    try:
        try:
            yield parts
            for name, part in parts.items():
                if part.exists():
                    os.replace(part, folder / name)
        except OSError as exc:
            if isinstance(exc, FtqpError) and not isinstance(exc, OutputError):
                raise
            # atomic_write's OutputError too: it names a temporary file, this message the folder.
            raise OutputError(f"cannot write into {str(folder)!r}: {_reason(exc, parts)}") from _root(exc)
    finally:
        for part in parts.values():
            with contextlib.suppress(OSError):
                part.unlink()


def check_new_output_dir(path, overwrite: bool = False) -> Path:
    """Check, leaving nothing behind, that a run may write its whole result set as the folder ``path``.

    ``path`` may be absent or an empty folder; a non-empty folder only with
    ``overwrite`` (it is then replaced as a whole). Its parent must be a
    writable folder, or creatable.

    Raises
    ------
    InputError
        ``path`` is a file, a non-empty folder without ``overwrite``, or its
        parent cannot be written.
    """
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise InputError(f"output path {str(out)!r} exists and is not a directory")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise InputError(f"output directory {str(out)!r} is not empty: pass --overwrite to replace it, "
                         "or choose another --out")
    _check_creatable(out)
    return out


@contextlib.contextmanager
def staged_output_dir(path, overwrite: bool = False) -> Iterator[Path]:
    """Write a result set into a temporary sibling of ``path``, then rename it into place.

    The body writes into the yielded folder. When it returns, the folder
    becomes ``path`` (a previous ``path`` is replaced only with ``overwrite``);
    when it raises (an error, Ctrl-C), the temporary folder is removed and
    ``path`` is as it was. An ``OSError`` while writing or renaming becomes
    :class:`~ftqp.errors.OutputError`, one line.
    """
    out = check_new_output_dir(path, overwrite)
    parents = _missing(out.absolute().parent)
    try:
        out.absolute().parent.mkdir(parents=True, exist_ok=True)
        stage = out.absolute().parent / f".{out.name}.{secrets.token_hex(6)}.partial"
        stage.mkdir(0o777)  # the umask applies, as for any new folder
    except OSError as exc:
        _remove_empty(parents)
        raise OutputError(f"cannot create output directory {str(out)!r}: {exc.strerror or exc}") from None
    try:
        try:
            yield stage
        except OSError as exc:
            raise OutputError(f"cannot write the results into {str(out)!r}: {_reason(exc)}") from None
        _replace_dir(stage, out, overwrite)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
        _remove_empty(parents)  # the folders made for a result set that did not arrive


def _replace_dir(stage: Path, out: Path, overwrite: bool) -> None:
    old = None
    try:
        if out.exists():
            if any(out.iterdir()) and not overwrite:
                raise InputError(f"output directory {str(out)!r} was filled while the run went on: results not saved")
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".old", dir=out.absolute().parent))
            os.replace(out, old / "previous")
        os.replace(stage, out)
    except OSError as exc:
        if old is not None and (old / "previous").exists() and not out.exists():
            os.replace(old / "previous", out)  # put the previous result set back
        raise OutputError(f"cannot move the results into {str(out)!r}: {_reason(exc)}") from None
    finally:
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


def _root(exc: OSError) -> OSError:
    """The OSError that says why: an OutputError of these helpers is raised from it."""
    while isinstance(exc, OutputError) and isinstance(exc.__cause__, OSError):
        exc = exc.__cause__
    return exc


def _reason(exc: OSError, parts: dict[str, Path] | None = None) -> str:
    """Why ``exc`` happened, in a few words: the OSError's reason and file (its final name, not a temporary one)."""
    exc = _root(exc)
    names = {str(part): name for name, part in (parts or {}).items()}
    filename = getattr(exc, "filename", None)
    where = f" ({names.get(str(filename), filename)})" if filename else ""
    return f"{exc.strerror or exc}{where}"
