"""The one error type for bad user input.

Everything a user can get wrong (a config field, a scenario file, a command-line option, a
position handed to the controller) raises :class:`InputError` with a message that names the
field, the value and what was expected. The command line catches this type alone, so a real bug
still shows its traceback.
"""

from __future__ import annotations

__all__ = ["InputError"]


class InputError(ValueError):
    """Bad input: the message names the field, the value and what was expected."""
