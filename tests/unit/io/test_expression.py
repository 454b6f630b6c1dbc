"""Expressions of a task's numbers (`pi`, + - * /, parentheses): Python's values, its grammar's spellings, every other
Python expression refused without evaluating it, and the bounds on length, nesting and overflow (issue 12)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from trajplan.io import expression
from trajplan.io.expression import MAX_EXPRESSION_CHARS, MAX_EXPRESSION_DEPTH, ExpressionBoundError, parse_expression


def test_parse_expression_matches_python_on_random_expressions() -> None:
    rng = np.random.default_rng(7)
    for _ in range(200):
        a, b, c = (f"{x:.6g}" for x in rng.uniform(-10, 10, size=3))
        text = f"-({a}) + {b}*pi/({c} - 2*pi) * -pi"
        expected = -(float(a)) + float(b) * math.pi / (float(c) - 2 * math.pi) * -math.pi
        # Same operations in the same order as Python's own evaluation: identical floats.
        assert parse_expression(text) == expected
    assert parse_expression("5*pi/9") == 5 * math.pi / 9
    assert parse_expression("-7*pi/36") == -7 * math.pi / 36
    assert parse_expression(" pi/2 + 0.1 ") == math.pi / 2 + 0.1
    assert parse_expression("1e-3") == 1e-3
    assert parse_expression("--+1") == 1.0
    for bad in ("", "pi pi", "2**3", "pi(1)", "e", "1/0", "(1", "1)", "sin(pi)", "٣"):
        with pytest.raises(ValueError):
            parse_expression(bad)


def test_parse_expression_keeps_the_grammar_of_the_former_parser() -> None:
    # Python's parser refuses these, the grammar (any whitespace between tokens, integers with leading zeros,
    # numbers like "1." or ".5e1") allows them; each value is the one Python gives the plain spelling.
    assert parse_expression("05*pi") == 5 * math.pi
    assert parse_expression("-007.5") == -7.5
    assert parse_expression("00") == 0.0
    assert parse_expression("1e05") == 1e5
    assert parse_expression(".05") == 0.05
    assert parse_expression("1.e3") == 1e3
    assert parse_expression("\tpi/2\n+ 1") == math.pi / 2 + 1
    assert parse_expression("2\u00a0*\u00a0pi") == 2 * math.pi  # no-break spaces: Unicode whitespace, as before
    assert parse_expression("1" * 200) == float("1" * 200)  # read like float("1…1"), not float(int)
    # An overflow is refused wherever it happens: only the literal "inf" means "no limit" (issue 12).
    for overflow in ("1e999", "1e308*10", "-1e308*10", "1/(1e308*10)", "1e308*10 - 1e308*10", "1" * 400):
        with pytest.raises(ExpressionBoundError):
            parse_expression(overflow)


# Each is valid Python that the walk must refuse, by node type: nothing of it may be evaluated.
REFUSED = {
    "name": "x",
    "name e": "e",
    "builtin name": "__import__",
    "full-width pi (NFKC-normalised to pi by Python)": "\uff50\uff49",
    "call": "abs(-1)",
    "import call": "__import__('os')",
    "import and call": "__import__('os').system('true')",
    "attribute": "pi.real",
    "dunder attribute": "(1).__class__",
    "subscript": "pi[0]",
    "slice": "(1, 2)[0:1]",
    "lambda": "lambda: pi",
    "called lambda": "(lambda: pi)()",
    "list comprehension": "[x for x in (1, 2)]",
    "generator": "sum(x for x in (1, 2))",
    "set comprehension": "{x for x in ()}",
    "dict": "{1: 2}",
    "tuple": "(pi, 1)",
    "empty tuple": "()",
    "list": "[pi]",
    "string": "'pi'",
    "bytes": "b'1'",
    "f-string": "f'{pi}'",
    "True": "True",
    "None": "None",
    "Ellipsis": "...",
    "complex": "1j",
    "hexadecimal": "0x10",
    "octal": "0o7",
    "binary": "0b1",
    "underscores": "1_000",
    "power": "pi ** 2",
    "floor division": "7 // 2",
    "modulo": "7 % 2",
    "matrix product": "pi @ pi",
    "shift": "1 << 2",
    "bitwise": "1 | 2",
    "invert": "~1",
    "not": "not pi",
    "boolean operator": "pi and 1",
    "comparison": "pi > 3",
    "conditional": "pi if pi else 0",
    "walrus": "(x := pi)",
    "await": "await pi",
    "starred": "[*pi]",
    "comment": "pi # a comment is not in the tree",
}


@pytest.mark.parametrize("text", REFUSED.values(), ids=REFUSED.keys())
def test_parse_expression_refuses_every_other_python_expression(text: str) -> None:
    with pytest.raises(ValueError, match=r"^(unexpected|not an expression)"):
        parse_expression(text)


def test_parse_expression_never_evaluates(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Were any of these run, the file would exist; eval and exec are replaced so that a call would fail loudly.
    def forbidden(*args: object) -> None:
        raise AssertionError("eval/exec called")

    monkeypatch.setattr("builtins.eval", forbidden)
    monkeypatch.setattr("builtins.exec", forbidden)
    target = tmp_path / "written"
    for text in (f"open({str(target)!r}, 'w')", f"__import__('pathlib').Path({str(target)!r}).touch()"):
        with pytest.raises(ValueError, match="^unexpected"):
            parse_expression(text)
    assert not target.exists()
    assert parse_expression("2*pi/3") == 2 * math.pi / 3


def test_parse_expression_refuses_deep_nesting_with_a_value_error() -> None:
    # Python's parser would run out of stack (MemoryError, RecursionError): the text's length and nesting are
    # bounded before it is parsed, and either is reported as a bad expression, never as a crash.
    for text in ("-" * 100_000 + "1", "(" * 1000 + "1" + ")" * 1000, "+".join(["1"] * 5000)):
        with pytest.raises(ExpressionBoundError, match=f"at most {MAX_EXPRESSION_CHARS} characters"):
            parse_expression(text)
    for text in ("-" * 33 + "1", "(" * 33 + "1" + ")" * 33, "-(" * 16 + "-1" + ")" * 16):
        with pytest.raises(ExpressionBoundError, match=f"nested at most {MAX_EXPRESSION_DEPTH} deep"):
            parse_expression(text)


@pytest.mark.parametrize(
    ("text", "depth"),
    [
        ("1", 0),
        ("-1", 1),
        ("-(-(1))", 4),
        ("-1 - -1", 1),
        ("(1)*(2)+((3))", 2),
        ("-(1) * -(2)", 2),
        ("--+1", 3),
        ("-(pi/2 + -(1e-3))", 4),
        ("1e-3 - 2E+4", 0),
        ("1)(", 1),  # unbalanced: counted without failing, the parser refuses it
    ],
)
def test_expression_nesting_counts_parentheses_and_pending_unary_signs(text: str, depth: int) -> None:
    assert expression._nesting(expression._normalised(text)) == depth


def test_parse_expression_accepts_the_bounds_and_refuses_one_more() -> None:
    # At the bounds: 200 characters, 32 levels (of parentheses, of unary signs, and of both mixed).
    longest = "+".join(["1"] * 100)  # 199 characters
    assert parse_expression(longest + " ") == 100.0 and len(longest + " ") == MAX_EXPRESSION_CHARS
    with pytest.raises(ExpressionBoundError):
        parse_expression(longest + "  ")
    for at_bound, over in (
        ("(" * 32 + "pi" + ")" * 32, "(" * 33 + "pi" + ")" * 33),
        ("-" * 32 + "pi", "-" * 33 + "pi"),
        ("-(" * 16 + "pi" + ")" * 16, "-(" * 16 + "-pi" + ")" * 16),
    ):
        assert parse_expression(at_bound) == math.pi  # an even number of minus signs in each
        with pytest.raises(ExpressionBoundError):
            parse_expression(over)
    assert parse_expression("1e308") == 1e308 and parse_expression("1e308*1.7") == 1e308 * 1.7  # finite, kept


def _random_expression(rng: np.random.Generator, budget: int) -> str:
    """A random expression of the grammar (numbers, pi, unary signs, parentheses, + - * /), about ``budget`` long."""
    kind = rng.integers(4) if budget > 0 else 0
    if kind == 0:
        return str(rng.choice(["pi", "1", "0.5", "3e2", "1e308", "7"]))
    run = int(rng.integers(1, 12))  # runs of signs and parentheses: nesting adds up to the depth bound
    if kind == 1:
        return "".join(rng.choice(["-", "+"], size=run)) + _random_expression(rng, budget - run)
    if kind == 2:
        return "(" * run + _random_expression(rng, budget - 2 * run) + ")" * run
    split = int(rng.integers(budget))
    operator = str(rng.choice(["+", "-", "*", "/"]))
    return _random_expression(rng, split) + operator + _random_expression(rng, budget - split - 1)


def test_parse_expression_gives_a_finite_float_or_a_bound_error_on_random_expressions() -> None:
    # Random expressions of the grammar, from short to well over the bounds: each is either a finite float within
    # both bounds, or refused for a bound (length, depth, overflow), or a division by zero; never a crash.
    rng = np.random.default_rng(12)
    outcomes: dict[str, int] = {}
    for _ in range(2000):
        text = _random_expression(rng, int(rng.integers(1, 250)))
        try:
            value = parse_expression(text)
        except ExpressionBoundError as err:
            outcome = str(err).split(" (")[0]
        except ValueError as err:
            assert str(err) == "division by zero", (text, err)
            outcome = "division by zero"
        else:
            assert math.isfinite(value), text
            assert len(text) <= MAX_EXPRESSION_CHARS
            assert expression._nesting(expression._normalised(text)) <= MAX_EXPRESSION_DEPTH
            outcome = "accepted"
        outcomes[outcome] = outcomes.get(outcome, 0) + 1
    # Every outcome occurs, so the test exercises each bound.
    assert set(outcomes) == {
        "accepted",
        f"an expression of at most {MAX_EXPRESSION_CHARS} characters",
        f"an expression nested at most {MAX_EXPRESSION_DEPTH} deep",
        "an expression whose values are all finite",
        "division by zero",
    }, outcomes
