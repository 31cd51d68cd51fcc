"""Safe arithmetic expressions in one variable, read with Python's own parser: never ``eval``.

Curve legs give x(s) and y(s) as text. Python's :mod:`ast` parses that text and a whitelist of
node kinds turns the tree into a :class:`~usv_companion.mission.symbolic.Node` tree, which
:mod:`~usv_companion.mission.symbolic` differentiates and evaluates on numpy arrays.

The language (``^`` and ``**`` are the same operator, right-associative; unary minus binds looser
than a power, so ``-s^2 = -(s^2)``; both as in Python once ``^`` is read as ``**``)::

    expr   := term (("+" | "-") term)*
    term   := unary (("*" | "/") unary)*
    unary  := ("+" | "-") unary | power
    power  := atom (("^" | "**") unary)?
    atom   := NUMBER | "s" | "pi" | FUNC "(" expr ("," expr)* ")" | "(" expr ")"
    FUNC   := sin cos tan asin acos atan atan2 sqrt exp log abs min max

Reading takes three steps, each refusing with an :class:`~usv_companion.errors.ExpressionError`
whose ``pos`` is the 0-based offset of the offending token, the first problem in text order:

1. :func:`scan` splits the text with one regular expression; a character outside the language
   (``[``, quotes, ``#``, ``.`` after a name, ...) or a malformed number ends the tokens there.
2. :func:`_check` walks the tokens once, as a stack of open parentheses, and names what a
   parser's bare "invalid syntax" would not: a missing operator or ``)``, an unknown name (with
   the closest known one), a keyword, a function without arguments or with the wrong number of
   them, nesting deeper than :data:`MAX_DEPTH`.
3. ``ast.parse`` builds the tree, and :func:`_build` admits only ``BinOp`` (+ - * / **),
   ``UnaryOp`` (+ -), ``Call`` of a name of :data:`FUNCTIONS`, ``Name`` (the variable, ``pi``)
   and numeric ``Constant`` nodes; anything else (an attribute, a lambda, a subscript, a
   comprehension, ...) is refused. Building checks what needs values: an exponent above
   :data:`MAX_EXPONENT` in magnitude, a division by a constant zero, the size of the tree.

The length of the text, the nesting depth and the size of the trees are bounded, so every
expression is refused or accepted quickly. This module is pure: numpy and the standard library.
"""

from __future__ import annotations

import ast
import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from difflib import get_close_matches

import numpy as np

from ..errors import ExpressionError
from .symbolic import (
    ZERO,
    Node,
    add,
    call,
    compile_program,
    derivative,
    div,
    evaluate,
    first_nonfinite,
    mul,
    neg,
    num,
    power,
    run_program,
    sub,
    to_text,
)

__all__ = [
    "CONSTANTS",
    "FUNCTIONS",
    "MAX_EXPONENT",
    "Expression",
    "Token",
    "admitted",
    "first_nonfinite",
    "parse",
    "parse_constant",
    "scan",
    "to_text",
]

MAX_LENGTH = 2000  # characters in one expression
MAX_DEPTH = 60  # nesting of parentheses, calls, unary signs and exponents
MAX_EXPONENT = 64.0  # largest |constant exponent| accepted
MAX_NUMBER = 1e12  # largest numeric literal

FUNCTIONS: dict[str, tuple[int, int]] = {  # name: (min args, max args)
    "sin": (1, 1),
    "cos": (1, 1),
    "tan": (1, 1),
    "asin": (1, 1),
    "acos": (1, 1),
    "atan": (1, 1),
    "atan2": (2, 2),
    "sqrt": (1, 1),
    "exp": (1, 1),
    "log": (1, 1),
    "abs": (1, 1),
    "min": (2, 16),
    "max": (2, 16),
}
CONSTANTS: dict[str, float] = {"pi": math.pi}

# --------------------------------------------------------------------------- 1. tokens


@dataclass(frozen=True)
class Token:
    kind: str  # num, name, op, lpar, rpar, comma, end, bad (text holds the message)
    text: str  # "^" for both ^ and **
    pos: int  # 0-based offset
    value: float = 0.0


