"""The ``ask`` language: a tokenizer, a recursive-descent parser and a reference evaluator.

Grammar (keywords are case-sensitive; ``&&``/``||``/``!`` are the objectsPropertiesCollector
spellings of ``and``/``or``/``not``)::

    query      := or_expr EOF
    or_expr    := and_expr (("or" | "||") and_expr)*
    and_expr   := unary (("and" | "&&") unary)*
    unary      := ("not" | "!") unary | primary
    primary    := "(" or_expr ")" | "has" path | relation | comparison
    relation   := "relation" "(" term "," term "," term ")"
    term       := "?" | "self" | WORD | STRING
    comparison := path ("<" | "<=" | ">" | ">=" | "==" | "!=") literal
    path       := WORD ("." WORD | "[" INTEGER "]")*
    literal    := NUMBER | STRING | "true" | "false" | WORD       (a bare WORD is a string)

Limits, each reported as a :class:`QuerySyntaxError` with its position: a query is at most
:data:`MAX_QUERY_LENGTH` characters and nests parentheses and negations at most
:data:`MAX_QUERY_DEPTH` deep; a number is finite (at most about 1.8e308 in magnitude);
an index is below :data:`~pps_bt.knowledge.properties.MAX_SEQUENCE_LENGTH` (no stored
sequence is longer). Digits are ASCII digits.

Examples: ``kind == object and valence < 0``, ``has label and label_confidence >= 0.7``,
``position[2] > 0.1 || area == shared``, ``body_parts.right_hand.confidence > 0.7``,
``kind == object and relation(partner, holds, self)`` (objects the partner holds),
``relation(?, on, table1)`` (the relations themselves).

Semantics, the same in the reference evaluator here and in the store's indexed one:

* A path the entity lacks (or whose value is ``None``) makes every comparison on it false,
  ``!=`` included; ``has path`` tests for it.
* ``==`` is true when the value and the literal are both numbers (bools are not numbers),
  both strings, or both booleans, and are equal; ``!=`` is true when the path exists and
  ``==`` is false. Number literals are floats.
* ``<``, ``<=``, ``>``, ``>=`` hold only between two numbers or two strings (lexicographic).
* ``relation(S, V, O)`` with ``self`` in it is true for an entity when some stored relation
  matches with ``self`` replaced by the entity's name; without ``self`` it is true for the
  relation entities that match. ``?`` matches anything.
"""

from __future__ import annotations

import math
import operator
import reprlib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, Union

from pps_bt.knowledge.errors import QuerySyntaxError
from pps_bt.knowledge.properties import MAX_SEQUENCE_LENGTH

__all__ = [
    "MAX_QUERY_LENGTH",
    "MAX_QUERY_DEPTH",
    "Token",
    "tokenize",
    "Path",
    "Literal",
    "Compare",
    "Has",
    "RelationPattern",
    "And",
    "Or",
    "Not",
    "Node",
    "SELF",
    "parse",
    "path_key",
    "resolve",
    "compare",
    "evaluate",
    "MISSING",
]

MAX_QUERY_LENGTH = 16384
"""Most characters of a query (room for a condition on the longest storable strings)."""

MAX_QUERY_DEPTH = 64
"""Most parentheses and negations nested inside one another in a query."""

Path = tuple[Union[str, int], ...]  # noqa: UP007
Literal = Union[bool, float, str]  # noqa: UP007


class _Missing:
    def __repr__(self) -> str:
        return "MISSING"


MISSING: Any = _Missing()
"""What :func:`resolve` returns for a path an entity does not have."""


class _Self:
    def __repr__(self) -> str:
        return "self"


SELF: Any = _Self()
"""The ``self`` term of a relation pattern."""

COMPARISONS: dict[str, Callable[[Any, Any], bool]] = {
    "<": operator.lt,
    "<=": operator.le,
    ">": operator.gt,
    ">=": operator.ge,
    "==": operator.eq,
    "!=": operator.ne,
}


@dataclass(frozen=True)
class Token:
    """One lexical unit: ``kind`` in WORD NUMBER STRING OP PUNCT EOF, its text and offset."""

    kind: str
    text: str
    position: int
    value: Any = None


_DIGITS = frozenset("0123456789")


def _is_word_char(c: str) -> bool:
    return c.isalnum() or c == "_"


