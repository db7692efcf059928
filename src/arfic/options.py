"""The command line's ``--out`` folder type (a click parameter type, shared by every command)."""

from __future__ import annotations

from pathlib import Path

import click


class OutFolder(click.Path):
    """A folder path for ``--out``; an empty one is refused instead of being read as the current folder.

    (``--out "$OUT" --force`` with ``OUT`` unset would otherwise replace the current folder as a whole.)
    """

    def __init__(self) -> None:
        super().__init__(file_okay=False, path_type=Path)

    def convert(self, value, param, ctx):
        if isinstance(value, str) and not value.strip():
            self.fail("an empty path (it would be the current folder); give a folder name", param, ctx)
        return super().convert(value, param, ctx)