_TOKEN = re.compile(
    r"""(?P<ws>[ \t\r\n]+)
      | (?P<num>(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?)
      | (?P<name>[A-Za-z_][A-Za-z0-9_]*)
      | (?P<op>\*\*|[-+*/^])
      | (?P<lpar>\() | (?P<rpar>\)) | (?P<comma>,)""",
    re.VERBOSE,
)
_WORD = re.compile(r"[A-Za-z0-9_]*")


def scan(text: str) -> list[Token]:
    """The tokens of ``text``, ending with an ``end`` token, or with a ``bad`` token at the first
    character outside the language (its message is reported when the check gets there, so that
    problems come in text order)."""
    out: list[Token] = []
    i, n = 0, len(text)
    while i < n:
        m = _TOKEN.match(text, i)
        if m is None:
            what = "attribute access ('.') is not allowed" if text[i] == "." else None
            out.append(Token("bad", what or f"unexpected character {text[i]!r}", i))
            return out
        kind, j = m.lastgroup or "", m.end()
        if kind == "num":
            lit = m.group()
            value = float(lit)
            if not (math.isfinite(value) and abs(value) <= MAX_NUMBER):
                out.append(Token("bad", f"number {lit} is too large", i))
                return out
            out.append(Token("num", lit, i, value))
            problem = _after_number(text, lit, j)
            if problem is not None:
                out.append(problem)
                return out
        elif kind == "op":
            out.append(Token("op", "^" if m.group() in ("^", "**") else m.group(), i))
        elif kind != "ws":
            out.append(Token(kind, m.group(), i))
        i = j
    out.append(Token("end", "", n))
    return out


def _after_number(text: str, lit: str, j: int) -> Token | None:
    """A ``bad`` token when the number ``lit``, ending at ``j``, runs into a name or a dot."""
    after = text[j : j + 1]
    if after.isascii() and (after.isalpha() or after == "_"):
        word = _WORD.match(text, j).group()  # type: ignore[union-attr]
        msg = f"missing operator between {lit} and {word!r} (write {lit}*{word} to multiply)"
        return Token("bad", msg, j)
    if after == ".":
        return Token("bad", f"unexpected '.' after the number {lit}", j)
    return None


# --------------------------------------------------------------------------- 2. the check


_PY_KEYWORDS = frozenset(
    (
        *("lambda", "import", "def", "class", "return", "yield", "for", "while", "if", "else"),
        *("elif", "and", "or", "not", "in", "is", "None", "True", "False", "try", "except"),
        *("with", "as", "global", "nonlocal", "del", "pass", "raise", "assert", "break"),
        *("continue", "async", "await", "from"),
    )
)


@dataclass
class _Open:
    """An open parenthesis of the check: a group ``(``, or the call of ``name``."""

    opener: Token
    name: str = ""  # the function, for a call
    n_args: int = 1
    pending: int = 0  # unary signs and exponents open at this level (they count as depth)


