# Tests of the SQLite store (storage/).