def tokenize(text: str) -> list[Token]:
    """Split a query into tokens, ending with an EOF token.

    Raises:
        QuerySyntaxError: an unknown character or an unterminated string, with its offset.
    """
    if not isinstance(text, str):
        raise QuerySyntaxError(
            reprlib.repr(text), 0, f"a query is a string, not {type(text).__name__}"
        )
    if len(text) > MAX_QUERY_LENGTH:
        raise QuerySyntaxError(
            text,
            MAX_QUERY_LENGTH,
            f"the query is {len(text)} characters long, more than MAX_QUERY_LENGTH = "
            f"{MAX_QUERY_LENGTH}; split it into several asks",
        )
    tokens: list[Token] = []
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c.isspace():
            i += 1
            continue
        start = i
        if c in "\"'":
            i += 1
            chars: list[str] = []
            while i < n and text[i] != c:
                if text[i] == "\\" and i + 1 < n:
                    i += 1
                chars.append(text[i])
                i += 1
            if i >= n:
                raise QuerySyntaxError(text, start, f"string opened with {c} is never closed")
            i += 1
            tokens.append(Token("STRING", text[start:i], start, "".join(chars)))
            continue
        nxt = text[i + 1] if i + 1 < n else ""
        if c in _DIGITS or (c in "-." and (nxt in _DIGITS or (c == "-" and nxt == "."))):
            i = _scan_number(text, i)
            literal = text[start:i]
            try:
                number = float(literal)
            except ValueError:
                raise QuerySyntaxError(
                    text, start, f"{reprlib.repr(literal)} is not a number"
                ) from None
            if not math.isfinite(number):
                raise QuerySyntaxError(
                    text,
                    start,
                    f"the number {reprlib.repr(literal)} is out of range (beyond +-1.8e308)",
                )
            if i < n and _is_word_char(text[i]):
                raise QuerySyntaxError(
                    text, i, f"unexpected {text[i]!r} right after number {reprlib.repr(literal)}"
                )
            tokens.append(Token("NUMBER", literal, start, number))
            continue
        if _is_word_char(c):
            while i < n and _is_word_char(text[i]):
                i += 1
            tokens.append(Token("WORD", text[start:i], start, text[start:i]))
            continue
        two = text[i : i + 2]
        if two in ("<=", ">=", "==", "!=", "&&", "||"):
            tokens.append(Token("OP" if two not in ("&&", "||") else "PUNCT", two, start))
            i += 2
            continue
        if c in "<>":
            tokens.append(Token("OP", c, start))
            i += 1
            continue
        if c in "()[].,?!":
            tokens.append(Token("PUNCT", c, start))
            i += 1
            continue
        if c == "=":
            raise QuerySyntaxError(text, start, "single '=' is not an operator; use '=='")
        if c in "&|":
            raise QuerySyntaxError(text, start, f"single {c!r}; use '{c}{c}' or the word and/or")
        raise QuerySyntaxError(text, start, f"unexpected character {c!r}")
    tokens.append(Token("EOF", "", n))
    return tokens


def _scan_number(text: str, i: int) -> int:
    n = len(text)
    if text[i] == "-":
        i += 1
    while i < n and text[i] in _DIGITS:
        i += 1
    if (
        i < n
        and text[i] == "."
        and (i + 1 >= n or not text[i + 1].isalpha() or text[i + 1] in "eE")
    ):
        i += 1
        while i < n and text[i] in _DIGITS:
            i += 1
    if i < n and text[i] in "eE":
        j = i + 1
        if j < n and text[j] in "+-":
            j += 1
        if j < n and text[j] in _DIGITS:
            i = j
            while i < n and text[i] in _DIGITS:
                i += 1
    return i


@dataclass(frozen=True)
class Compare:
    """``path op value``."""

    path: Path
    op: str
    value: Literal


@dataclass(frozen=True)
class Has:
    """``has path``: the entity has a non-null value there."""

    path: Path


@dataclass(frozen=True)
class RelationPattern:
    """``relation(subject, verb, object)``; each term a name, ``None`` (``?``) or :data:`SELF`."""

    subject: Any
    verb: Any
    object: Any

    @property
    def uses_self(self) -> bool:
        """Whether the pattern tests entities through ``self`` (else it matches relations)."""
        return SELF in (self.subject, self.verb, self.object)


@dataclass(frozen=True)
class And:
    """All of ``items``."""

    items: tuple[Node, ...]


@dataclass(frozen=True)
class Or:
    """Any of ``items``."""

    items: tuple[Node, ...]


@dataclass(frozen=True)
class Not:
    """The negation of ``item``."""

    item: Node


