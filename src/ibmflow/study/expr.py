"""The arithmetic of a study's ``derive:`` values, parsed and evaluated without ``eval``.

Grammar (docs/study.md)::

    expr   := term (('+' | '-') term)*
    term   := unary (('*' | '/') unary)*
    unary  := ('+' | '-') unary | power
    power  := atom (('^' | '**') unary)?          right-associative, binds tighter than unary minus
    atom   := NUMBER | NAME | FUNC '(' expr (',' expr)* ')' | '(' expr ')'

NUMBER is a decimal number (``1.5e-6``); NAME is an identifier, optionally dotted with parts that
may be digits (``Re``, ``fluid.viscosity``, ``domain.lengths.2``); FUNC is one of FUNCTIONS;
``pi`` and ``e`` are reserved names.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Callable

__all__ = ["Expr", "ExprError", "parse", "FUNCTIONS", "RESERVED"]


class ExprError(ValueError):
    pass


FUNCTIONS: dict[str, tuple[Callable, int | None]] = {  # name: (function, arguments; None: 1 or more)
    "sqrt": (math.sqrt, 1), "exp": (math.exp, 1), "log": (math.log, 1), "log10": (math.log10, 1),
    "sin": (math.sin, 1), "cos": (math.cos, 1), "tan": (math.tan, 1), "abs": (abs, 1),
    "min": (min, None), "max": (max, None),
}
RESERVED = {"pi": math.pi, "e": math.e}

_TOKEN = re.compile(r"""\s*(?:
    (?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?) |
    (?P<name>[A-Za-z_]\w*(?:\.\w+)*) |
    (?P<op>\*\*|[-+*/^(),])
)""", re.VERBOSE)


def _tokens(text: str) -> list[tuple[str, str, int]]:
    out, pos = [], 0
    text = text.rstrip()
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if not m:
            raise ExprError(f"cannot read {text[pos:].strip()[:20]!r} (at character {pos + 1})")
        kind = m.lastgroup
        out.append((kind, m.group(kind), m.start(kind)))
        pos = m.end()
    return out


@dataclass(frozen=True)
class Expr:
    """A parsed expression: ``names`` it needs, ``evaluate(lookup)`` with a name -> float lookup."""

    text: str
    tree: tuple
    names: tuple[str, ...]

    def evaluate(self, lookup: Callable[[str], float]) -> float:
        try:
            value = _eval(self.tree, lookup)
        except (ZeroDivisionError, OverflowError, ValueError) as exc:
            if isinstance(exc, ExprError):
                raise
            raise ExprError(f"{self.text!r}: {exc}") from None
        if not math.isfinite(value):
            raise ExprError(f"{self.text!r} is not finite ({value})")
        return value


def _eval(node: tuple, lookup) -> float:
    op = node[0]
    if op == "num":
        return node[1]
    if op == "name":
        return RESERVED[node[1]] if node[1] in RESERVED else lookup(node[1])
    if op == "neg":
        return -_eval(node[1], lookup)
    if op == "call":
        fn, _ = FUNCTIONS[node[1]]
        return float(fn(*[_eval(a, lookup) for a in node[2]]))
    a, b = _eval(node[1], lookup), _eval(node[2], lookup)
    if op == "+":
        return a + b
    if op == "-":
        return a - b
    if op == "*":
        return a * b
    if op == "/":
        return a / b
    if a == 0 and b < 0:
        raise ZeroDivisionError("0 to a negative power")
    r = a ** b
    if isinstance(r, complex):
        raise ValueError(f"{a:g} ^ {b:g} is not a real number")
    return r


class _Parser:
    def __init__(self, text: str):
        self.text = text
        self.toks = _tokens(text)
        self.i = 0
        self.names: list[str] = []

    def peek(self) -> str | None:
        return self.toks[self.i][1] if self.i < len(self.toks) else None

    def take(self, value: str | None = None) -> tuple[str, str, int]:
        if self.i >= len(self.toks):
            raise ExprError("ends too soon" + (f" (expected {value!r})" if value else ""))
        tok = self.toks[self.i]
        if value is not None and tok[1] != value:
            raise ExprError(f"expected {value!r} at character {tok[2] + 1}, got {tok[1]!r}")
        self.i += 1
        return tok

    def expr(self):
        node = self.term()
        while self.peek() in ("+", "-"):
            node = (self.take()[1], node, self.term())
        return node

    def term(self):
        node = self.unary()
        while self.peek() in ("*", "/"):
            node = (self.take()[1], node, self.unary())
        return node

    def unary(self):
        if self.peek() in ("+", "-"):
            sign = self.take()[1]
            inner = self.unary()
            return ("neg", inner) if sign == "-" else inner
        return self.power()

    def power(self):
        node = self.atom()
        if self.peek() in ("^", "**"):
            self.take()
            node = ("^", node, self.unary())
        return node

    def atom(self):
        kind, value, pos = self.take()
        if kind == "num":
            return ("num", float(value))
        if kind == "name":
            if self.peek() == "(":
                if value not in FUNCTIONS:
                    raise ExprError(f"unknown function {value!r}; functions: {', '.join(FUNCTIONS)}")
                self.take("(")
                args = [self.expr()]
                while self.peek() == ",":
                    self.take()
                    args.append(self.expr())
                self.take(")")
                want = FUNCTIONS[value][1]
                if want is not None and len(args) != want:
                    raise ExprError(f"{value}() takes {want} argument(s), got {len(args)}")
                return ("call", value, tuple(args))
            if value in FUNCTIONS:
                raise ExprError(f"{value} is a function: write {value}(...)")
            if value not in RESERVED and value not in self.names:
                self.names.append(value)
            return ("name", value)
        if value == "(":
            node = self.expr()
            self.take(")")
            return node
        raise ExprError(f"unexpected {value!r} at character {pos + 1}")


def parse(text: str) -> Expr:
    """Parse ``text`` (an ExprError says where it fails)."""
    if not isinstance(text, str) or not text.strip():
        raise ExprError("an expression is a non-empty string such as 'Re * mu / (rho * D)'")
    p = _Parser(text)
    tree = p.expr()
    if p.i != len(p.toks):
        tok = p.toks[p.i]
        raise ExprError(f"unexpected {tok[1]!r} at character {tok[2] + 1}")
    return Expr(text, tree, tuple(p.names))
