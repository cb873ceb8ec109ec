"""The run log (SQLite via sqlite-utils): `Store` writes, `cell.store.queries` reads, migrations own the schema."""

from cell.store.store import Store, StoreError, cell_home, code_version, default_db_path

__all__ = ["Store", "StoreError", "cell_home", "code_version", "default_db_path"]
