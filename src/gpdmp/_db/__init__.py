"""Database backends behind :class:`gpdmp.database.MovementDatabase`.

The SQLite backend is :class:`~gpdmp.database.MovementDatabase` itself; the
PostgreSQL backend (:mod:`gpdmp._db.postgres`) is a subclass that replaces only
the connection, transaction and schema-header layer and shares every query,
validation, checksum and row encoding.
"""
