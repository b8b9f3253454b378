"""One declaration of a law's buffers: the blocks of its gains and its scratch space.

A law's kernel reads two flat float64 vectors, ``gains`` and ``work``. Each law
declares their blocks once, as a :class:`LawLayout` of :class:`Block` (name,
shape, kind), and everything else is derived from that declaration:

- Python packs the gains (``layout.pack(dims, **values)``), checking every block's
  shape, and sizes the scratch space (``layout.work_size(dims)``);
- the kernel finds each block through the header that ``pack`` writes at the front
  of ``gains``: the start of every gains block and every work block, in declaration
  order, plus one end each. A block's *index* into that header is a module constant
  derived from the declaration (``KP, KV = PD.gains_index("Kp", "Kv")``), and the
  compiled helpers below turn an index into a view: ``vec(gains, gains, KP)``,
  ``mat(work, gains, W_Y, n, p)``, ``scalar(gains, ALPHA)``, ``flag(gains, DESIRED)``.
  The controller's state z is declared the same way (``state=[Block(...)]``: the
  law's ``state_names`` come from it), its blocks found through the same header
  (``vec(z, gains, Z_THETA)``, and the same index for dz); the reference vector
  ``[pos_d, vel_d, acc_d]`` is read by ``reference_starts(k)`` (or as views, ``reference``).

So no offset is ever computed by hand, in Python or in a kernel, and
``tests/test_layout.py`` checks every law against its declaration (buffers padded
with NaN beyond the declared blocks: no NaN reaches u or dz, nothing is written
past the declared scratch space).

Shapes are tuples of integers and size names, resolved by ``dims`` (e.g.
``{"n": 2, "p": 7}``); ``()`` is a scalar. Kinds: ``"float"``; ``"int"`` (a whole
number, e.g. a saturation code); ``"flag"`` (True/False, stored as 1.0/0.0 and read
by :func:`flag`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import kernel_types as kt
from .errors import InputError

KINDS = ("float", "int", "flag")


@dataclass(frozen=True)
class Block:
    """One named block of a buffer: ``shape`` of ints and size names, ``kind``."""

    name: str
    shape: tuple = ()
    kind: str = "float"

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"Block {self.name}: kind must be one of {KINDS}, got {self.kind!r}")

    def size(self, dims: dict) -> int:
        return math.prod(_dim(d, dims, self.name) for d in self.shape)

    def resolved_shape(self, dims: dict) -> tuple:
        return tuple(_dim(d, dims, self.name) for d in self.shape)


def _dim(d, dims, name) -> int:
    if isinstance(d, int):
        return d
    if d not in dims:
        raise KeyError(f"block {name}: size {d!r} not given (dims: {sorted(dims)})")
    return int(dims[d])


class LawLayout:
    """The gains blocks and the work blocks of one law (module docstring)."""

    def __init__(self, gains: list[Block] | tuple = (), work: list[Block] | tuple = (),
                 state: list[Block] | tuple = ()):  # fmt: skip
        self.gains = tuple(gains)
        self.work = tuple(work)
        self.state = tuple(state)
        names = ([b.name for b in self.gains] + [f"work.{b.name}" for b in self.work]
                 + [f"state.{b.name}" for b in self.state])  # fmt: skip
        if len(set(names)) != len(names):
            raise ValueError(f"LawLayout: repeated block names in {names}")
        self.header_size = len(self.gains) + 1 + len(self.work) + 1 + len(self.state) + 1

    # -- what the kernels use ---------------------------------------------------
    def gains_index(self, *names: str):
        """Header indices of gains blocks (one int, or a tuple for several names)."""
        order = [b.name for b in self.gains]
        out = tuple(order.index(n) for n in names)
        return out[0] if len(out) == 1 else out

    def work_index(self, *names: str):
        """Header indices of work blocks."""
        order = [b.name for b in self.work]
        base = len(self.gains) + 1
        out = tuple(base + order.index(n) for n in names)
        return out[0] if len(out) == 1 else out

    def work_end_index(self) -> int:
        """The header index that holds the work blocks' end: the law's work size,
        readable in a kernel (``int(gains[i])``)."""
        return len(self.gains) + 1 + len(self.work)

    def state_index(self, *names: str):
        """Header indices of the state blocks (views of z and of dz: ``vec(z, gains, i)``)."""
        order = [b.name for b in self.state]
        base = len(self.gains) + 1 + len(self.work) + 1
        out = tuple(base + order.index(n) for n in names)
        return out[0] if len(out) == 1 else out

    # -- what Python uses -------------------------------------------------------
    def offsets(self, dims: dict) -> tuple[dict, dict]:
        """{name: (start, stop)} of the gains blocks (after the header) and of the
        work blocks (computed once per size: a run asks several times)."""
        key = tuple(sorted(dims.items()))
        cache = self.__dict__.setdefault("_offsets_by_size", {})
        hit = cache.get(key)
        if hit is None:
            hit = cache[key] = self._offsets(dims)
        return dict(hit[0]), dict(hit[1])

    def _offsets(self, dims: dict) -> tuple[dict, dict]:
        g, o = {}, self.header_size
        for b in self.gains:
            g[b.name] = (o, o + b.size(dims))
            o += b.size(dims)
        w, o = {}, 0
        for b in self.work:
            w[b.name] = (o, o + b.size(dims))
            o += b.size(dims)
        return g, w

    def state_offsets(self, dims: dict) -> dict:
        """{name: (start, stop)} of the state blocks in z."""
        out, o = {}, 0
        for b in self.state:
            out[b.name] = (o, o + b.size(dims))
            o += b.size(dims)
        return out

    def state_names(self, dims: dict) -> tuple:
        """((name, size), ...) of the state blocks that are not empty: the law's
        ``state_names`` (z is their concatenation, in this order)."""
        return tuple((b.name, b.size(dims)) for b in self.state if b.size(dims) > 0)

    def state_size(self, dims: dict) -> int:
        return sum(b.size(dims) for b in self.state)

    def gains_size(self, dims: dict) -> int:
        g, _ = self.offsets(dims)
        return max([self.header_size] + [stop for _, stop in g.values()])

    def work_size(self, dims: dict) -> int:
        _, w = self.offsets(dims)
        return max([0] + [stop for _, stop in w.values()])

    def pack(self, dims: dict, **values) -> np.ndarray:
        """The gains vector: the header, then every block's values (C order), each
        checked against its declared shape. Every block must be given."""
        g, w = self.offsets(dims)
        missing = [b.name for b in self.gains if b.name not in values]
        extra = sorted(set(values) - set(g))
        if missing or extra:
            raise ValueError(f"LawLayout.pack: missing {missing}, unknown {extra}")
        out = np.empty(self.gains_size(dims))
        header = [start for start, _ in g.values()] + [self.gains_size(dims)]
        header += [start for start, _ in w.values()] + [self.work_size(dims)]
        header += [start for start, _ in self.state_offsets(dims).values()] + [self.state_size(dims)]
        out[: self.header_size] = header
        for b in self.gains:
            start, stop = g[b.name]
            v = values[b.name]
            if b.kind == "flag":
                v = 1.0 if bool(v) else 0.0
            arr = np.asarray(v, dtype=float)
            shape = b.resolved_shape(dims)
            if arr.shape != shape and not (arr.size == math.prod(shape) and arr.ndim <= 1):
                raise InputError(f"{b.name}: expected shape {shape}, got {arr.shape}")
            if b.kind == "int" and not np.all(arr == np.round(arr)):
                raise InputError(f"{b.name}: expected whole numbers")
            out[start:stop] = arr.reshape(-1)
        return out

    def unpack(self, gains: np.ndarray, dims: dict) -> dict:
        """The blocks of a packed gains vector by name (views, declared shapes)."""
        g, _ = self.offsets(dims)
        return {
            b.name: gains[g[b.name][0] : g[b.name][1]].reshape(b.resolved_shape(dims))
            for b in self.gains
        }

    def describe(self, dims: dict) -> list[tuple[str, str, tuple, str]]:
        """(buffer, name, shape, kind) of every block, for docs and tests."""
        rows = [("gains", b.name, b.resolved_shape(dims), b.kind) for b in self.gains]
        rows += [("work", b.name, b.resolved_shape(dims), b.kind) for b in self.work]
        return rows + [("state", b.name, b.resolved_shape(dims), b.kind) for b in self.state]


def sole_state(layout: LawLayout, name: str) -> None:
    """Check, where a law's layout is declared, that ``name`` is its only state block:
    its kernels then read z (and write dz) whole, which costs no view on the hot path
    (two views cost 10-20 % of a 280 ns law)."""
    names = [b.name for b in layout.state]
    if names != [name]:
        raise ValueError(f"sole_state: expected the one state block {name!r}, got {names}")


# --- the kernels' side -----------------------------------------------------------
@kt.jit(cache=True, inline="always")
def vec(buf, gains, i):
    """Block i of ``buf`` (gains or work) as a 1-D view, located by the gains header."""
    return buf[int(gains[i]) : int(gains[i + 1])]


@kt.jit(cache=True, inline="always")
def reference_starts(k):
    """Where pos_d, vel_d and acc_d start in the reference ``ref = [pos_d, vel_d,
    acc_d]`` of k coordinates each (n joints, or m task coordinates): its one
    declaration. The laws index by these starts (``ref[rv + i]``): a view costs more
    than an index on their hot paths."""
    return 0, k, 2 * k


@kt.jit(cache=True, inline="always")
def reference(ref, k):
    """The reference's three blocks as views (pos_d, vel_d, acc_d), for the calls that
    take arrays (a regressor at q_d, ...); see :func:`reference_starts`."""
    rp, rv, ra = reference_starts(k)
    return ref[rp:rv], ref[rv:ra], ref[ra : ra + k]


@kt.jit(cache=True, inline="always")
def mat(buf, gains, i, rows, cols):
    """Block i of ``buf`` as a (rows, cols) C-order view (its declared shape)."""
    a = int(gains[i])
    return buf[a : a + rows * cols].reshape((rows, cols))


@kt.jit(cache=True, inline="always")
def scalar(gains, i):
    """A scalar gains block."""
    return gains[int(gains[i])]


@kt.jit(cache=True, inline="always")
def integer(gains, i):
    """An "int" gains block (e.g. a saturation code)."""
    return int(gains[int(gains[i])])


@kt.jit(cache=True, inline="always")
def flag(gains, i):
    """A "flag" gains block: True where packed from True (1.0)."""
    return gains[int(gains[i])] == 1.0


@kt.jit(cache=True, inline="always")
def start(gains, i):
    """Where block i starts in its buffer (for helpers that read a flat gain, e.g. a
    row-major matrix, at an offset)."""
    return int(gains[i])
