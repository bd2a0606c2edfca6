"""The project's exception types: every user-facing failure names what is wrong and where."""

from __future__ import annotations

from pathlib import Path


class FpcaError(Exception):
    """Base class of every error this package raises on purpose."""


class InputError(FpcaError, ValueError):
    """Bad input data: a malformed file, an invalid array, an impossible parameter.

    The message always says what is wrong; ``source``, ``line`` and ``field`` say where when known.
    """

    def __init__(
        self,
        message: str,
        *,
        source: str | Path | None = None,
        line: int | None = None,
        field: str | None = None,
    ) -> None:
        self.reason = message
        self.source = str(source) if source is not None else None
        self.line = line
        self.field = field
        super().__init__(self._format())

    def _format(self) -> str:
        where = []
        if self.source is not None:
            where.append(self.source)
        if self.line is not None:
            where.append(f"line {self.line}")
        if self.field is not None:
            where.append(f"field {self.field!r}")
        return f"{': '.join([', '.join(where), self.reason]) if where else self.reason}"


class DataNotFoundError(InputError, FileNotFoundError):
    """A recording, dataset file or data folder is missing; the message says where we looked.

    The one error for every missing input file: an :class:`InputError` (``source``, ``line``, ``field``
    formatted the same way) and a :class:`FileNotFoundError`, so ``except OSError`` catches it too.
    """


class NotFittedError(FpcaError, ValueError, AttributeError):
    """An estimator was used before ``fit`` (the same bases as scikit-learn's, which ``check_is_fitted`` raises)."""
