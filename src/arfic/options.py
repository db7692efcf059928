"""The command line's shared options: the ``--out`` folder type and ``--import MODULE``."""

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


def _import_extensions(ctx, param, value):
    from arfic.extensions import load, load_entry_points

    load_entry_points()
    load(value)  # a module that cannot be imported: a ConfigError naming it (one line, exit 2)
    return value


def import_option(command):
    """``--import MODULE`` (repeatable) on a command: extension modules imported before the command runs."""
    return click.option(
        "--import", "imports", multiple=True, metavar="MODULE", is_eager=True, expose_value=False,
        callback=_import_extensions,
        help="An extension to import first (registers its controller and load kinds): a module name or a .py "
             "file; repeatable. Modules of the 'arfic.extensions' entry-point group are always imported.")(command)
