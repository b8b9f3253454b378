"""The building blocks of manipctl's file formats (scenario and sweep TOML).

Each format is a pydantic v2 model (:mod:`manipctl.scenarios.schema`,
:mod:`manipctl.sweep`) made of :class:`FileModel` tables and the field types
below. :func:`validate` turns pydantic's list of errors into the project's one
bad-input error: one line, the dotted path of the field as the user wrote it
(``controller.Kp``, ``claims[1].other``), and what was expected.

Numbers may be written as TOML numbers or as short expressions in ``pi``, e.g.
``"pi/4"`` or ``"-2*pi/3"``; they are finite floats after validation.
"""

from __future__ import annotations

import ast
import math
import operator
from typing import Annotated, Union

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationError,
    WithJsonSchema,
    model_validator,
)
from pydantic_core import PydanticCustomError

from ..errors import InputError

__all__ = [
    "FileModel",
    "Number",
    "Positive",
    "NonNegative",
    "Vector",
    "Gain",
    "Window",
    "Count",
    "Seed",
    "Text",
    "Flag",
    "tagged",
    "fail",
    "validate",
    "number",
    "dotted",
]

_OPS = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
    ast.Pow: operator.pow,
    ast.USub: operator.neg,
    ast.UAdd: operator.pos,
}


def _eval_expr(node):
    if isinstance(node, ast.Expression):
        return _eval_expr(node.body)
    if (
        isinstance(node, ast.Constant)
        and isinstance(node.value, (int, float))
        and not isinstance(node.value, bool)
    ):
        return float(node.value)
    if isinstance(node, ast.Name) and node.id == "pi":
        return math.pi
    if isinstance(node, ast.BinOp) and type(node.op) in _OPS:
        return _OPS[type(node.op)](_eval_expr(node.left), _eval_expr(node.right))
    if isinstance(node, ast.UnaryOp) and type(node.op) in _OPS:
        return _OPS[type(node.op)](_eval_expr(node.operand))
    raise ValueError


def fail(kind: str, message: str, key: str | None = None) -> PydanticCustomError:
    """A validation error with a ready message (braces in it are kept as they
    are); ``key``, if given, is the key of the table that the message is about."""
    ctx = {"msg": message} if key is None else {"msg": message, "key": key}
    return PydanticCustomError(kind, "{msg}", ctx)


def _number(value) -> float:
    """A finite float from a TOML number or a ``pi`` expression string."""
    if isinstance(value, bool):
        raise fail("number", f"expected a number, got {value!r}")
    if isinstance(value, (int, float)):
        v = float(value)
    elif isinstance(value, str):
        try:
            v = _eval_expr(ast.parse(value.strip(), mode="eval"))
        except (SyntaxError, ValueError, ZeroDivisionError, OverflowError, RecursionError):
            raise fail(
                "number", f'expected a number or an expression in pi such as "pi/4", got {value!r}'
            ) from None
    else:
        raise fail("number", f"expected a number, got {_shown(value)}")
    if not math.isfinite(v):
        raise fail("number", f"expected a finite number, got {value!r}")
    return v


def number(field_name: str, value) -> float:
    """:data:`Number` outside a model: a finite float, or InputError naming ``field_name``."""
    try:
        return _number(value)
    except PydanticCustomError as exc:
        raise InputError(f"{field_name}: {exc.context['msg']}") from None


def _positive(v: float) -> float:
    if not v > 0:
        raise fail("positive", f"expected a positive number, got {v:g}")
    return v


def _non_negative(v: float) -> float:
    if not v >= 0:
        raise fail("non_negative", f"expected a number >= 0, got {v:g}")
    return v


_NUMBER_SCHEMA = {
    "anyOf": [
        {"type": "number"},
        {"type": "string", "description": 'an expression in pi, e.g. "pi/4" or "-2*pi/3"'},
    ]
}

#: a finite number (a TOML number or an expression in pi)
Number = Annotated[float, BeforeValidator(_number), WithJsonSchema(_NUMBER_SCHEMA)]
#: a number > 0
Positive = Annotated[
    float,
    BeforeValidator(_number),
    AfterValidator(_positive),
    WithJsonSchema({**_NUMBER_SCHEMA, "description": "a number > 0"}),
]
#: a number >= 0
NonNegative = Annotated[
    float,
    BeforeValidator(_number),
    AfterValidator(_non_negative),
    WithJsonSchema({**_NUMBER_SCHEMA, "description": "a number >= 0"}),
]
#: a list of numbers (its length is checked against the robot when the file is built)
Vector = list[Number]


def _window(w: list) -> list:
    if len(w) != 2 or not 0 <= w[0] < w[1]:
        raise fail("window", f"expected [start, end] s with 0 <= start < end, got {w}")
    return w


#: a time window [start, end] s
Window = Annotated[Vector, AfterValidator(_window)]


def _strict_int(minimum: int):
    def check(v):
        if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
            raise fail("integer", f"expected an integer >= {minimum}, got {_shown(v)}")
        return v

    return Annotated[
        int, BeforeValidator(check), WithJsonSchema({"type": "integer", "minimum": minimum})
    ]


#: an integer >= 1
Count = _strict_int(1)
#: an integer >= 0 (a random seed, a delay in samples)
Seed = _strict_int(0)
Text = Annotated[str, Field(strict=True)]
Flag = Annotated[bool, Field(strict=True)]


def _gain_shape(v) -> str:
    if isinstance(v, list) and v and isinstance(v[0], list):
        return "matrix"
    return "vector" if isinstance(v, list) else "number"


