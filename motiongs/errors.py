"""Errors a user can cause and fix. The CLI prints them as one clear line and exits non-zero."""

from __future__ import annotations

from pathlib import Path


class MotionGSError(Exception):
    """Base of every error that is the user's to fix (bad files, bad config, bad arguments)."""


class DataError(MotionGSError):
    """A data file is missing or malformed. The message names the file and what is wrong."""

    def __init__(self, path: str | Path | None, problem: str):
        self.path = None if path is None else Path(path)
        self.problem = problem
        super().__init__(problem if path is None else f"{path}: {problem}")


class ConfigError(MotionGSError):
    """A configuration file or override is malformed (unknown key, wrong type, bad value)."""
