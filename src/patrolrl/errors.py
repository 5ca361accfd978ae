"""User-facing errors: one exception type whose message is a single readable line.

The CLI catches :class:`PatrolError` and prints its message without a traceback, so every
check on user input (files, options) raises it with a message that names the culprit.
"""

from __future__ import annotations


class PatrolError(ValueError):
    """A problem with user input: a bad file, option or argument."""


class InstanceError(PatrolError):
    """An instance file or graph that cannot be turned into a valid instance."""

    def __init__(self, source: str, problem: str) -> None:
        self.source = source
        self.problem = problem
        super().__init__(f"{source}: {problem}")
