"""Result folders: the manifest, one-shot transactions, long-running folders.

The rules (also in ``docs/results.md``):

* every command that writes ``--out`` ends by writing ``manifest.json`` last:
  command and arguments, the scenario's digest, versions, git commit, start and
  end time, ``status`` (``complete`` or ``incomplete``) and each file with its
  size and sha256 (:func:`write_manifest`);
* a one-shot command (``run``, ``reproduce``, …) writes into a temporary sibling
  folder that is renamed into place at the end (:class:`ResultFolder`); on any
  error or signal the previous folder is untouched and the temporary one
  removed; temporaries left by a killed process are removed by the next run;
* a long-running command (``sweep``, ``control``, …) writes closed part files
  into the folder itself (:class:`LongRunFolder`); its manifest says
  ``incomplete`` until a clean end;
* the same command (and identity, e.g. the scenario file) over its own folder
  replaces it (one-shot) or resumes it (long-running); a folder written by
  anything else is refused unless ``force``.

Errors a user can fix before any work raise :class:`FolderError` (the CLI prints
it as one ``arfic: error:`` line and exits 2).
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import re
import shlex
import shutil
import signal
import sys
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from arfic.core import portable
from arfic.io.provenance import git_commit, now_utc, versions

MANIFEST = "manifest.json"
MANIFEST_FORMAT = 1
_TEMP_RE = re.compile(r"^\.(?P<name>.+)\.arfic-(?P<pid>\d+)\.(?P<kind>tmp|old)$")


class FolderError(ValueError):
    """``--out`` cannot be used as asked (not a folder, someone else's, not writable): one line."""


def input_identity(path: str | Path | None) -> str | None:
    """How a manifest's ``identity`` names an input file: its resolved path, so the same file reached
    through a link (``scenarios/paper/…``) or a relative path is the same input."""
    return None if path is None else str(Path(path).resolve())


def file_entry(path: Path, root: Path) -> dict[str, Any]:
    """``{"path", "size", "sha256"}`` of one file, the path relative to ``root``."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(1 << 20):
            h.update(chunk)
    return {"path": path.relative_to(root).as_posix(), "size": path.stat().st_size, "sha256": h.hexdigest()}


def _files(root: Path) -> list[Path]:
    return sorted(p for p in root.rglob("*") if p.is_file() and p.name != MANIFEST and not p.name.startswith("."))


def write_manifest(
    folder: str | Path,
    *,
    command: str,
    args: Sequence[str],
    status: str,
    start: str,
    end: str | None = None,
    scenario_digest: str | None = None,
    identity: Mapping[str, Any] | None = None,
    extra: Mapping[str, Any] | None = None,
    _hashes: dict | None = None,
) -> Path:
    """Write ``folder/manifest.json`` (atomically, after every other file) and return its path.

    ``status`` is ``"complete"`` or ``"incomplete"``; every file in the folder
    (hidden temporaries excepted) is listed with its size and sha256.
    ``extra`` adds keys (e.g. ``timings``, ``error``).
    """
    if status not in ("complete", "incomplete"):
        raise ValueError(f"status must be 'complete' or 'incomplete', not {status!r}")
    folder = Path(folder)
    commit, dirty = git_commit()
    files = []
    for p in _files(folder):
        st = p.stat()
        key = (str(p), st.st_size, st.st_mtime_ns)
        if _hashes is not None and key in _hashes:
            files.append(_hashes[key])
        else:
            files.append(file_entry(p, folder))
            if _hashes is not None:
                _hashes[key] = files[-1]
    data = {
        "arfic_manifest": MANIFEST_FORMAT,
        "command": command,
        "args": list(args),
        "identity": dict(identity or {}),
        "scenario_digest": scenario_digest,
        "arfic_version": versions()["arfic"],
        "git_commit": commit,
        "git_dirty": dirty,
        "versions": versions(),
        "numerics": portable.state(),
        "start": start,
        "end": end or now_utc(),
        "status": status,
        **dict(extra or {}),
        "files": files,
    }
    path = folder / MANIFEST
    tmp = folder / f".{MANIFEST}.{os.getpid()}.tmp"
    try:
        tmp.write_text(json.dumps(data, indent=2, default=str) + "\n", encoding="utf-8")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def read_manifest(folder: str | Path) -> dict[str, Any] | None:
    """The folder's manifest, or ``None`` when it has none (or an unreadable one)."""
    from arfic.io.bounded import read_bytes

    try:  # bounded, and a FIFO or a device under the name refused rather than read (it would block)
        data = json.loads(read_bytes(Path(folder) / MANIFEST, "manifest", 64 << 20).decode("utf-8"))
    except ValueError:  # a ConfigError or bad JSON or text: no manifest arfic wrote
        return None
    return data if isinstance(data, dict) else None


def verify_manifest(folder: str | Path) -> list[str]:
    """Problems found checking the folder against its manifest (empty: every file matches)."""
    folder = Path(folder)
    m = read_manifest(folder)
    if m is None:
        return [f"{folder}: no readable {MANIFEST}"]
    problems = []
    for entry in m.get("files", []):
        p = folder / entry["path"]
        if not p.is_file():
            problems.append(f"{entry['path']}: missing")
        elif file_entry(p, folder) != entry:
            problems.append(f"{entry['path']}: size or sha256 differs from the manifest")
    return problems


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clean_stale(out: Path) -> list[Path]:
    """Remove the temporaries of dead processes beside ``out``; restore an ``.old`` left mid-swap."""
    removed = []
    try:
        siblings = list(out.parent.iterdir())
    except OSError:
        return removed
    for p in siblings:
        m = _TEMP_RE.match(p.name)
        if not m or m.group("name") != out.name or _pid_alive(int(m.group("pid"))):
            continue
        if m.group("kind") == "old" and not out.exists():
            os.replace(p, out)  # killed between the two renames: the previous folder comes back
            continue
        shutil.rmtree(p, ignore_errors=True)
        removed.append(p)
    return removed


def _check_owner(
    out: Path, command: str, identity: Mapping[str, Any], force: bool, earlier: Callable[[Path], bool] | None = None
) -> str:
    """``"new"`` (absent or empty), ``"own"`` (this command's), ``"earlier"`` (no manifest, but
    ``earlier(out)`` recognises what an earlier version of the command wrote) or ``"forced"``;
    else FolderError."""
    if out.exists() and not out.is_dir():
        raise FolderError(f"--out {out}: exists and is not a folder")
    if not out.exists():
        return "new"
    try:
        if not any(out.iterdir()):
            return "new"
    except OSError as e:
        raise FolderError(f"--out {out}: cannot read the folder ({e.strerror})") from None
    m = read_manifest(out)
    if m is not None and m.get("command") == command and m.get("identity", {}) == dict(identity):
        return "own"
    if m is None and earlier is not None and earlier(out):
        return "earlier"
    if force:
        return "forced"
    if m is None:
        what = "a folder that arfic did not write (no manifest.json)"
    else:
        args = m.get("args")
        line = " ".join([f"arfic {m.get('command')}", *(shlex.quote(str(a)) for a in args or ())])
        what = f"a folder written by `{line}`" + (
            ", with other inputs than this one" if m.get("command") == command else ""
        )
    raise FolderError(f"--out {out}: {what}; choose another folder or pass --force to replace it")


def _describe_os_error(e: OSError) -> str:
    where = f"{e.filename}: " if getattr(e, "filename", None) else ""
    if e.errno == errno.ENOSPC:
        return f"{where}no space left on the device"
    if e.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        return f"{where}permission denied" if e.errno != errno.EROFS else f"{where}read-only file system"
    return f"{where}{e.strerror or e}"


class ResultFolder:
    """One-shot result folder as a transaction (a ``with`` block).

    Inside the block, write into :attr:`path` (a temporary sibling of ``out``);
    at a clean exit the manifest is written last and the folder renamed into
    place, replacing the previous one; on an exception or signal the temporary
    folder is removed and ``out`` is as it was.  The ownership check runs in the
    constructor, before any work, and raises :class:`FolderError`.  ``earlier``
    recognises a folder (without a manifest) that an earlier version of the
    command wrote: it is replaced as the command's own.

    Example::

        rf = ResultFolder(out, command="run", args=sys.argv[2:], identity={"scenario": str(path)},
                          force=force, scenario_digest=prov["scenario_digest"])
        with rf:
            write_table(rf.path / "timeseries.parquet", columns, units, prov)
            rf.timings["simulate_s"] = 0.12
        print(f"wrote {', '.join(rf.written)} to {rf.out}")
    """

    def __init__(
        self,
        out: str | Path,
        *,
        command: str,
        args: Sequence[str] = (),
        identity: Mapping[str, Any] | None = None,
        force: bool = False,
        scenario_digest: str | None = None,
        earlier: Callable[[Path], bool] | None = None,
    ) -> None:
        self.out = Path(out).resolve()  # a link to a folder: the folder is checked and replaced, the link kept
        self.command = command
        self.args = list(args)
        self.identity = dict(identity or {})
        self.scenario_digest = scenario_digest
        self.start = now_utc()
        self.timings: dict[str, float] = {}
        self.extra: dict[str, Any] = {}
        self.written: list[str] = []
        self.status = "complete"
        clean_stale(self.out)
        self.mode = _check_owner(self.out, command, self.identity, force, earlier)
        parent = self.out.parent
        if not parent.is_dir():
            try:
                parent.mkdir(parents=True, exist_ok=True)
            except OSError as e:
                raise FolderError(f"--out {out}: cannot create the folder {parent} ({_describe_os_error(e)})") from None
        if not os.access(parent, os.W_OK | os.X_OK):
            raise FolderError(f"--out {out}: the folder {parent} is not writable")
        self.path = parent / f".{self.out.name}.arfic-{os.getpid()}.tmp"

    def __enter__(self) -> "ResultFolder":
        shutil.rmtree(self.path, ignore_errors=True)
        try:
            self.path.mkdir()
        except OSError as e:
            raise FolderError(f"--out {self.out}: cannot create a folder beside it ({_describe_os_error(e)})") from None
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is not None:
            shutil.rmtree(self.path, ignore_errors=True)
            return False
        try:
            self.written = [p.relative_to(self.path).as_posix() for p in _files(self.path)]
            write_manifest(
                self.path,
                command=self.command,
                args=self.args,
                status=self.status,
                start=self.start,
                scenario_digest=self.scenario_digest,
                identity=self.identity,
                extra={"timings": self.timings, **self.extra} if self.timings else self.extra,
            )
            self._swap()
        except BaseException:
            shutil.rmtree(self.path, ignore_errors=True)
            raise
        return False

    def _swap(self) -> None:
        """Rename the new folder into place with SIGINT/SIGTERM held back (delivered after)."""
        old = self.out.parent / f".{self.out.name}.arfic-{os.getpid()}.old"
        held = {signal.SIGINT, signal.SIGTERM}
        prev = signal.pthread_sigmask(signal.SIG_BLOCK, held) if hasattr(signal, "pthread_sigmask") else None
        try:
            if self.out.exists():
                os.replace(self.out, old)
            os.replace(self.path, self.out)
        finally:
            if prev is not None:
                signal.pthread_sigmask(signal.SIG_SETMASK, prev)
        shutil.rmtree(old, ignore_errors=True)


class LongRunFolder:
    """The folder of a long-running command: closed parts, resumable, manifest ``incomplete`` until the end.

    The constructor checks ownership (same command and identity: resume; empty:
    new; anyone else's: :class:`FolderError` unless ``force``, which clears it)
    and writes an ``incomplete`` manifest at once, so even a killed process
    leaves a folder that says what it is.  Call :meth:`update` after each
    closed part (cheap: unchanged files are not hashed again) and
    :meth:`finish` at a clean end.  Used as a ``with`` block, an exception
    leaves the manifest ``incomplete`` with the error named.

    Example::

        with LongRunFolder(out, command="sweep", args=argv, identity={"grid": digest}, force=force) as lf:
            pw = PartWriter(lf.path / "results", units, prov, rows_per_part=50)
            ...; pw.flush(); lf.update()
            pw.close(); consolidate(lf.path / "results", lf.path / "results.parquet")
            lf.finish()                       # status complete
    """

    def __init__(
        self,
        out: str | Path,
        *,
        command: str,
        args: Sequence[str] = (),
        identity: Mapping[str, Any] | None = None,
        force: bool = False,
        scenario_digest: str | None = None,
    ) -> None:
        self.path = Path(out).resolve()
        self.command = command
        self.args = list(args)
        self.identity = dict(identity or {})
        self.scenario_digest = scenario_digest
        self.start = now_utc()
        self.timings: dict[str, float] = {}
        self.extra: dict[str, Any] = {}
        self._hashes: dict = {}
        self.finished = False
        self.mode = _check_owner(self.path, command, self.identity, force)
        self.resumed = self.mode == "own"
        try:
            if self.mode == "forced":
                shutil.rmtree(self.path)
            self.path.mkdir(parents=True, exist_ok=True)
            self.update()
        except OSError as e:
            raise FolderError(f"--out {out}: cannot write the folder ({_describe_os_error(e)})") from None

    def update(self, status: str = "incomplete", **extra: Any) -> Path:
        """Rewrite the manifest with the files as they are now."""
        self.extra.update(extra)
        more = {"timings": self.timings, **self.extra} if self.timings else dict(self.extra)
        return write_manifest(
            self.path,
            command=self.command,
            args=self.args,
            status=status,
            start=self.start,
            scenario_digest=self.scenario_digest,
            identity=self.identity,
            extra=more,
            _hashes=self._hashes,
        )

    def finish(self) -> Path:
        self.finished = True
        return self.update("complete")

    def __enter__(self) -> "LongRunFolder":
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is not None and not self.finished:
            reason = {KeyboardInterrupt: "interrupted (SIGINT)"}.get(exc_type, None)
            if reason is None and exc_type is SystemExit and getattr(exc, "code", None) == 143:
                reason = "terminated (SIGTERM)"
            try:
                self.update("incomplete", error=reason or f"{exc_type.__name__}: {exc}")
            except OSError:
                pass  # e.g. the disk is full: the previous manifest (incomplete) stays
        return False


def describe_error(e: BaseException) -> str:
    """A one-line description of an error met while writing results."""
    if isinstance(e, OSError):
        return _describe_os_error(e)
    return f"{type(e).__name__}: {e}"


def argv() -> list[str]:
    """The command's arguments as typed (for the manifest)."""
    return list(sys.argv[1:])