Node = Union[Compare, Has, RelationPattern, And, Or, Not]  # noqa: UP007

_KEYWORDS = frozenset({"and", "or", "not", "has", "relation", "true", "false", "self"})


class _Parser:
    def __init__(self, text: str) -> None:
        self.text = text
        self.tokens = tokenize(text)
        self.i = 0
        self.depth = 0  # parentheses and negations open around the current token

    @property
    def tok(self) -> Token:
        return self.tokens[self.i]

    def fail(self, reason: str, token: Token | None = None) -> QuerySyntaxError:
        return QuerySyntaxError(self.text, (token or self.tok).position, reason)

    def describe(self, token: Token) -> str:
        return "the end of the query" if token.kind == "EOF" else reprlib.repr(token.text)

    def nest(self, token: Token) -> None:
        self.depth += 1
        if self.depth > MAX_QUERY_DEPTH:
            raise self.fail(
                f"the query nests parentheses and negations more than MAX_QUERY_DEPTH = "
                f"{MAX_QUERY_DEPTH} deep; simplify it",
                token,
            )

    def accept(self, *texts: str) -> bool:
        if self.tok.kind in ("PUNCT", "OP", "WORD") and self.tok.text in texts:
            self.i += 1
            return True
        return False

    def expect(self, text: str, what: str) -> None:
        if not self.accept(text):
            raise self.fail(f"expected {what} but found {self.describe(self.tok)}")

    def query(self) -> Node:
        if self.tok.kind == "EOF":
            raise self.fail("empty query; write a condition such as 'kind == object'")
        node = self.or_expr()
        if self.tok.kind != "EOF":
            raise self.fail(f"expected 'and', 'or' or the end but found {self.describe(self.tok)}")
        return node

    def or_expr(self) -> Node:
        items = [self.and_expr()]
        while self.accept("or", "||"):
            items.append(self.and_expr())
        return items[0] if len(items) == 1 else Or(tuple(items))

    def and_expr(self) -> Node:
        items = [self.unary()]
        while self.accept("and", "&&"):
            items.append(self.unary())
        return items[0] if len(items) == 1 else And(tuple(items))

    def unary(self) -> Node:
        negations = 0
        while self.tok.kind in ("WORD", "PUNCT") and self.tok.text in ("not", "!"):
            self.nest(self.tok)
            self.i += 1
            negations += 1
        node = self.primary()
        self.depth -= negations
        for _ in range(negations):
            node = Not(node)
        return node

    def primary(self) -> Node:
        tok = self.tok
        if self.accept("("):
            self.nest(tok)
            node = self.or_expr()
            self.expect(")", f"')' to close the '(' at position {tok.position}")
            self.depth -= 1
            return node
        if tok.kind == "WORD" and tok.text == "has":
            self.i += 1
            return Has(self.path())
        if tok.kind == "WORD" and tok.text == "relation":
            self.i += 1
            return self.relation()
        if tok.kind == "EOF":
            raise self.fail("the query ends where a condition should follow")
        path = self.path()
        op = self.tok
        if op.kind != "OP":
            raise self.fail(
                f"expected a comparison (< <= > >= == !=) after {reprlib.repr(path_key(path))} "
                f"but found {self.describe(op)}"
            )
        self.i += 1
        return Compare(path, op.text, self.literal())

    def path(self) -> Path:
        tok = self.tok
        if tok.kind != "WORD" or tok.text in _KEYWORDS or tok.text[0].isdigit():
            raise self.fail(f"expected a property name but found {self.describe(tok)}")
        self.i += 1
        parts: list[str | int] = [tok.text]
        while True:
            if self.accept("."):
                word = self.tok
                if word.kind != "WORD" or word.text[0].isdigit():
                    raise self.fail(f"expected a key after '.' but found {self.describe(word)}")
                parts.append(word.text)
                self.i += 1
            elif self.accept("["):
                index = self.tok
                if index.kind != "NUMBER" or not _DIGITS.issuperset(index.text):
                    raise self.fail(
                        f"expected a non-negative integer index but found {self.describe(index)}"
                    )
                if len(index.text) > 6 or int(index.text) >= MAX_SEQUENCE_LENGTH:
                    raise self.fail(
                        f"index {self.describe(index)} is out of range: no stored sequence has "
                        f"more than MAX_SEQUENCE_LENGTH = {MAX_SEQUENCE_LENGTH} items"
                    )
                parts.append(int(index.text))
                self.i += 1
                self.expect("]", "']'")
            else:
                return tuple(parts)

    def literal(self) -> Literal:
        tok = self.tok
        if tok.kind == "NUMBER":
            self.i += 1
            return float(tok.value)
        if tok.kind == "STRING":
            self.i += 1
            return str(tok.value)
        if tok.kind == "WORD":
            if tok.text in ("true", "false"):
                self.i += 1
                return tok.text == "true"
            if tok.text in _KEYWORDS:
                raise self.fail(f"{tok.text!r} is a keyword; quote it to compare with the word")
            self.i += 1
            return tok.text
        raise self.fail(
            f"expected a value (number, word, 'string', true/false) but found {self.describe(tok)}"
        )

    def relation(self) -> RelationPattern:
        self.expect("(", "'(' after 'relation'")
        terms = [self.term()]
        for _ in range(2):
            self.expect(",", "',' between the subject, verb and object")
            terms.append(self.term())
        self.expect(")", "')' after the three terms of relation(subject, verb, object)")
        return RelationPattern(*terms)

    def term(self) -> Any:
        tok = self.tok
        if self.accept("?"):
            return None
        if tok.kind == "WORD" and tok.text == "self":
            self.i += 1
            return SELF
        if tok.kind in ("WORD", "STRING"):
            self.i += 1
            return tok.value
        raise self.fail(f"expected a name, '?' or 'self' but found {self.describe(tok)}")


