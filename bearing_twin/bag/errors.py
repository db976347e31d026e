"""
The error types of the bag layer: one base, one type per kind of failure.

Every one derives from :class:`BagError`, which derives from ValueError; ``bearing-twin``
prints any of them as one line and exits with code 2, without a traceback.
"""


class BagError(ValueError):
    """A bag cannot be used: the message is one line that names the problem."""


class ReaderError(BagError):
    """A bag cannot be opened or read, or lacks what was asked of it (topic, type, inputs)."""


class WriterError(BagError):
    """A bag or recording cannot be created, written or closed."""


class DecodeError(BagError):
    """A message's bytes cannot be decoded (corrupt data)."""


class EncodeError(BagError):
    """A message cannot be encoded (unknown type, field values that do not fit)."""


def one_line(exc: BaseException) -> str:
    """Return the text of an exception on one line, at most 160 characters."""
    text = ' '.join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 160 else text[:157] + '...'
