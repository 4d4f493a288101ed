"""Errors raised by `human_models`."""

from __future__ import annotations


class RecordedDataError(ValueError):
    """A recorded-data file is malformed.

    The message names the file, the line or field, and what was expected.
    """

    def __init__(self, path: object, where: str, problem: str) -> None:
        self.path = str(path)
        self.where = where
        self.problem = problem
        super().__init__(f"{self.path}: {where}: {problem}")
