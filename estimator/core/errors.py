"""Typed errors raised by sunlit's core code.

Command-line entry points and the Blender add-on catch :class:`SunlitError` and show its message
without a traceback; anything else is a bug.
"""

import unicodedata


class SunlitError(Exception):
    """Base class for every error that is the user's input, not a bug."""


class InputError(SunlitError, ValueError):
    """An argument or file is out of range or malformed. The message names the argument."""


class ModelError(SunlitError):
    """A model file is missing, corrupt, or does not match what the code expects."""


LINE_BREAKING = {"\u2028", "\u2029", "\x85"}  # besides the control characters, what ends a line somewhere


def one_line(text) -> str:
    """A message as one line: control characters (a newline or tab in a file name) and line separators written
    as their escapes, so that a warning or an error never splits over lines a reader (or a log filter) takes
    for others. Other characters stay as they are (a narrow no-break space in a screenshot's name)."""
    return "".join(repr(c)[1:-1] if c in LINE_BREAKING or unicodedata.category(c) == "Cc" else c
                   for c in str(text))
