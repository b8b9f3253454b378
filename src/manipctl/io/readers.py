"""One checked reader per file format that manipctl reads back.

Every file a user hands to manipctl (a saved run's ``trajectory.npz`` and
``metrics.json``, ``identified.json``, a recording's CSV, a sweep folder's design
and chunk tables, a scenario's TOML, a law's ``.py``) is read here, and nothing
else in the package opens such a file itself. Whatever goes wrong in a read (the
file is missing or unreadable, it is not in its format, its text is not UTF-8, a
field is missing or of the wrong type or shape, arrays that belong together differ
in length) is one :class:`~manipctl.errors.InputError` whose line names the file,
and the field where there is one: ``"runs/x/trajectory.npz: not a saved
trajectory (truncated or not an .npz: File is not a zip file)"``.

The readers check the *format*; what the values mean (a joint count that matches
the robot, positive masses) is checked by the code that uses them.
"""

from __future__ import annotations

import csv
import io
import json
import sys
import tomllib
import traceback
import zipfile
from pathlib import Path

import numpy as np

from ..errors import InputError, shown

__all__ = [
    "read_bytes",
    "read_text",
    "read_json",
    "read_npz",
    "read_csv",
    "read_toml",
    "read_table",
    "import_file",
    "field",
    "check_count",
]

#: the largest number of floats an option may make manipctl allocate at once
#: (2**31 floats: 16 GiB); a larger request is an InputError naming the option
MAX_FLOATS = 2**31


