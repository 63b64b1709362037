"""The errors the OPC raises: one branch of :class:`pps_bt.errors.PPSBTError`.

Every error is raised *before* anything stored changes: a failed write, a rejected query
or a database that cannot be opened leaves the store (and its file) exactly as it was.
Each message names the bad value and what to do instead.
"""

from __future__ import annotations

from pps_bt.errors import ConfigurationError, PPSBTError

__all__ = [
    "KnowledgeError",
    "EntityValidationError",
    "PropertyTypeError",
    "UnknownEntityError",
    "DuplicateNameError",
    "DanglingReferenceError",
    "ImmutablePropertyError",
    "EntityLockedError",
    "QuerySyntaxError",
    "DatabaseError",
    "CorruptDatabaseError",
    "DatabaseLockedError",
    "ReadOnlyError",
    "HistoryDisabledError",
    "SnapshotFormatError",
]


class KnowledgeError(PPSBTError):
    """Root of every error of :mod:`pps_bt.knowledge`."""


class EntityValidationError(KnowledgeError, ConfigurationError):
    """An entity field is malformed or out of range (NaN position, valence outside [-1, 1], ...)."""


class PropertyTypeError(EntityValidationError, TypeError):
    """A property value has a type the OPC cannot store (only JSON-like values are kept)."""


class UnknownEntityError(KnowledgeError, LookupError):
    """No entity with that id or name is stored (never added, deleted, or expired)."""

    def __str__(self) -> str:  # LookupError would quote the message like a key
        return str(self.args[0]) if self.args else ""


class DuplicateNameError(KnowledgeError):
    """Another stored entity already has that name; names identify entities in relations."""


class DanglingReferenceError(KnowledgeError):
    """A relation names an entity that is not stored, or a rename would orphan a relation."""


class ImmutablePropertyError(KnowledgeError):
    """``set`` tried to change what identifies an entity (id, kind, a relation's triple)."""


class EntityLockedError(KnowledgeError):
    """The entity is locked by another writer; only its owner may change or delete it."""


class QuerySyntaxError(KnowledgeError, ConfigurationError):
    """An ``ask`` query string does not follow the grammar.

    Attributes:
        query: the query as given.
        position: 0-based character offset of the error in ``query``.
        reason: what was wrong there.
    """

    def __init__(self, query: str, position: int, reason: str) -> None:
        self.query = query
        self.position = position
        self.reason = reason
        start = max(0, min(position - _CONTEXT, len(query) - 2 * _CONTEXT))
        excerpt = query[start : start + 2 * _CONTEXT]  # a long query is shown around the error
        prefix = "..." if start > 0 else ""
        suffix = "..." if start + 2 * _CONTEXT < len(query) else ""
        caret = " " * (len(prefix) + position - start) + "^"
        super().__init__(
            f"bad query at position {position}: {reason}\n  {prefix}{excerpt}{suffix}\n  {caret}"
        )


_CONTEXT = 40
"""Characters of a long query shown on each side of an error position."""


class DatabaseError(KnowledgeError):
    """The SQLite database behind the store cannot be used."""


class CorruptDatabaseError(DatabaseError):
    """The file is not an OPC database, or its content is damaged."""


class DatabaseLockedError(DatabaseError):
    """Another process (or another OPC) holds the database file."""


class ReadOnlyError(KnowledgeError):
    """A write was attempted on a store opened read-only."""


class HistoryDisabledError(KnowledgeError):
    """A past instant was asked of a store that does not keep its history."""


class SnapshotFormatError(KnowledgeError, ConfigurationError):
    """A snapshot dict does not have the documented form."""
