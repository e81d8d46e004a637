"""Database targets: a SQLite path or a ``postgresql://`` URL (with its password masked); backend selection."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the store imports this module
    from gpdmp.learning.database.store import MovementDatabase


#: URL schemes that name a PostgreSQL server instead of a SQLite file
DATABASE_URL_SCHEMES = ("postgresql://", "postgres://")


def is_database_url(target: Any) -> bool:
    """Whether ``target`` is a ``postgresql://`` (or ``postgres://``) URL, not a file path."""
    return isinstance(target, str) and target.lower().startswith(DATABASE_URL_SCHEMES)


class DatabaseURL(str):
    """A ``postgresql://`` URL that prints with its password masked.

    ``str()``, ``repr()`` and f-strings show ``postgresql://user:***@host/db``;
    :attr:`unmasked` (what :class:`MovementDatabase` connects with) keeps the
    password. The CLI's ``--db`` gives one, so no message can print the password.
    """

    __slots__ = ()

    @property
    def unmasked(self) -> str:
        """The URL with its password."""
        return str.__str__(self)

    def __str__(self) -> str:
        return describe_target(str.__str__(self))

    def __repr__(self) -> str:
        return repr(str(self))

    def __format__(self, spec: str) -> str:
        return format(str(self), spec)


def open_database(target: str | os.PathLike[str], **kwargs: Any) -> MovementDatabase:
    """Open the movement database at a SQLite path or a ``postgresql://`` URL.

    The same as ``MovementDatabase(target, **kwargs)``; a URL such as
    ``postgresql://user:password@host:5432/dbname`` opens the shared PostgreSQL
    backend (``pip install gpdmp[postgres]``), anything else a SQLite file.
    """
    from gpdmp.learning.database.store import MovementDatabase  # the store imports this module

    return MovementDatabase(target, **kwargs)


def describe_target(target: str | os.PathLike[str]) -> str:
    """A path as it is, a URL with its password masked (safe to print)."""
    if is_database_url(target):
        from gpdmp.learning.postgres import mask_url

        return mask_url(str(target))
    return str(target)