def parse(text: str) -> Node:
    """Parse a query into its syntax tree.

    Raises:
        QuerySyntaxError: with the 0-based position of the first error.
    """
    return _Parser(text).query()


def path_key(path: Path) -> str:
    """The canonical text of a path: ``("position", 2)`` -> ``"position[2]"``."""
    out = str(path[0])
    for part in path[1:]:
        out += f"[{part}]" if isinstance(part, int) else f".{part}"
    return out


def resolve(view: Mapping[str, Any], path: Path) -> Any:
    """The value at ``path`` in an entity's query view, or :data:`MISSING`."""
    value: Any = view
    for part in path:
        if isinstance(part, int):
            if not isinstance(value, list | tuple) or part >= len(value):
                return MISSING
        elif not isinstance(value, Mapping) or part not in value:
            return MISSING
        value = value[part]
    return MISSING if value is None else value


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def compare(value: Any, op: str, literal: Literal) -> bool:
    """One comparison with the query semantics (see the module docstring)."""
    if value is MISSING:
        return False
    if isinstance(literal, bool):
        same = isinstance(value, bool)
    elif isinstance(literal, str):
        same = isinstance(value, str)
    else:
        same = _is_number(value)
    if op == "==":
        return same and value == literal
    if op == "!=":
        return not (same and value == literal)
    if not same or isinstance(literal, bool):
        return False
    return bool(COMPARISONS[op](value, literal))


def _term_matches(term: Any, value: str, self_name: str | None) -> bool:
    if term is None:
        return True
    if term is SELF:
        return value == self_name
    return bool(value == term)


def relation_matches(
    pattern: RelationPattern, triple: tuple[str, str, str], self_name: str | None
) -> bool:
    """Whether ``(subject, verb, object)`` fits the pattern, ``self`` standing for ``self_name``."""
    return (
        _term_matches(pattern.subject, triple[0], self_name)
        and _term_matches(pattern.verb, triple[1], self_name)
        and _term_matches(pattern.object, triple[2], self_name)
    )


def evaluate(
    node: Node, view: Mapping[str, Any], relations: Iterable[tuple[str, str, str]] = ()
) -> bool:
    """Whether one entity (its query view) satisfies a query: the reference semantics.

    Args:
        node: a parsed query.
        view: the entity's :meth:`~pps_bt.knowledge.entities.Entity.query_view`.
        relations: ``(subject, verb, object)`` of every stored relation (for ``self``).
    """
    if isinstance(node, Compare):
        return compare(resolve(view, node.path), node.op, node.value)
    if isinstance(node, Has):
        return resolve(view, node.path) is not MISSING
    if isinstance(node, And):
        return all(evaluate(item, view, relations) for item in node.items)
    if isinstance(node, Or):
        return any(evaluate(item, view, relations) for item in node.items)
    if isinstance(node, Not):
        return not evaluate(node.item, view, relations)
    if node.uses_self:
        name = view.get("name")
        return any(relation_matches(node, triple, name) for triple in relations)
    if view.get("kind") != "relation":
        return False
    return relation_matches(node, (view["subject"], view["verb"], view["object"]), None)
