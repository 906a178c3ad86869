# The SQLite store (see the storage issue); nothing here yet.
