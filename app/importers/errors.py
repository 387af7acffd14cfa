"""The importers' one error type.

::

    ValueError
     └── MissionFormatError      .problems: list[Problem] (line, field, message), .kind
          kind = "invalid"       a value or the structure is wrong (HTTP 422)
                 "too_large"     over server.max_upload_bytes (HTTP 413)
                 "unsupported"   not a format rownav reads (HTTP 415)

``line`` is the 1-based line in the uploaded file when the format has lines (CSV, WPL, KML,
JSON syntax errors); ``field`` names the column or the JSON path (``mission.items[3]``,
``features[2].geometry``) or KML element (``Placemark[0]``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

ErrorKind = Literal["invalid", "too_large", "unsupported"]


@dataclass(frozen=True, slots=True)
class Problem:
    message: str
    line: int | None = None
    field: str | None = None

    def __str__(self) -> str:
        where = []
        if self.line is not None:
            where.append(f"line {self.line}")
        if self.field:
            where.append(self.field)
        return f"{', '.join(where)}: {self.message}" if where else self.message

    def as_dict(self) -> dict:
        return {"line": self.line, "field": self.field, "message": self.message}


class MissionFormatError(ValueError):
    """A mission file or waypoint list that rownav refuses; ``str()`` names line/field."""

    def __init__(self, message: str, *, line: int | None = None, field: str | None = None,
                 kind: ErrorKind = "invalid", problems: list[Problem] | None = None):
        self.problems: list[Problem] = list(problems) if problems else [Problem(message, line, field)]
        first = self.problems[0]
        self.message, self.line, self.field, self.kind = first.message, first.line, first.field, kind
        more = len(self.problems) - 1
        super().__init__(str(first) + (f" (and {more} more problem{'s' if more > 1 else ''})" if more else ""))

    @classmethod
    def from_problems(cls, problems: list[Problem]) -> "MissionFormatError":
        return cls(problems[0].message, problems=problems)
