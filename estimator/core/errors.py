"""Typed errors raised by sunlit's core code.

Command-line entry points and the Blender add-on catch :class:`SunlitError` and show its message
without a traceback; anything else is a bug.
"""


class SunlitError(Exception):
    """Base class for every error that is the user's input, not a bug."""


class InputError(SunlitError, ValueError):
    """An argument or file is out of range or malformed. The message names the argument."""


class ModelError(SunlitError):
    """A model file is missing, corrupt, or does not match what the code expects."""
