"""Expression trees in one variable: simplifying constructors, symbolic derivatives, evaluation.

:mod:`usv_companion.mission.expr` reads text into these trees; this module differentiates and
evaluates them, so that :class:`usv_companion.paths.Parametric` gets (f, f', f'', f''') without
numerical differentiation. Nodes are interned by value (equal subtrees hash alike), so the four
trees of a curve share their common subexpressions and :func:`compile_program` evaluates each
of them once.

Derivative rules (for f = f(u), u = u(s), primes are d/ds)::

    (a b)' = a' b + a b'         (a / b)' = a' / b - a b' / b^2
    (a^c)' = c a^(c-1) a'        (a^b)' = a^b (b' log a + b a' / a)
    sin' = cos, cos' = -sin, tan' = 1 + tan^2, asin' = 1/sqrt(1-u^2), acos' = -asin',
    atan' = 1/(1+u^2), atan2(y, x)' = (x y' - y x') / (x^2 + y^2), sqrt' = 1/(2 sqrt u),
    exp' = exp, log' = 1/u, abs' = sign(u), min/max' = the derivative of the selected argument

The size and depth of every tree built are bounded (:data:`MAX_NODES`, :data:`MAX_TREE_DEPTH`),
so differentiating a hostile expression is refused quickly. This module is pure: numpy only.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from ..errors import ExpressionError

MAX_NODES = 50_000  # size of an expression tree, derivatives included
MAX_TREE_DEPTH = 150  # depth of an expression tree (its derivatives included)


class Node:
    """An interned expression node: op, children, constant value or name, source position."""

    __slots__ = ("_hash", "args", "depth", "op", "pos", "size", "value")

    def __init__(
        self, op: str, args: tuple[Node, ...] = (), value: float | str = 0.0, pos: int = -1
    ) -> None:
        self.op = op
        self.args = args
        self.value = value
        self.pos = pos
        self.size = 1 + sum(a.size for a in args)
        self.depth = 1 + max((a.depth for a in args), default=0)
        self._hash = hash((op, args, value))

    def __hash__(self) -> int:
        return self._hash

    def __eq__(self, other: object) -> bool:
        if self is other:
            return True
        if not isinstance(other, Node) or self._hash != other._hash:
            return False
        return self.op == other.op and self.value == other.value and self.args == other.args

    def __repr__(self) -> str:
        return f"Node({to_text(self)!r})"

    @property
    def is_const(self) -> bool:
        return self.op == "num"


def num(v: float) -> Node:
    return Node("num", (), float(v))


def _fold(v: float) -> Node | None:
    """A constant node for a folded value, or None when it overflows (then kept symbolic)."""
    return num(v) if math.isfinite(v) else None


ZERO, ONE, TWO = num(0.0), num(1.0), num(2.0)
VAR = Node("var", (), "s")


def _check_size(node: Node) -> Node:
    if node.depth > MAX_TREE_DEPTH:
        raise ExpressionError(
            f"expression is too long a chain of operations (deeper than {MAX_TREE_DEPTH})"
        )
    if node.size > MAX_NODES:
        raise ExpressionError(
            f"expression is too complex to differentiate (more than {MAX_NODES} terms)"
        )
    return node


def add(a: Node, b: Node) -> Node:
    if a.is_const and b.is_const and (f := _fold(a.value + b.value)) is not None:  # type: ignore[operator]
        return f
    if a == ZERO:
        return b
    if b == ZERO:
        return a
    return _check_size(Node("add", (a, b)))


def neg(a: Node) -> Node:
    if a.is_const:
        return num(-a.value)  # type: ignore[operator]
    if a.op == "neg":
        return a.args[0]
    return _check_size(Node("neg", (a,)))


def sub(a: Node, b: Node) -> Node:
    if a.is_const and b.is_const and (f := _fold(a.value - b.value)) is not None:  # type: ignore[operator]
        return f
    if b == ZERO:
        return a
    if a == ZERO:
        return neg(b)
    if a == b:
        return ZERO
    return _check_size(Node("sub", (a, b)))


def mul(a: Node, b: Node) -> Node:
    if a.is_const and b.is_const and (f := _fold(a.value * b.value)) is not None:  # type: ignore[operator]
        return f
    if a == ZERO or b == ZERO:
        return ZERO
    if a == ONE:
        return b
    if b == ONE:
        return a
    if a.is_const and a.value == -1.0:
        return neg(b)
    if b.is_const and b.value == -1.0:
        return neg(a)
    return _check_size(Node("mul", (a, b)))


def div(a: Node, b: Node) -> Node:
    if a == ZERO and b != ZERO:
        return ZERO
    if b == ONE:
        return a
    if a.is_const and b.is_const and b.value != 0.0:
        f = _fold(a.value / b.value)  # type: ignore[operator]
        if f is not None:
            return f
    return _check_size(Node("div", (a, b)))


def power(a: Node, b: Node) -> Node:
    if b == ZERO:
        return ONE
    if b == ONE:
        return a
    if a.is_const and b.is_const:
        with np.errstate(all="ignore"):
            v = float(np.power(np.float64(a.value), np.float64(b.value)))
        if math.isfinite(v):
            return num(v)
    return _check_size(Node("pow", (a, b)))


def call(name: str, args: tuple[Node, ...], pos: int = -1) -> Node:
    if all(a.is_const for a in args) and name in _UFUNCS:
        with np.errstate(all="ignore"):
            v = float(_UFUNCS[name](*(np.float64(a.value) for a in args)))
        if math.isfinite(v):
            return num(v)
    return _check_size(Node("call", args, name, pos))


def select_le(a: Node, b: Node, then: Node, other: Node) -> Node:
    """``then`` where a <= b, else ``other`` (internal: derivative of min and max)."""
    if then == other:
        return then
    return _check_size(Node("le", (a, b, then, other)))


def _fold_minmax(name: str, args: tuple[Node, ...], pos: int) -> Node:
    acc = args[0]
    for a in args[1:]:
        acc = call(name, (acc, a), pos)
    return acc


_UFUNCS: dict[str, Callable[..., np.ndarray]] = {
    "sin": np.sin,
    "cos": np.cos,
    "tan": np.tan,
    "asin": np.arcsin,
    "acos": np.arccos,
    "atan": np.arctan,
    "atan2": np.arctan2,
    "sqrt": np.sqrt,
    "exp": np.exp,
    "log": np.log,
    "abs": np.abs,
    "min": np.minimum,
    "max": np.maximum,
    "sign": np.sign,
}


# --------------------------------------------------------------------------- derivative


def derivative(node: Node, memo: dict[Node, Node] | None = None) -> Node:
    """d node / d s, simplified (constant folding and identities)."""
    memo = {} if memo is None else memo
    got = memo.get(node)
    if got is not None:
        return got
    d = _derivative(node, memo)
    memo[node] = d
    return d


def _derivative(n: Node, memo: dict[Node, Node]) -> Node:
    D = lambda x: derivative(x, memo)  # noqa: E731
    op = n.op
    if op == "num":
        return ZERO
    if op == "var":
        return ONE
    if op == "neg":
        return neg(D(n.args[0]))
    if op in ("add", "sub"):
        a, b = n.args
        return add(D(a), D(b)) if op == "add" else sub(D(a), D(b))
    if op == "mul":
        a, b = n.args
        return add(mul(D(a), b), mul(a, D(b)))
    if op == "div":
        a, b = n.args
        return sub(div(D(a), b), div(mul(a, D(b)), mul(b, b)))
    if op == "pow":
        a, b = n.args
        if b.is_const:
            c = float(b.value)  # type: ignore[arg-type]
            return mul(mul(b, power(a, num(c - 1.0))), D(a))
        da, db = D(a), D(b)
        return mul(n, add(mul(db, call("log", (a,))), div(mul(b, da), a)))
    if op == "le":
        a, b, x, y = n.args
        return select_le(a, b, D(x), D(y))
    if op == "call":
        name = str(n.value)
        if name == "atan2":
            y, x = n.args
            return div(sub(mul(x, D(y)), mul(y, D(x))), add(mul(x, x), mul(y, y)))
        if name in ("min", "max"):
            a, b = n.args
            if name == "min":
                return select_le(a, b, D(a), D(b))
            return select_le(a, b, D(b), D(a))
        (u,) = n.args
        du = D(u)
        if du == ZERO:
            return ZERO
        if name == "sin":
            outer = call("cos", (u,))
        elif name == "cos":
            outer = neg(call("sin", (u,)))
        elif name == "tan":
            t = call("tan", (u,))
            outer = add(ONE, mul(t, t))
        elif name == "asin":
            outer = div(ONE, call("sqrt", (sub(ONE, mul(u, u)),)))
        elif name == "acos":
            outer = neg(div(ONE, call("sqrt", (sub(ONE, mul(u, u)),))))
        elif name == "atan":
            outer = div(ONE, add(ONE, mul(u, u)))
        elif name == "sqrt":
            outer = div(ONE, mul(TWO, n))
        elif name == "exp":
            outer = n
        elif name == "log":
            outer = div(ONE, u)
        elif name == "abs":
            outer = call("sign", (u,))
        elif name == "sign":
            return ZERO
        else:  # pragma: no cover - every function of FUNCTIONS is handled above
            raise ExpressionError(f"no derivative rule for {name}")
        return mul(outer, du)
    raise ExpressionError(f"no derivative rule for node {op}")  # pragma: no cover


# --------------------------------------------------------------------------- evaluation


def evaluate(node: Node, s: np.ndarray | float) -> np.ndarray:
    """The value of ``node`` at s (a numpy array, or a float broadcast to one)."""
    s_arr = np.asarray(s, dtype=float)
    memo: dict[Node, np.ndarray] = {}
    with np.errstate(all="ignore"):
        out = _eval(node, s_arr, memo)
    return np.broadcast_to(out, s_arr.shape).astype(float, copy=True)


def _eval(n: Node, s: np.ndarray, memo: dict[Node, np.ndarray]) -> np.ndarray:
    got = memo.get(n)
    if got is not None:
        return got
    # Iterative post-order, so that long chains (1+1+1+...) do not hit Python's recursion limit.
    stack: list[tuple[Node, bool]] = [(n, False)]
    while stack:
        node, ready = stack.pop()
        if node in memo:
            continue
        if not ready:
            stack.append((node, True))
            stack.extend((a, False) for a in node.args if a not in memo)
            continue
        memo[node] = _apply(node, [memo[a] for a in node.args], s)
    return memo[n]


def _apply(n: Node, v: list[np.ndarray], s: np.ndarray) -> np.ndarray:
    op = n.op
    if op == "num":
        return np.asarray(n.value, dtype=float)
    if op == "var":
        return s
    if op == "neg":
        return -v[0]
    if op == "add":
        return v[0] + v[1]
    if op == "sub":
        return v[0] - v[1]
    if op == "mul":
        return v[0] * v[1]
    if op == "div":
        return v[0] / v[1]
    if op == "pow":
        return np.power(v[0], v[1])
    if op == "le":
        return np.where(v[0] <= v[1], v[2], v[3])
    if op == "call":
        return _UFUNCS[str(n.value)](*v)
    raise ExpressionError(f"cannot evaluate node {op}")  # pragma: no cover


def first_nonfinite(node: Node, s: np.ndarray) -> tuple[int, float, str] | None:
    """Where ``node`` first stops being finite: (source position, s, reason).

    The culprit is the innermost operation that gives a non-finite value from finite inputs,
    e.g. ``sqrt`` of a negative number; the reason reads ``": sqrt(...) is undefined there"``.
    None if the value is finite at every s.
    """
    memo: dict[Node, np.ndarray] = {}
    with np.errstate(all="ignore"):
        _eval(node, s, memo)
    best: tuple[int, float, str] | None = None
    for n, val in memo.items():
        arr = np.broadcast_to(val, s.shape)
        bad = ~np.isfinite(arr)
        if n.args:
            inputs_ok = np.ones_like(bad)
            for a in n.args:
                inputs_ok &= np.isfinite(np.broadcast_to(memo[a], s.shape))
            bad &= inputs_ok
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            if best is None or s[i] < best[1]:
                best = (max(n.pos, 0), float(s[i]), _reason(n))
    return best


def _reason(n: Node) -> str:
    if n.op == "call":
        return f": {n.value}(...) is undefined there"
    if n.op == "div":
        return ": a division by zero"
    if n.op == "pow":
        return ": the power is undefined or overflows there"
    return ": it overflows there"


def to_text(n: Node) -> str:
    """The node as text in the same grammar (fully parenthesised where it matters)."""
    op = n.op
    if op == "num":
        v = float(n.value)  # type: ignore[arg-type]
        return repr(v) if v != int(v) or abs(v) > 1e15 else str(int(v))
    if op == "var":
        return str(n.value)
    if op == "neg":
        return f"-({to_text(n.args[0])})"
    sym = {"add": "+", "sub": "-", "mul": "*", "div": "/", "pow": "^"}
    if op in sym:
        return f"({to_text(n.args[0])} {sym[op]} {to_text(n.args[1])})"
    if op == "le":
        a, b, x, y = (to_text(q) for q in n.args)
        return f"[{a} <= {b} ? {x} : {y}]"
    return f"{n.value}({', '.join(to_text(a) for a in n.args)})"


Program = list[tuple[str, tuple[int, ...], float | str]]


def compile_program(roots: Sequence[Node]) -> tuple[Program, list[int]]:
    """The unique nodes of ``roots`` in evaluation order, arguments as indices."""
    index: dict[Node, int] = {}
    program: Program = []
    for root in roots:
        stack: list[tuple[Node, bool]] = [(root, False)]
        while stack:
            node, ready = stack.pop()
            if node in index:
                continue
            if not ready:
                stack.append((node, True))
                stack.extend((a, False) for a in node.args if a not in index)
                continue
            index[node] = len(program)
            program.append((node.op, tuple(index[a] for a in node.args), node.value))
    return program, [index[r] for r in roots]


def run_program(program: Program, s: np.ndarray) -> list[np.ndarray]:
    """Evaluate a compiled program at s (numpy's warnings off: non-finite values stay)."""
    vals: list[np.ndarray] = []
    append = vals.append
    with np.errstate(all="ignore"):
        for op, args, value in program:
            if op == "num":
                append(np.float64(value))
            elif op == "var":
                append(s)
            elif op == "add":
                append(vals[args[0]] + vals[args[1]])
            elif op == "sub":
                append(vals[args[0]] - vals[args[1]])
            elif op == "mul":
                append(vals[args[0]] * vals[args[1]])
            elif op == "div":
                append(vals[args[0]] / vals[args[1]])
            elif op == "neg":
                append(-vals[args[0]])
            elif op == "pow":
                append(np.power(vals[args[0]], vals[args[1]]))
            elif op == "call":
                append(_UFUNCS[str(value)](*(vals[a] for a in args)))
            elif op == "le":
                a, b, x, y = (vals[i] for i in args)
                append(np.where(a <= b, x, y))
            else:  # pragma: no cover
                raise ExpressionError(f"cannot evaluate node {op}")
    return vals
