"""Errors raised for bad user input.

Every error names the field that is wrong and says what is allowed, so that
``cli.py`` can print it as one line and exit with code 2.
"""
from __future__ import annotations


class DesignError(ValueError):
    """A design input is invalid or leads to an ill-posed controller.

    Parameters
    ----------
    field : str
        Name of the offending parameter, matrix or option (as the user spells it).
    message : str
        What is wrong and what is allowed / what to change.
    """

    def __init__(self, field: str, message: str):
        self.field = field
        self.message = message
        super().__init__(f"{field}: {message}")
