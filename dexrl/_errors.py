"""The line of an exception's text that an error message quotes."""

from __future__ import annotations


def first_line(error: BaseException) -> str:
    """The exception's first line of text, or its type's name when it has none.

    Library errors (torch, json, h5py) span many lines; a dexrl message quotes
    the first, which says what went wrong, and names the file itself.
    """
    return (str(error).splitlines() or [type(error).__name__])[0] or type(error).__name__


def one_line(error: BaseException) -> str:
    """The exception's whole text on one line (whitespace collapsed), or its type's name when it has none.

    For errors whose first line alone does not say what went wrong (h5py, a pickle stream, minari).
    """
    return " ".join(str(error).split()) or type(error).__name__
