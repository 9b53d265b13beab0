"""All or nothing on disk: a command writes into a temporary folder beside its target, and
only a complete run moves the files into place (os.replace: atomic per file, the moves run
with Ctrl-C deferred). A failing or interrupted command leaves the previous output as it
was, and no temporary folder behind."""
from __future__ import annotations

import os
import shutil
import signal
import threading
from contextlib import contextmanager
from pathlib import Path

from codegen.errors import SpecError


class _DeferInterrupt:
    """Hold SIGINT while the files move; raise it afterwards."""

    def __enter__(self):
        self.hit = False
        self.active = threading.current_thread() is threading.main_thread()
        if self.active:
            self.old = signal.signal(signal.SIGINT, self._handler)
        return self

    def _handler(self, signum, frame):
        self.hit = True

    def __exit__(self, *exc):
        if self.active:
            signal.signal(signal.SIGINT, self.old)
            if self.hit:
                raise KeyboardInterrupt
        return False


def _files(root: Path) -> list[Path]:
    return sorted(p.relative_to(root) for p in root.rglob("*") if p.is_file())


def _check_targets(stage: Path, target: Path) -> None:
    """Every staged file's place must be free for a file: no folder where a file goes, no file
    where a folder goes. Checked before anything moves."""
    if target.exists() and not target.is_dir():
        raise SpecError(str(target), "is a file, not a folder", "remove it or choose another output folder")
    for rel in _files(stage):
        dest = target / rel
        if dest.is_dir():
            raise SpecError(str(dest), "is a folder where pecgen writes a file", "remove or rename that folder")
        for parent in list(dest.parents)[:len(rel.parts) - 1]:
            if parent.exists() and not parent.is_dir():
                raise SpecError(str(parent), "is a file where pecgen needs a folder", "remove or rename that file")


def _unwritable(target: Path, exc: OSError) -> SpecError:
    """The error for an output folder pecgen cannot write: it names the folder, not the stage."""
    return SpecError(str(target), f"cannot write there ({exc.strerror or type(exc).__name__})",
                     "choose an output folder you can write to")


@contextmanager
def staged_folder(target: Path):
    """``with staged_folder(out) as stage:`` write into ``stage``; on success each file moves
    to the same place under ``out`` (other files in ``out`` are left alone)."""
    target = Path(target).resolve()          # "-o ." stages beside the folder, not inside it
    target.parent.mkdir(parents=True, exist_ok=True)
    stage = target.parent / f".{target.name}.partial-{os.getpid()}"
    try:
        shutil.rmtree(stage, ignore_errors=True)
        try:
            stage.mkdir()
        except OSError as exc:           # the folder pecgen writes beside is not writable (e.g. /proc)
            raise _unwritable(target, exc) from None
        yield stage
        _check_targets(stage, target)
        with _DeferInterrupt():
            for rel in _files(stage):
                dest = target / rel
                if dest.is_file() and dest.read_bytes() == (stage / rel).read_bytes():
                    continue               # unchanged: not touched (make and editors see no change)
                try:
                    dest.parent.mkdir(parents=True, exist_ok=True)
                    os.replace(stage / rel, dest)
                except OSError as exc:   # e.g. a folder on another file system than its parent (/proc)
                    raise _unwritable(target, exc) from None
    finally:
        # the files left in the stage (the unchanged ones) go with Ctrl-C deferred too: an
        # interrupt inside rmtree would leave the temporary folder behind
        with _DeferInterrupt():
            shutil.rmtree(stage, ignore_errors=True)
