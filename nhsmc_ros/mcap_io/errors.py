"""The storage package's errors, importable without the MCAP and compression libraries."""


class BagError(Exception):
    """A recording that cannot be read or written; the message names the file and what is
    wrong."""
