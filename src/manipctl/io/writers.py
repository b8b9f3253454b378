"""The writers: every file and run folder manipctl writes goes through here.

- :func:`write_atomic` writes one file through a temporary sibling and a rename:
  a process killed while writing leaves the old file or the new one, never half,
  and a failed write (a full disk) leaves the old file and no temporary.
- :func:`run_folder` writes a whole folder (a saved run) into a temporary sibling
  and renames it into place, under a lock on the parent folder: two processes
  saving the same run leave one complete run (the later one), never half of each,
  and a full disk leaves the previous run as it was.
- :func:`output_folder` checks (and makes) an output folder before any work.
- :func:`remove_stale` removes the temporaries of writers that were killed while
  writing (their process is gone); both writers call it on the folder they write in.

A write that fails for a reason of the machine (no space left, a read-only file
system, no permission) is an :class:`~manipctl.errors.InputError` naming the path
and the reason: one line, exit code 2 from the CLI.
"""

from __future__ import annotations

import errno
import json
import math
import os
import re
import secrets
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

from ..errors import InputError

try:  # POSIX; elsewhere two writers of one folder are not serialized
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None

__all__ = ["write_atomic", "write_json", "jsonable", "run_folder", "output_folder", "disk_error",
           "remove_stale"]  # fmt: skip

#: errno values that are the machine's, not a bug: reported as one line
MACHINE_ERRORS = {errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM, errno.EIO,
                  errno.EFBIG, errno.ENAMETOOLONG}  # fmt: skip


def disk_error(path, exc: OSError) -> InputError:
    """The one-line error for an OSError met while writing ``path``."""
    reason = exc.strerror or str(exc)
    more = " (the previous contents are kept)" if exc.errno in (errno.ENOSPC, errno.EDQUOT) else ""
    return InputError(f"{path}: cannot write: {reason}{more}")


def _remove(path: Path) -> None:
    try:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink(missing_ok=True)
    except OSError:
        pass


#: the temporaries of the writers: write_atomic's ``.NAME.PID.HEX.tmp``, run_folder's
#: ``.NAME.tmp-PID-HEX`` and ``.NAME.old-PID-HEX``
_TEMPORARY = re.compile(r"^\.(?P<name>.+?)(?:\.(?P<pid1>\d+)\.[0-9a-f]+\.tmp|"
                        r"\.(?P<kind>tmp|old)-(?P<pid2>\d+)-[0-9a-f]+)$")  # fmt: skip


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # another user's process: alive
        return True
    return True


def remove_stale(folder) -> list[Path]:
    """Remove the writers' temporaries in ``folder`` whose process is gone (killed
    while saving, e.g. by kill -9); returns what was removed. A previous run that
    such a process had moved aside (``.NAME.old-...``) and not yet replaced is put
    back as NAME instead. A temporary of a live process is left alone."""
    removed = []
    try:
        entries = list(Path(folder).iterdir())
    except OSError:
        return removed
    for entry in entries:
        m = _TEMPORARY.match(entry.name)
        if m is None or _alive(int(m["pid1"] or m["pid2"])):
            continue
        final = entry.with_name(m["name"])
        if m["kind"] == "old" and not final.exists():
            try:
                os.rename(entry, final)  # the previous run, moved aside and never replaced
                continue
            except OSError:
                pass
        _remove(entry)
        removed.append(entry)
    return removed


def write_atomic(path, text: str | bytes) -> Path:
    """Write ``text`` (or bytes) to ``path`` through a temporary file beside it and a
    rename, so a process killed while writing leaves the old file or the new one,
    never half; a failed write leaves the old file and removes the temporary."""
    path = Path(path)
    remove_stale(path.parent)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(3)}.tmp")
    try:
        if isinstance(text, bytes):
            tmp.write_bytes(text)
        else:
            tmp.write_text(text)
        os.replace(tmp, path)
    except OSError as exc:
        _remove(tmp)
        if exc.errno in MACHINE_ERRORS:
            raise disk_error(path, exc) from None
        raise
    return path


