"""The expression front end on Python's ast: the node whitelist, and refusals of Python forms."""

from __future__ import annotations

import ast

import numpy as np
import pytest

from usv_companion.errors import ExpressionError
from usv_companion.mission.expr import admitted, parse


def _first_refusal(python: str) -> ExpressionError:
    """Walk the whole tree of ``python`` through the whitelist; the first refusal."""
    for node in ast.walk(ast.parse(python, mode="eval").body):
        try:
            admitted(node)
        except ExpressionError as exc:
            return exc
    raise AssertionError(f"the whitelist admitted every node of {python!r}")


@pytest.mark.parametrize(
    ("python", "message"),
    [
        ("s.real", "attribute access ('.') is not allowed"),
        ("(lambda s: s)(1)", "only the functions"),
        ("lambda s: s", "'lambda' is not allowed in an expression"),
        ("[s for s in (1, 2)]", "comprehensions are not allowed"),
        ("min(s for s in (1, 2))", "min takes 2 to 16 plain argument(s)"),
        ("sin(s)[0]", "subscripts ('[...]') are not allowed"),
        ("open(s)", "only the functions sin, cos"),
        ("__import__('os')", "only the functions"),
        ("sin(s, *s)", "sin takes 1 to 1 plain argument(s)"),
        ("sin(x=s)", "only the functions"),
        ("s if s else 1", "IfExp is not allowed in an expression"),
        ("s < 1", "Compare is not allowed in an expression"),
        ("not s", "UnaryOp is not allowed"),
        ("s % 2", "BinOp is not allowed"),
        ("'text'", "Constant is not allowed"),
        ("1j", "Constant is not allowed"),
        ("True", "Constant is not allowed"),
        ("x", "Name is not allowed"),
    ],
)
def test_the_whitelist_refuses_every_other_python_form(python, message):
    assert message in _first_refusal(python).message


def test_the_whitelist_admits_the_language():
    tree = ast.parse("-sin(s) ** 2 / +pi - max(s, 1, 2.5) * atan2(s, 3)", mode="eval")
    called = {id(n.func) for n in ast.walk(tree) if isinstance(n, ast.Call)}
    admitted_kinds = set()
    for node in ast.walk(tree.body):
        if isinstance(node, ast.expr_context | ast.operator | ast.unaryop) or id(node) in called:
            continue
        admitted(node)
        admitted_kinds.add(type(node).__name__)
    assert admitted_kinds == {"BinOp", "UnaryOp", "Call", "Name", "Constant"}


@pytest.mark.parametrize(
    ("text", "message", "pos"),
    [
        ("s.real", "attribute access ('.') is not allowed", 1),
        ("lambda s: s", "'lambda' is not allowed in an expression", 0),
        ("[s for s in s]", "unexpected character '['", 0),
        ("sin(s)[0]", "unexpected character '['", 6),
        ("open(s)", "unknown function 'open'", 0),
        ("getattr(s, 'x')", "unknown function 'getattr'", 0),
        ("min(s, 1,)", "unexpected ')': a value was expected", 9),
        ("min(*s)", "unexpected '*': a value was expected", 4),
        ("s, 1", "unexpected ','", 1),
        ("(s, 1)", "missing ')'", 2),
        ("not s", "'not' is not allowed in an expression", 0),
        ("s % 2", "unexpected character '%'", 2),
        ("1_000", "missing operator between 1 and '_000'", 1),
        ("0x10", "missing operator between 0 and 'x10'", 1),
        ("1j", "missing operator between 1 and 'j'", 1),
        ("s 2s", "missing operator before '2'", 2),
        ("007 + s", "", -1),  # leading zeros read as a decimal number, as before
    ],
)
def test_python_forms_are_refused_with_the_languages_messages(text, message, pos):
    if pos < 0:
        np.testing.assert_allclose(parse(text)(np.array([1.0])), [8.0])
        return
    with pytest.raises(ExpressionError) as info:
        parse(text)
    assert message in info.value.message
    assert info.value.pos == pos


def test_power_is_right_associative_and_binds_tighter_than_unary_minus():
    s = np.array([0.5, 2.0])
    np.testing.assert_allclose(parse("-s^2")(s), -(s**2))
    np.testing.assert_allclose(parse("2^-s^2")(s), 2.0 ** (-(s**2)))
    np.testing.assert_allclose(parse("s^3^0.5")(s), s ** (3**0.5))
    np.testing.assert_allclose(parse("s ^ 2 - 3 * s")(s), s**2 - 3 * s)


def test_messages_about_values_point_at_their_operator():
    e = parse("1 + sqrt(s - 2)")
    fn = e.curve_fn()
    assert not np.isfinite(fn(np.array([0.0]))[0][0])
    from usv_companion.mission.expr import first_nonfinite

    where = first_nonfinite(e.root, np.array([0.0, 3.0]))
    assert where is not None and where[0] == 4 and "sqrt" in where[2]
    with pytest.raises(ExpressionError) as info:
        parse("s + 1/(s - s)")
    assert info.value.pos == 5
