"""Atomic destinations: a dataset is built in a temporary sibling and renamed into place at the end.

A destination that exists and is not empty (a folder with entries, a file with bytes) is refused before any
work starts, and again at the rename, so an export never overwrites or mixes with earlier data. On any
error the temporary sibling is removed and the destination is left as it was.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path

from .errors import DestinationNotEmpty


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _check_dir(dest: Path) -> None:
    if dest.exists() and (not dest.is_dir() or any(dest.iterdir())):
        raise DestinationNotEmpty(str(dest))


def _check_file(dest: Path) -> None:
    if dest.exists() and (not dest.is_file() or dest.stat().st_size > 0):
        raise DestinationNotEmpty(str(dest))


class StagedDir:
    """A temporary folder beside ``dest`` that ``commit`` renames to ``dest`` and ``abort`` removes."""

    def __init__(self, dest: str | os.PathLike) -> None:
        self.dest = Path(dest)
        _check_dir(self.dest)
        self.dest.parent.mkdir(parents=True, exist_ok=True)
        self.path = Path(tempfile.mkdtemp(prefix=f".{self.dest.name}.partial-", dir=self.dest.parent))

    def commit(self) -> Path:
        """Renames the folder to ``dest``; raises ``DestinationNotEmpty`` (and aborts) if it filled up meanwhile."""
        try:
            os.chmod(self.path, 0o777 & ~_umask())
            _check_dir(self.dest)
            try:
                # rename(2) replaces an empty folder and fails on a non-empty one.
                os.rename(self.path, self.dest)
            except OSError as err:
                raise DestinationNotEmpty(str(self.dest)) from err
        except BaseException:
            self.abort()
            raise
        return self.dest

    def abort(self) -> None:
        """Removes the temporary folder and everything in it."""
        shutil.rmtree(self.path, ignore_errors=True)


class StagedFile:
    """A temporary file beside ``dest`` that ``commit`` renames to ``dest`` and ``abort`` removes."""

    def __init__(self, dest: str | os.PathLike) -> None:
        self.dest = Path(dest)
        _check_file(self.dest)
        self.dest.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=f".{self.dest.name}.partial-", dir=self.dest.parent)
        os.close(fd)
        self.path = Path(name)

    def commit(self) -> Path:
        """Renames the file to ``dest``; raises ``DestinationNotEmpty`` (and aborts) if it filled up meanwhile."""
        try:
            os.chmod(self.path, 0o666 & ~_umask())
            _check_file(self.dest)
            os.replace(self.path, self.dest)
        except BaseException:
            self.abort()
            raise
        return self.dest

    def abort(self) -> None:
        """Removes the temporary file."""
        self.path.unlink(missing_ok=True)



class StagedWriter:
    """An all-or-nothing writer: episodes go into a staged destination that ``finish`` commits and any
    error or ``abort`` removes. Subclasses write (``_write_episode``), complete (``_complete``) and close
    their open files (``_release``)."""

    def __init__(self, stage: StagedDir | StagedFile) -> None:
        self._stage = stage
        self._done = False

    def _write_episode(self, episode: Mapping):
        raise NotImplementedError

    def _complete(self) -> None:
        raise NotImplementedError

    def _release(self) -> None:
        """Closes open files before the staged output is removed."""

    def add_episode(self, episode: Mapping):
        """Checks and writes one episode (layout in the package docstring); any error aborts the export."""
        if self._done:
            raise RuntimeError("the export is finished")
        try:
            return self._write_episode(episode)
        except BaseException:
            self.abort()
            raise

    def finish(self) -> Path:
        """Completes the files and moves them to the destination; returns the destination."""
        if self._done:
            raise RuntimeError("the export is finished")
        try:
            self._complete()
            self._done = True
            return self._stage.commit()
        except BaseException:
            self.abort()
            raise

    def abort(self) -> None:
        """Drops everything written so far; the destination stays as it was."""
        self._done = True
        try:
            self._release()
        except Exception:  # noqa: BLE001 - the staged output is removed whatever the closing says
            pass
        self._stage.abort()

def feed(writer, episodes: Iterable) -> Path:
    """Gives every episode to ``writer`` (``add_episode``) and commits it (``finish``); aborts on any error."""
    try:
        for episode in episodes:
            writer.add_episode(episode)
    except BaseException:
        writer.abort()
        raise
    return writer.finish()
