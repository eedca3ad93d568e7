"""User-facing errors.

Every problem caused by the user's input (a path, a bag, a topic, a config key) is raised as a
`VagnError`; the CLI prints its one-line message and exits with code 2. Anything else is a bug and
keeps its traceback.
"""

from __future__ import annotations


class VagnError(Exception):
    """Bad input: the message is one line naming the file, topic or field at fault."""

    exit_code = 2

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(message.split()))
        self.message = " ".join(message.split())

    def __str__(self) -> str:
        return self.message
