"""The task files' expression language: numbers, pi and deg with + - * / and parentheses, bounded in length and
depth, evaluated without eval."""

from __future__ import annotations

import ast
import math
import operator
import re
import sys
from collections.abc import Callable

from trajplan.errors import shorten

if sys.version_info >= (3, 11):
    pass
else:  # pragma: no cover - exercised only on Python 3.10
    pass


EXPRESSION = "a number or an expression in pi (numbers, pi, deg, unary + -, * / + - and parentheses)"


# Bounds checked on the text before Python's parser sees it: its recursion (and the walk's) grows with the nesting,
# and 500 parentheses or 10^5 unary minus signs would exhaust the stack. A joint value needs neither: the thesis's
# longest is "-7*pi/36".
MAX_EXPRESSION_CHARS = 200  # characters of an expression, as written


MAX_EXPRESSION_DEPTH = 32  # nesting of parentheses and unary signs, e.g. "-(-(1))" is 4 deep


def parse_expression(text: str) -> float:
    """Evaluate a tiny arithmetic expression: numbers, ``pi``, ``deg`` (π/180), unary ``+ -``, ``* / + -``, parentheses.

    The text is parsed by Python's own parser (`ast.parse` in ``"eval"`` mode), so operators associate to the
    left and ``* /`` bind tighter than ``+ -`` exactly as in Python, and ``"2*pi/3"`` gives exactly
    ``2 * math.pi / 3``. The tree is then walked against a whitelist; nothing is ever passed to ``eval``. The
    text's length and nesting are bounded (MAX_EXPRESSION_CHARS, MAX_EXPRESSION_DEPTH) before it is parsed, and
    every number and intermediate value must be finite: an overflow never turns into "no limit".

    Raises
    ------
    ExpressionBoundError
        The text is too long or too deeply nested, or a value overflows (a `ValueError`).
    ValueError
        Anything else (names other than ``pi`` and ``deg``, calls, attributes, ``**``, a division by zero, an empty
        string).
    """
    if len(text) > MAX_EXPRESSION_CHARS:
        raise ExpressionBoundError(f"an expression of at most {MAX_EXPRESSION_CHARS} characters")
    source = _normalised(text)
    if "#" in source:
        # The one token Python's parser drops without a trace in the tree: "pi # x" would read as pi.
        raise ValueError("unexpected '#'")
    if _nesting(source) > MAX_EXPRESSION_DEPTH:
        raise ExpressionBoundError(_TOO_DEEP)
    try:
        tree = ast.parse(source, mode="eval")
        return _evaluate(tree.body, source)
    except SyntaxError as err:
        raise ValueError(f"not an expression: {shorten(text)!r} ({err.msg})") from err
    except (RecursionError, MemoryError) as err:
        # A safety net: the bounds above keep the parser and the walk far from the stack's end. CPython's parser
        # reports nesting deeper than its stack as MemoryError; the walk recurses once per node.
        raise ExpressionBoundError(_TOO_DEEP) from err


class ExpressionBoundError(ValueError):
    """An expression breaks a bound of `parse_expression`; the message says what was expected."""


# The grammar's numbers: ASCII digits, an optional point and exponent. Python's parser also reads hexadecimal,
# octal and binary literals, "1_000", "1j" and (NFKC-normalised) full-width "ｐｉ"; each leaf's source text is
# matched again here so that the grammar stays exactly this one. \d would accept other scripts' digits.
_NUMBER = re.compile(r"(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")


_TOKEN = re.compile(r"\s*(?:([0-9.]+(?:[eE][+-]?[0-9]+)?|[A-Za-z_]\w*)|(.))")


_BINARY: dict[type[ast.operator], Callable[[float, float], float]] = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
}


_NAMES = {"pi": math.pi, "deg": math.pi / 180.0}  # the grammar's names: "90*deg" is π/2


_TOO_DEEP = f"an expression nested at most {MAX_EXPRESSION_DEPTH} deep (parentheses and unary signs)"


_OVERFLOW = 'an expression whose values are all finite (only "inf" itself means no limit)'


OVERFLOW_NUMBER = 'a number within the range of a float (only "inf" itself means no limit)'


def _normalised(text: str) -> str:
    """Return ``text`` as one line, without leading zeros, so that Python's parser reads what the grammar allows.

    The grammar allows any whitespace between tokens (Python's parser refuses a leading space or a line break
    outside parentheses) and integers written with leading zeros such as ``"05"`` (Python refuses them, as
    octal look-alikes). A zero is dropped only at the start of a number: not after a digit, a letter (an
    exponent or a name) or a decimal point.
    """
    one_line = re.sub(r"\s+", " ", text).strip()
    return re.sub(r"(?<![0-9A-Za-z_.])0+(?=[0-9])", "", one_line)


def _nesting(source: str) -> int:
    """Return the deepest nesting of parentheses and unary signs in ``source``, read token by token, no recursion.

    Each open parenthesis counts one level, and so does each unary sign until the operand it applies to is
    complete (a number, a name or a parenthesised group): ``"-(-(1))"`` is 4 deep, ``"-1 - -1"`` 1 deep. It bounds
    the depth of the tree `ast.parse` would build from unary operators and parentheses; a text that is not an
    expression is left to the parser to refuse.
    """
    signs = [0]  # unary signs pending at each open parenthesis level, outermost first
    deepest, operand_expected = 0, True
    for atom, other in _TOKEN.findall(source):
        if atom:
            signs[-1], operand_expected = 0, False
        elif other == "(":
            signs.append(0)
            operand_expected = True
        elif other == ")" and len(signs) > 1:
            signs.pop()
            signs[-1], operand_expected = 0, False
        elif other in "+-" and operand_expected:
            signs[-1] += 1
        elif other in "+-*/":
            operand_expected = True
        deepest = max(deepest, len(signs) - 1 + sum(signs))
    return deepest


def _evaluate(node: ast.expr, source: str) -> float:
    """Return the value of a whitelisted node: a number, ``pi`` or ``deg``, unary ``+ -`` or binary ``+ - * /``.

    ``source`` is the text ``node`` was parsed from (for the leaves' spelling and for error messages).

    Raises
    ------
    ExpressionBoundError
        A number or an operation's result is not finite (``"1e999"``, ``"1e308*10"``, ``"1/(1e308*10)"``).
    ValueError
        Any other node (a name, call, attribute, subscript, lambda, comprehension, string, power …), or a
        division by zero.
    """
    if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
        left, right = _evaluate(node.left, source), _evaluate(node.right, source)
        if isinstance(node.op, ast.Div) and right == 0.0:
            raise ValueError("division by zero")
        return _finite(_BINARY[type(node.op)](left, right))
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.UAdd | ast.USub):
        value = _evaluate(node.operand, source)
        return -value if isinstance(node.op, ast.USub) else value
    spelling = ast.get_source_segment(source, node) or ""
    # A bool is an int to Python, and "True" a Constant: the spelling check refuses both.
    if isinstance(node, ast.Constant) and type(node.value) in (int, float) and _NUMBER.fullmatch(spelling):
        return _finite(float(spelling))  # as the grammar reads a number: float(int) would raise on 400 digits
    if isinstance(node, ast.Name) and spelling in _NAMES:
        return _NAMES[spelling]
    raise ValueError(f"unexpected {shorten(spelling or type(node).__name__)!r}")


def _finite(value: float) -> float:
    """``value`` when finite: an overflow to ±inf (or inf - inf = nan) must not silently remove a limit."""
    if not math.isfinite(value):
        raise ExpressionBoundError(_OVERFLOW)
    return value