def _check(toks: list[Token], text: str, variable: str) -> None:
    """Refuse the first problem of ``toks`` in text order; return when they form an expression.

    One pass with a stack of open parentheses: ``want_value`` says whether a value (number, name,
    call, ``(`` or a sign) or an operator comes next.
    """

    def fail(message: str, tok: Token) -> ExpressionError:
        return ExpressionError(message, tok.pos, text)

    def at(k: int) -> Token:
        if toks[k].kind == "bad":
            raise fail(toks[k].text, toks[k])
        return toks[k]

    def enter(k: int) -> None:
        if len(stack) - 1 + sum(o.pending for o in stack) > MAX_DEPTH:
            raise fail(f"expression is nested more than {MAX_DEPTH} levels deep", at(k))

    stack = [_Open(toks[0])]  # the bottom entry is the whole expression
    if at(0).kind == "end":
        raise fail("empty expression", toks[0])
    want_value, k = True, 0
    while True:
        t, top = at(k), stack[-1]
        if want_value:
            if t.kind == "op" and t.text in "+-":
                top.pending += 1
                enter(k + 1)
            elif t.kind == "lpar":
                stack.append(_Open(t))
                enter(k + 1)
            elif t.kind == "name":
                if _check_name(t, toks[k + 1], variable, fail):  # a call: "(" follows
                    k += 1
                    stack.append(_Open(t, t.text))
                    enter(k + 1)
                    if at(k + 1).kind == "rpar":
                        raise fail(f"{t.text}() needs an argument", toks[k + 1])
                else:
                    want_value = False
            elif t.kind == "num":
                want_value = False
            elif t.kind == "end":
                raise fail("expression ends where a value was expected", t)
            elif t.kind == "rpar":
                raise fail("unexpected ')': a value was expected", t)
            else:
                raise fail(f"unexpected {t.text!r}: a value was expected", t)
            k += 1
            continue
        if t.kind == "op" and t.text == "^":
            at(k + 1)  # a bad character right after the operator comes first
            top.pending += 1
            enter(k + 1)
            want_value = True
        elif t.kind == "op":
            top.pending = 0
            want_value = True
        elif len(stack) == 1:
            if t.kind == "end":
                return
            if t.kind == "rpar":
                raise fail("unbalanced ')'", t)
            if t.kind in ("num", "name", "lpar"):
                raise fail(f"missing operator before {t.text!r}", t)
            raise fail(f"unexpected {t.text!r}", t)
        elif not top.name:
            if t.kind != "rpar":
                raise fail("missing ')'", t if t.kind != "end" else top.opener)
            stack.pop()
        elif t.kind == "comma":
            top.n_args += 1
            top.pending = 0
            want_value = True
        elif t.kind == "rpar":
            stack.pop()
            lo, hi = FUNCTIONS[top.name]
            if not (lo <= top.n_args <= hi):
                want = str(lo) if lo == hi else f"{lo} to {hi}"
                raise fail(f"{top.name} takes {want} argument(s), got {top.n_args}", top.opener)
        else:
            raise fail(f"missing ')' or ',' in the call of {top.name}", t)
        k += 1


def _check_name(
    t: Token, after: Token, variable: str, fail: Callable[[str, Token], ExpressionError]
) -> bool:
    """Refuse a name that is not the variable, a constant or a called function (reported before
    whatever follows it); True when it starts a call."""
    name, is_call = t.text, after.kind == "lpar"
    if name in FUNCTIONS:
        if not is_call:
            raise fail(f"function {name} needs its arguments in parentheses", t)
        return True
    if name == variable or name in CONSTANTS:
        return False
    if name in _PY_KEYWORDS:
        raise fail(f"{name!r} is not allowed in an expression", t)
    if name.startswith("_"):
        raise fail(f"name {name!r} is not allowed", t)
    if is_call:
        close = get_close_matches(name, list(FUNCTIONS), n=1, cutoff=0.6)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise fail(f"unknown function {name!r}{hint} (known: {', '.join(FUNCTIONS)})", t)
    close = get_close_matches(name, [variable, *CONSTANTS, *FUNCTIONS], n=1, cutoff=0.6)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    raise fail(
        f"unknown name {name!r}{hint} (an expression may use {variable}, pi and the functions "
        + ", ".join(FUNCTIONS)
        + ")",
        t,
    )


# --------------------------------------------------------------------------- 3. the tree


_BINARY: dict[type[ast.operator], Callable[[Node, Node], Node]] = {
    ast.Add: add,
    ast.Sub: sub,
    ast.Mult: mul,
    ast.Div: div,
    ast.Pow: power,
}
_REFUSED: dict[type[ast.AST], str] = {  # what the whitelist says of a node kind it refuses
    ast.Attribute: "attribute access ('.') is not allowed",
    ast.Lambda: "'lambda' is not allowed in an expression",
    ast.Subscript: "subscripts ('[...]') are not allowed",
    ast.ListComp: "comprehensions are not allowed",
    ast.SetComp: "comprehensions are not allowed",
    ast.DictComp: "comprehensions are not allowed",
    ast.GeneratorExp: "comprehensions are not allowed",
}


