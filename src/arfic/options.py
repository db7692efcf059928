"""The command line's ``--out`` folder type (a click parameter type, shared by every command)."""

from __future__ import annotations

from pathlib import Path

import click


class OutFolder(click.Path):
    """A folder path for ``--out``; one that ``--force`` must not replace is refused.

    Refused: an empty path (click reads it as the current folder: ``--out "$OUT" --force`` with
    ``OUT`` unset), the current folder or one of its ancestors (``.``, ``..``, ``/``) and the home
    folder, each of which ``--force`` would replace as a whole.
    """

    def __init__(self) -> None:
        super().__init__(file_okay=False, path_type=Path)

    def convert(self, value, param, ctx):
        if isinstance(value, str) and not value.strip():
            self.fail("an empty path (it would be the current folder); give a folder name", param, ctx)
        path = super().convert(value, param, ctx)
        where = path.resolve()
        cwd = Path.cwd().resolve()
        if where == cwd or where in cwd.parents or where == Path.home().resolve():
            what = ("the home folder" if where == Path.home().resolve() else
                    "the current folder" if where == cwd else "an ancestor of the current folder")
            self.fail(f"{str(value)!r} is {what} ({where}), which --force would replace as a whole; "
                      "give a folder of its own, e.g. results/run1", param, ctx)
        return path
