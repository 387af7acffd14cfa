"""KML routes: LineString coordinates and Point placemarks, in document order.

Parsed with the standard library's expat (the parser behind ``xml.etree``) driven directly, so
every ``<coordinates>`` tuple keeps its line number for the error message. Protection as in
defusedxml: any DOCTYPE is refused before it is processed, which excludes internal entity
expansion ("billion laughs") and external entities/DTDs; parameter-entity parsing is off.

Each Placemark contributes its Point, its LineString, or the Points/LineStrings of a
MultiGeometry, in order; a Polygon (an area, not a path) or a Track is an error naming the
placemark (``Placemark[i]``, 0-based, and its line). Coordinates are ``lon,lat[,alt]`` tuples
separated by whitespace. The Document's ``<name>`` becomes the mission name.
"""

from __future__ import annotations

import re
from xml.parsers import expat

from app.importers.common import ImportLimits, ParsedMission, RawPoint, check_size, decode_text, validate_points
from app.importers.errors import MissionFormatError

_ROUTE = ("Point", "LineString")
_NOT_ROUTE = ("Polygon", "LinearRing", "Track", "MultiTrack", "Model")
_TUPLE = re.compile(r"\S+")


class _Refused(Exception):
    pass


def looks_like_kml(text: str) -> bool:
    head = text.lstrip()[:512].lower()
    return head.startswith("<?xml") and "<kml" in head or head.startswith("<kml")


class _Handler:
    def __init__(self, parser: expat.XMLParserType):
        self.p = parser
        self.stack: list[str] = []
        self.placemark = -1
        self.in_placemark = False
        self.raw: list[RawPoint] = []
        self.name: str | None = None
        self._text: list[str] | None = None
        self._text_line = 0
        self._geometry: str | None = None

    def start(self, tag: str, _attrs: dict) -> None:
        local = tag.rsplit(" ", 1)[-1]
        self.stack.append(local)
        if local == "Placemark":
            self.placemark += 1
            self.in_placemark = True
        elif self.in_placemark and local in _NOT_ROUTE:
            raise MissionFormatError(
                f"a {local} is not a route; use LineString or Point placemarks",
                line=self.p.CurrentLineNumber, field=f"Placemark[{self.placemark}]")
        elif self.in_placemark and local in _ROUTE:
            self._geometry = local
        elif local == "coordinates" and self._geometry is not None:
            self._text, self._text_line = [], self.p.CurrentLineNumber
        elif local == "name" and self.name is None and self.stack[-2:-1] in (["Document"], ["Folder"]):
            self._text, self._text_line = [], self.p.CurrentLineNumber

    def data(self, text: str) -> None:
        if self._text is not None:
            self._text.append(text)

    def end(self, tag: str) -> None:
        local = self.stack.pop()
        if local == "Placemark":
            self.in_placemark = False
        elif local in _ROUTE:
            self._geometry = None
        elif local == "coordinates" and self._text is not None:
            self._coordinates("".join(self._text), self._text_line)
            self._text = None
        elif local == "name" and self._text is not None:
            self.name = "".join(self._text).strip() or None
            self._text = None

    def _coordinates(self, text: str, line0: int) -> None:
        field = f"Placemark[{self.placemark}].{self._geometry}.coordinates"
        tuples = list(_TUPLE.finditer(text))
        if self._geometry == "Point" and len(tuples) != 1:
            raise MissionFormatError(f"a Point has one coordinate tuple, found {len(tuples)}", line=line0, field=field)
        for m in tuples:
            line = line0 + text.count("\n", 0, m.start())
            parts = m.group().split(",")
            if len(parts) not in (2, 3):
                raise MissionFormatError(f"expected lon,lat[,alt], got {m.group()[:60]!r}", line=line, field=field)
            self.raw.append(RawPoint(lon=parts[0], lat=parts[1], line=line,
                                     lat_field=f"{field} latitude", lon_field=f"{field} longitude"))


def _refuse_doctype(*_args) -> None:  # noqa: ANN002
    raise _Refused("a DOCTYPE (DTD or entity declarations) is refused in KML uploads")


def parse_kml(data: bytes, limits: ImportLimits) -> ParsedMission:
    check_size(data, limits)
    text = decode_text(data)
    parser = expat.ParserCreate(encoding="utf-8", namespace_separator=" ")
    parser.SetParamEntityParsing(expat.XML_PARAM_ENTITY_PARSING_NEVER)
    handler = _Handler(parser)
    parser.StartDoctypeDeclHandler = _refuse_doctype
    parser.EntityDeclHandler = _refuse_doctype
    parser.ExternalEntityRefHandler = _refuse_doctype
    parser.StartElementHandler = handler.start
    parser.EndElementHandler = handler.end
    parser.CharacterDataHandler = handler.data
    try:
        # the text is already decoded; encoding="utf-8" above overrides any declared encoding
        parser.Parse(text.encode("utf-8"), True)
    except _Refused as exc:
        raise MissionFormatError(str(exc), line=parser.CurrentLineNumber) from None
    except expat.ExpatError as exc:
        raise MissionFormatError(f"not well-formed XML: {expat.errors.messages[exc.code]}", line=exc.lineno) from None
    if not handler.raw:
        raise MissionFormatError("no waypoints: the KML has no Point or LineString placemarks")
    return ParsedMission("kml", validate_points(handler.raw, limits), name=handler.name)