class _Source:
    """``toks`` as Python source, one token apart from the next, and back from offsets."""

    def __init__(self, toks: list[Token], text: str) -> None:
        self.text = text
        self.toks = toks
        parts: list[str] = []
        self.index: dict[int, int] = {}  # offset in self.python -> index in toks
        at = 0
        for i, t in enumerate(toks[:-1]):
            piece = repr(t.value) if t.kind == "num" else "**" if t.text == "^" else t.text
            self.index[at] = i
            parts.append(piece)
            at += len(piece) + 1
        self.index[at] = len(toks) - 1
        self.python = " ".join(parts)

    def token(self, col: int) -> int:
        """The index of the token that starts at ``col``, or the first one after it."""
        while col not in self.index:
            col += 1
        return self.index[col]

    def pos(self, node: ast.AST) -> int:
        """The offset in the original text where ``node`` starts."""
        return self.toks[self.token(node.col_offset)].pos  # type: ignore[attr-defined]

    def after(self, node: ast.AST) -> Token:
        """The first token after ``node`` (its enclosing ``)`` or operator, or the end)."""
        return self.toks[self.token(node.end_col_offset)]  # type: ignore[attr-defined]

    def operator(self, node: ast.BinOp) -> int:
        """The index of the operator token of ``node``: the first token after its left operand
        that is not one of that operand's closing parentheses."""
        i = self.token(node.left.end_col_offset)  # type: ignore[arg-type]
        while self.toks[i].kind == "rpar":
            i += 1
        return i

    def fail(self, message: str, pos: int) -> ExpressionError:
        return ExpressionError(message, pos, self.text)


def _build(tree: ast.Expression, src: _Source, variable: str) -> Node:
    """The whitelisted ``tree`` as a Node tree, children before parents (left to right, as the
    values are needed), without recursion so that long chains cannot exhaust the stack."""
    done: dict[int, Node] = {}
    stack: list[tuple[ast.AST, bool]] = [(tree.body, False)]
    while stack:
        node, ready = stack.pop()
        try:
            children = admitted(node, variable)
        except ExpressionError as exc:  # unreachable after the check: the whitelist is the guard
            raise src.fail(exc.message, src.pos(node)) from None
        if not ready and children:
            stack.append((node, True))
            stack.extend((c, False) for c in reversed(children))
            continue
        try:
            done[id(node)] = _node(node, [done[id(c)] for c in children], src, variable)
        except ExpressionError as exc:
            if exc.pos is None:  # a tree grew too large: point past the node, as it completes
                raise src.fail(exc.message, src.after(node).pos) from None
            raise
    return done[id(tree.body)]


def admitted(node: ast.AST, variable: str = "s") -> list[ast.expr]:
    """The operands of ``node`` when the whitelist admits its kind; else raise
    :class:`ExpressionError` (``pos`` is the node's offset in the Python text)."""
    if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
        return [node.left, node.right]
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.UAdd | ast.USub):
        return [node.operand]
    if isinstance(node, ast.Call):
        name = node.func.id if isinstance(node.func, ast.Name) else ""
        if name not in FUNCTIONS or node.keywords:
            what = f"only the functions {', '.join(FUNCTIONS)} may be called"
            raise ExpressionError(what, node.col_offset)
        lo, hi = FUNCTIONS[name]
        if not lo <= len(node.args) <= hi or any(isinstance(a, ast.Starred) for a in node.args):
            raise ExpressionError(f"{name} takes {lo} to {hi} plain argument(s)", node.col_offset)
        return list(node.args)
    if isinstance(node, ast.Name) and (node.id == variable or node.id in CONSTANTS):
        return []
    if isinstance(node, ast.Constant) and type(node.value) in (int, float):
        return []
    what = _REFUSED.get(type(node), f"{type(node).__name__} is not allowed in an expression")
    raise ExpressionError(what, getattr(node, "col_offset", 0))