def _rectangular(rows: list) -> list:
    if any(len(r) != len(rows[0]) for r in rows):
        raise fail("matrix", f"expected rows of equal length, got lengths {[len(r) for r in rows]}")
    return rows


#: a gain or an array: a number, a list (a diagonal, a vector) or a list of equal
#: rows (a matrix); its size is checked against the robot by the law
Gain = Annotated[
    Annotated[Number, Tag("number")]
    | Annotated[Vector, Tag("vector")]
    | Annotated[list[Vector], AfterValidator(_rectangular), Tag("matrix")],
    Discriminator(_gain_shape),
]


def tagged(field: str, models: dict, default: str | None = None):
    """A discriminated union of ``models`` (tag -> model) on the key ``field``,
    with ``default`` when the key is left out; an unknown tag is one error naming
    ``field`` and the tags."""
    expected = ", ".join(models)

    def tag_of(v):
        if isinstance(v, dict):
            t = v.get(field, default)
        else:
            t = getattr(v, field, default)
        return t if isinstance(t, str) and t in models else None

    members = tuple(Annotated[m, Tag(t)] for t, m in models.items())
    return Annotated[
        Union[members],  # noqa: UP007 (a union built from a tuple)
        Discriminator(
            tag_of,
            custom_error_type="tag",
            custom_error_message=f"expected one of {expected}",
            custom_error_context={"field": field, "default": default},
        ),
    ]


class _Missing:
    """Stands for a required key the file left out, so that its error comes in its
    field's turn and says what the key holds."""

    def __init__(self, key: str, description: str | None):
        self.key, self.what = key, description or "a value"

    def __repr__(self):
        return f"<missing {self.key}>"


class FileModel(BaseModel):
    """A table of a manipctl file: typed fields, no unknown keys, every required
    key named with what it holds (its description) when it is missing."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True, defer_build=True)
    @model_validator(mode="before")
    @classmethod
    def _keys(cls, data):
        if not isinstance(data, dict):
            raise PydanticCustomError("table", "expected a table, got {got}", {"got": _shown(data)})
        known = cls.model_fields
        for k in data:
            if k not in known:
                raise PydanticCustomError(
                    "unknown_key",
                    "unknown key; expected one of {keys}",
                    {"key": str(k), "keys": ", ".join(sorted(known))},
                )
        missing = {k: _Missing(k, f.description) for k, f in known.items()
                   if f.is_required() and k not in data}  # fmt: skip
        # a missing key is reported in its turn (the file's errors go in field order)
        return {**data, **missing} if missing else data

    def given(self) -> dict:
        """The keys the file gave, with their validated values (defaults left out)."""
        fields = self.model_fields_set
        return {k: getattr(self, k) for k in type(self).model_fields if k in fields
                and getattr(self, k) is not None}  # fmt: skip


#: pydantic's own error kinds, in the project's words
_MESSAGES = {
    "string_type": "expected a string",
    "bool_type": "expected true or false",
    "int_type": "expected an integer",
    "list_type": "expected a list",
    "model_type": "expected a table",
    "dict_type": "expected a table",
    "model_attributes_type": "expected a table",
    "too_short": "expected more entries",
}


def _shown(value) -> str:
    """A short repr of what the user wrote."""
    text = repr(value) if not isinstance(value, (dict, list)) or len(repr(value)) < 60 else None
    if text is None:
        text = "a table" if isinstance(value, dict) else f"a list of {len(value)}"
    return text


def _path(loc: tuple, doc) -> list:
    """The path of ``loc`` in the user's document: the union tags in it (which are
    not keys of the document) are dropped."""
    out, node = [], doc
    for k in loc:
        if isinstance(node, list) and isinstance(k, int) and k < len(node):
            out.append(k)
            node = node[k]
        elif isinstance(node, dict) and k in node:
            out.append(k)
            node = node[k]
    return out


def dotted(prefix: str, path) -> str:
    """``prefix`` and ``path`` as the user writes it: ``claims[1].other``."""
    text = prefix
    for k in path:
        text += f"[{k}]" if isinstance(k, int) else (f".{k}" if text else str(k))
    return text or prefix


def _one_line(error: dict, doc, prefix: str) -> str:
    kind, ctx = error["type"], error.get("ctx") or {}
    path = _path(error["loc"], doc)
    if isinstance(error.get("input"), _Missing):
        return f"{dotted(prefix, [*path, error['input'].key])}: missing: {error['input'].what}"
    if "key" in ctx:  # an error about one key of the table (unknown, missing, ...)
        path.append(ctx["key"])
    if kind == "tag":
        path.append(ctx["field"])
        node = doc
        for k in path[:-1]:
            node = node[k]
        if not (isinstance(node, dict) and ctx["field"] in node):
            return f"{dotted(prefix, path)}: missing; {error['msg']}"
        return f"{dotted(prefix, path)}: {error['msg']}, got {_shown(node[ctx['field']])}"
    if kind not in _MESSAGES and kind != "literal_error":
        msg = error["msg"].removeprefix("Value error, ")
    elif kind == "literal_error":
        msg = f"expected one of {ctx.get('expected', '')}, got {_shown(error.get('input'))}"
    else:
        msg = f"{_MESSAGES[kind]}, got {_shown(error.get('input'))}"
    return f"{dotted(prefix, path)}: {msg}"


def validate(model, doc, prefix: str = ""):
    """``model`` validated from ``doc`` (a parsed TOML table), or InputError with
    one line naming the first bad field (its dotted path after ``prefix``)."""
    try:
        return model.model_validate(doc)
    except ValidationError as exc:
        raise InputError(_one_line(exc.errors()[0], doc, prefix)) from None

