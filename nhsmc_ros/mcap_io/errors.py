"""The storage package's errors, importable without the MCAP and compression libraries."""


class BagError(Exception):
    """A recording that cannot be read or written; the message names the file and what is
    wrong."""


class UnsupportedEncoding(BagError):
    """A valid recording in an encoding this package does not decode (big-endian CDR, say):
    not damage; the message names the topic and the encoding."""


class TruncatedBag(BagError):
    """A recording without its end (a recorder killed, a copy cut short): `nhsmc recover`
    salvages its intact part, and the analysis reads that part (`recover.open_salvaged`)."""