def read_bytes(path) -> bytes:
    """The bytes of ``path``; a missing, unreadable or non-regular file is an InputError."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: no such file")
    if p.is_dir():
        raise InputError(f"{p}: is a folder, expected a file")
    try:
        return p.read_bytes()
    except OSError as exc:
        raise InputError(f"{p}: cannot read ({exc.strerror or exc})") from None


def read_text(path, what: str = "text") -> str:
    """``path`` decoded as UTF-8 (a leading byte-order mark is dropped). A binary
    file (a NUL byte) or bytes that are not UTF-8 are an InputError giving the line
    and the byte, e.g. a CSV saved in Latin-1."""
    data = read_bytes(path)
    if b"\x00" in data[:65536]:
        raise InputError(f"{path}: a binary file, expected {what} (UTF-8)")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise InputError(
            f"{path}: line {line}: byte 0x{data[exc.start]:02x} is not UTF-8; "
            f"expected {what} in UTF-8 (re-save it as UTF-8)"
        ) from None
    return text


def read_json(path, what: str = "a JSON document"):
    """The JSON document in ``path``; text that is not JSON is an InputError with
    its line and column."""
    text = read_text(path, "JSON")
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(
            f"{path}: line {exc.lineno} column {exc.colno}: not JSON ({exc.msg}); "
            f"expected {what}"
        ) from None
    except RecursionError:
        raise InputError(f"{path}: nested too deeply; expected {what}") from None


def field(doc, key: str, kind, path, what: str | None = None):
    """``doc[key]`` checked to be a ``kind`` (a type or a tuple of types; ``float``
    accepts ints too, never bools); missing or mistyped is an InputError naming
    ``path`` and ``key``."""
    if not isinstance(doc, dict):
        raise InputError(f"{path}: expected a JSON object, got {type(doc).__name__}")
    if key not in doc:
        raise InputError(f"{path}: {key}: missing; expected {what or _kind_name(kind)}")
    value = doc[key]
    kinds = kind if isinstance(kind, tuple) else (kind,)
    if float in kinds:
        kinds = (*kinds, int)
    if isinstance(value, bool) and bool not in kinds:
        ok = False
    else:
        ok = isinstance(value, kinds)
    if not ok:
        raise InputError(
            f"{path}: {key}: expected {what or _kind_name(kind)}, "
            f"got {type(value).__name__} {shown(value)}"
        )
    return value


def _kind_name(kind) -> str:
    names = {dict: "an object", list: "a list", str: "a string", float: "a number",
             int: "an integer", bool: "true or false", type(None): "null"}  # fmt: skip
    kinds = kind if isinstance(kind, tuple) else (kind,)
    return " or ".join(names.get(k, k.__name__) for k in kinds)


def read_npz(path, required=(), what: str = "arrays") -> dict[str, np.ndarray]:
    """The arrays of the ``.npz`` file ``path`` (no pickled objects), each checked
    to be a numeric array; every name of ``required`` must be present. A truncated
    or foreign file is an InputError."""
    data = read_bytes(path)
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            arrays = {}
            for k in z.files:
                a = z[k]
                if a.dtype.kind not in "fiub":
                    raise InputError(f"{path}: {k}: expected numbers, got {a.dtype} values")
                arrays[k] = a
    except InputError:
        raise
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError, zipfile.LargeZipFile) as exc:
        raise InputError(
            f"{path}: not a readable .npz of {what} (truncated or another format: {exc})"
        ) from None
    missing = [k for k in required if k not in arrays]
    if missing:
        raise InputError(f"{path}: {missing[0]}: missing; expected the arrays {', '.join(required)}")
    return arrays


def read_csv(path, what: str = "a CSV table") -> tuple[list[str], list[list[str]]]:
    """The header (stripped names) and the rows of a CSV file. An empty file, a
    repeated column name or a row whose length differs from the header's is an
    InputError naming the line."""
    text = read_text(path, what)
    try:
        rows = list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as exc:
        raise InputError(f"{path}: not CSV ({exc}); expected {what}") from None
    rows = [r for r in rows if r]  # blank lines
    if not rows:
        raise InputError(f"{path}: empty file; expected {what} with a header")
    header = [h.strip() for h in rows[0]]
    seen: set = set()
    for h in header:
        if not h:
            raise InputError(f"{path}: header: an empty column name")
        if h in seen:
            raise InputError(f"{path}: header: column {h} appears twice")
        seen.add(h)
    for r, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise InputError(
                f"{path}: line {r}: expected {len(header)} values like the header, got {len(row)}"
            )
    return header, rows[1:]


def read_toml(path, what: str = "a TOML file", shown: str | None = None) -> dict:
    """The TOML document in ``path``; a syntax error is an InputError with its line.
    ``shown`` names the file in the error instead of its path (scenario and sweep
    files are named by their file name)."""
    try:
        text = read_text(path, what)
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{shown or path}: not valid TOML: {exc}") from None
    except InputError as exc:
        if shown is None:
            raise
        raise InputError(f"{shown}{str(exc)[len(str(path)):]}") from None


def read_table(path) -> list[dict]:
    """The rows of a table that manipctl wrote (a sweep chunk or runs table:
    Parquet, or CSV where pyarrow is missing) as dicts."""
    p = Path(path)
    if p.suffix == ".parquet":
        read_bytes(p)  # missing, unreadable
        try:
            import pyarrow.parquet as pq

            return pq.read_table(p).to_pylist()
        except ImportError:  # pragma: no cover - pyarrow is in the sweep extra
            raise InputError(f"{p}: needs pyarrow to read (pip install manipctl[sweep])") from None
        except Exception as exc:  # noqa: BLE001 (pyarrow raises ArrowInvalid, OSError, ...)
            raise InputError(f"{p}: not a readable Parquet table ({exc})") from None
    header, rows = read_csv(p, "a table")
    return [{k: _num(v) for k, v in zip(header, r, strict=True)} for r in rows]


def _num(v: str):
    try:
        return float(v) if "." in v or "e" in v or v in ("nan", "inf", "-inf") else int(v)
    except ValueError:
        return v


def import_file(path, what: str = "--law"):
    """The module in the Python file ``path``, run once. A syntax error, or any
    exception its top level raises, is an InputError naming the file and the line."""
    import importlib.util

    p = Path(path)
    source = read_text(p, "Python source")
    try:
        code = compile(source, str(p), "exec")
    except SyntaxError as exc:
        raise InputError(f"{what}: {p}:{exc.lineno}: syntax error: {exc.msg}") from None
    name = f"manipctl_user_{abs(hash(str(p.resolve())))}"
    spec = importlib.util.spec_from_file_location(name, p)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses and pickling look modules up by name
    try:
        exec(code, module.__dict__)
    except BaseException as exc:
        sys.modules.pop(name, None)
        if isinstance(exc, KeyboardInterrupt):
            raise
        if isinstance(exc, SystemExit):  # a law file does not end manipctl
            raise InputError(f"{what}: {p}:{line_in(exc, p)}: called sys.exit({exc.code!r}) at import; "
                             "expected a module that defines its law") from None  # fmt: skip
        raise InputError(f"{what}: {p}:{line_in(exc, p)}: raised {describe(exc)} at import") from None
    return module


def line_in(exc: BaseException, path) -> str:
    """The line of ``path`` where ``exc`` was raised, or passed through ("?" if none)."""
    target = str(Path(path))
    line = "?"
    for frame in traceback.extract_tb(exc.__traceback__):
        if frame.filename == target or Path(frame.filename).name == Path(target).name:
            line = str(frame.lineno)
    return line


def describe(exc: BaseException) -> str:
    """``TypeName: message`` on one line."""
    msg = " ".join(str(exc).split())
    if len(msg) > 200:
        msg = msg[:197] + "..."
    return f"{type(exc).__name__}: {msg}" if msg else type(exc).__name__


def check_count(count, what: str, limit: int = MAX_FLOATS, unit: str = "floats") -> int:
    """``count`` (what an option makes manipctl allocate) checked against ``limit``
    before any work: larger is an InputError naming the option and the size."""
    count = int(count)
    if count > limit:
        if unit == "floats":
            raise InputError(
                f"{what}: would need {count:.3g} {unit} ({count * 8 / 2**30:.3g} GiB); at most "
                f"{limit:.3g} {unit} ({limit * 8 / 2**30:.3g} GiB): choose a smaller value"
            )
        raise InputError(f"{what}: would need {count:.3g} {unit}; at most {limit:.3g}: choose a smaller value")
    return count