def jsonable(obj):
    """``obj`` as JSON can hold it, the one conversion of the package: dicts (keys
    as strings), lists and tuples, NumPy arrays and scalars, and NaN or inf as null
    (JSON has no such numbers)."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    try:
        import numpy as np
    except ImportError:  # pragma: no cover
        np = None
    if np is not None and isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if np is not None and isinstance(obj, np.bool_):
        return bool(obj)
    if np is not None and isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, float) or (np is not None and isinstance(obj, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json(path, doc, indent: int = 1) -> Path:
    """``doc`` (through :func:`jsonable`) as strict JSON into ``path``, atomically."""
    return write_atomic(path, json.dumps(jsonable(doc), indent=indent, allow_nan=False) + "\n")


@contextmanager
def _locked(folder: Path):
    """An exclusive lock on ``folder`` (flock on the open folder; released when the
    holder exits, however it exits: no stale lock files)."""
    if fcntl is None:  # pragma: no cover
        yield
        return
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # a folder that cannot be opened: the renames alone
        yield
        return
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
        except OSError:  # a file system without locks (some network mounts)
            pass
        yield
    finally:
        os.close(fd)  # releases the lock


def _carry(final: Path, tmp: Path, carry) -> None:
    """Copy what ``final`` holds (where ``carry(name)``) into ``tmp``; a folder that
    another writer swaps away meanwhile leaves less to carry, never an error."""
    try:
        entries = list(final.iterdir()) if final.is_dir() else []
    except FileNotFoundError:
        return
    for entry in entries:
        if entry.name.startswith(".") or (carry is not None and not carry(entry.name)):
            continue
        try:
            if entry.is_dir():
                shutil.copytree(entry, tmp / entry.name, symlinks=True)
            else:
                shutil.copy2(entry, tmp / entry.name, follow_symlinks=False)
        except FileNotFoundError:  # swapped away meanwhile
            continue
        except shutil.Error:  # part of a folder swapped away meanwhile
            continue


@contextmanager
def run_folder(path, carry=None):
    """Write the folder ``path`` whole: the block writes into the yielded temporary
    sibling (``.NAME.tmp-PID-XXXXXX``), which then replaces ``path`` by renames
    under a lock on the parent. What the previous ``path`` held beside the files the
    block writes is carried over first (copied) where ``carry(name)`` is true (the
    default carries everything: a folder is never emptied of a user's files); the
    block's own files then replace their old copies.

    If the block raises (a full disk, an interruption), the temporary is removed and
    ``path`` is untouched. A reader that opens ``path`` during the swap (two
    renames) may find it missing for that instant, never half written."""
    final = Path(path).absolute()
    if final.name in ("", ".", "..") or final.resolve() == Path.cwd().resolve():
        raise InputError(f"{path}: cannot replace the current folder (or a root) with a run; "
                         "expected a folder for the run, e.g. results/NAME")  # fmt: skip
    parent = final.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise disk_error(parent, exc) from None
    if final.is_file():  # (one test: exists-then-is_dir races with another writer's swap)
        raise InputError(f"{final}: is a file, expected a folder")
    with _locked(parent):  # (not while another writer swaps: its .old is then its own)
        remove_stale(parent)
    token = f"{os.getpid()}-{secrets.token_hex(3)}"
    tmp = parent / f".{final.name}.tmp-{token}"
    try:
        tmp.mkdir()
        _carry(final, tmp, carry)
        yield tmp
    except BaseException as exc:
        _remove(tmp)
        if isinstance(exc, OSError) and exc.errno in MACHINE_ERRORS:
            raise disk_error(final, exc) from None
        raise
    old = parent / f".{final.name}.old-{token}"
    try:
        with _locked(parent):
            if final.is_dir():
                os.rename(final, old)
            os.rename(tmp, final)
    except OSError as exc:
        _remove(tmp)
        if old.exists() and not final.exists():
            os.rename(old, final)  # put the previous run back
        if exc.errno in MACHINE_ERRORS:
            raise disk_error(final, exc) from None
        raise
    _remove(old)


def output_folder(directory, create: bool = True) -> Path:
    """``directory`` made (with its parents), or an ``InputError`` naming it. With
    ``create=False`` only checks that it could be made and written (nothing is
    created: the CLI checks --out before any work, and bad input leaves no folder)."""
    path = Path(directory)
    if path.exists() and not path.is_dir():
        raise InputError(f"--out: {str(path)!r} is a file, expected a folder")
    anchor = path
    while not anchor.exists():
        anchor = anchor.parent
    if not anchor.is_dir():
        raise InputError(f"--out: {str(path)!r} lies under the file {str(anchor)!r}")
    try:  # a real try (root passes os.access even where the kernel says no, e.g. /proc)
        os.rmdir(tempfile.mkdtemp(prefix=".manipctl-", dir=anchor))
    except OSError as exc:
        raise InputError(f"--out: cannot write into {str(anchor)!r}: {exc.strerror or exc}") from None
    if not create:
        return path
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"--out: cannot write into {str(path)!r}: {exc.strerror or exc}") from None
    return path