def _node(node: ast.AST, args: list[Node], src: _Source, variable: str) -> Node:
    """One whitelisted node, its operands already built (simplified and folded as it goes)."""
    if isinstance(node, ast.Constant):
        return num(float(node.value))
    if isinstance(node, ast.Name):
        if node.id == variable:
            return Node("var", (), variable, src.pos(node))
        return num(CONSTANTS[node.id])
    if isinstance(node, ast.UnaryOp):
        return neg(args[0]) if isinstance(node.op, ast.USub) else args[0]
    if isinstance(node, ast.Call):
        name, pos = node.func.id, src.pos(node)  # type: ignore[attr-defined]
        if name in ("min", "max"):
            acc = args[0]
            for a in args[1:]:
                acc = call(name, (acc, a), pos)
            return acc
        return call(name, tuple(args), pos)
    assert isinstance(node, ast.BinOp)
    i = src.operator(node)
    op = src.toks[i]
    lhs, rhs = args
    if isinstance(node.op, ast.Div) and rhs == ZERO:
        raise src.fail("division by zero", op.pos)
    if isinstance(node.op, ast.Pow) and rhs.is_const and abs(rhs.value) > MAX_EXPONENT:  # type: ignore[arg-type]
        start = src.toks[i + 1]
        raise src.fail(
            f"exponent {rhs.value:g} is too large (at most {MAX_EXPONENT:g} in magnitude)",
            start.pos,
        )
    out = _BINARY[type(node.op)](lhs, rhs)
    if out.pos < 0 and not out.is_const:
        out.pos = op.pos  # messages about this value point at its operator
    return out


def _read(text: str, variable: str) -> Node:
    if len(text) > MAX_LENGTH:
        raise ExpressionError(
            f"expression is too long ({len(text)} characters; the limit is {MAX_LENGTH})",
            MAX_LENGTH,
            text,
        )
    toks = scan(text)
    _check(toks, text, variable)
    src = _Source(toks, text)
    try:
        tree = ast.parse(src.python, mode="eval")
    except (SyntaxError, RecursionError, MemoryError):
        raise src.fail("expression is nested too deeply", 0) from None
    return _build(tree, src, variable)


# --------------------------------------------------------------------------- public API


@dataclass(frozen=True, eq=False)
class Expression:
    """A parsed expression in one variable, with its first three derivatives."""

    text: str
    root: Node
    variable: str = "s"

    @property
    def is_constant(self) -> bool:
        return self.root.is_const

    def __call__(self, s: np.ndarray | float) -> np.ndarray:
        return evaluate(self.root, s)

    def derivatives(self, order: int = 3) -> tuple[Node, ...]:
        """(f, f', ..., f^(order)) as trees."""
        memo: dict[Node, Node] = {}
        out = [self.root]
        try:
            for _ in range(order):
                out.append(derivative(out[-1], memo))
        except RecursionError:
            raise ExpressionError(
                "expression is too complex to differentiate", 0, self.text
            ) from None
        except ExpressionError as exc:
            raise ExpressionError(
                exc.message, 0 if exc.pos is None else exc.pos, self.text
            ) from None
        return tuple(out)

    def curve_fn(self) -> Callable[[np.ndarray], tuple[np.ndarray, ...]]:
        """t -> (f, f', f'', f''') on arrays, the form :class:`Parametric` takes.

        The four trees are compiled once into one straight-line program over their shared
        subexpressions, so each call is a single pass of numpy operations.
        """
        program, outputs = compile_program(self.derivatives(3))

        def fn(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
            t = np.asarray(t, dtype=float)
            vals = run_program(program, t)
            out = [np.broadcast_to(vals[i], t.shape) for i in outputs]
            return out[0], out[1], out[2], out[3]

        return fn


def parse(text: str, variable: str = "s") -> Expression:
    """Parse ``text``; raise :class:`ExpressionError` with the offending token's position."""
    if not isinstance(text, str):
        raise ExpressionError("an expression must be text")
    return Expression(text, _read(text, variable), variable)


def parse_constant(text: str) -> float:
    """A constant expression such as ``2*pi`` (the variable is not allowed)."""
    root = _read(text, "s")
    if not root.is_const:
        pos = next((t.pos for t in scan(text) if t.kind == "name" and t.text == "s"), 0)
        raise ExpressionError("a constant was expected here, not an expression in s", pos, text)
    return float(root.value)  # type: ignore[arg-type]
