"""Mission import over the real third-party files in testdata (SOURCES.md) and the bad cases.

Expected counts and coordinates are read off the files by hand (see the comments): e.g.
rover1.txt has 20 items = home + 16 NAV_WAYPOINT + 3 DO_CHANGE_SPEED.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from app.importers import (ImportLimits, MissionFormatError, Waypoint, detect_format, parse_mission, segment_infos,
                           to_csv, to_geojson)
from nav.config import Config

SHARED = Path(__file__).resolve().parents[3] / "shared"
TD = SHARED / "testdata"
CFG = Config()
LIMITS = ImportLimits.from_config(CFG)


def load(rel: str):
    path = TD / rel
    return parse_mission(path.read_bytes(), path.name, LIMITS)


def fail(data: bytes | str, filename: str = "m.csv", limits: ImportLimits = LIMITS) -> MissionFormatError:
    raw = data.encode() if isinstance(data, str) else data
    with pytest.raises(MissionFormatError) as info:
        parse_mission(raw, filename, limits)
    return info.value


def latlon(mission) -> list[tuple[float, float]]:
    return [(w.lat_deg, w.lon_deg) for w in mission.waypoints]


# ---------------------------------------------------------------- real files that are missions

# file, format, count, first (lat, lon), last (lat, lon)
REAL = [
    ("ardupilot/rover1.txt", "wpl", 16, (40.071289, -105.230057), (40.071369, -105.229828)),
    ("ardupilot/rover1_waypoints_latlon.csv", "csv", 16, (40.071289, -105.230057), (40.071369, -105.229828)),
    # CRLF file: home, one waypoint (item 1), RTL
    ("ardupilot/rover-path-planning-mission.txt", "wpl", 1, (40.073799, -105.229156), (40.073799, -105.229156)),
    # items 0, 1, 4, 5, 6 are NAV_WAYPOINT (2 = DO_CHANGE_SPEED, 3 = LOITER_TIME, 7 = RTL)
    ("qgroundcontrol/ArduPilotSITL-ArduRover.plan", "qgc_plan", 5, (-35.3497863, 149.1817532),
     (-35.363261, 149.1321836)),
    # item 0 is a TAKEOFF (22), then the 4 corners
    ("qgroundcontrol/simple_square.plan", "qgc_plan", 4, (47.398742, 8.546594), (47.396742, 8.546594)),
    # two LineString placemarks of two points each, concatenated in document order
    ("togeojson/linestring.kml", "kml", 4, (37.824664, -122.364383), (37.824423, -122.363917)),
    ("togeojson/linestring.expected.geojson", "geojson", 4, (37.824664, -122.364383), (37.824423, -122.363917)),
    ("togeojson/point.kml", "kml", 1, (37.42228990140251, -122.0822035425683), (37.42228990140251, -122.0822035425683)),
    ("togeojson/twopoints.kml", "kml", 2, (37.42228990140251, -122.0822035425683),
     (37.42228990140251, -120.0822035425683)),
    ("togeojson/twopoints.expected.geojson", "geojson", 2, (37.42228990140251, -122.0822035425683),
     (37.42228990140251, -120.0822035425683)),
]


@pytest.mark.parametrize("rel,fmt,count,first,last", REAL, ids=[r[0] for r in REAL])
def test_real_mission_files(rel, fmt, count, first, last):
    m = load(rel)
    assert m.format == fmt
    assert len(m.waypoints) == count
    assert latlon(m)[0] == first
    assert latlon(m)[-1] == last


def test_rover1_wpl_equals_the_collectors_csv_and_notes_what_was_dropped():
    wpl, csv = load("ardupilot/rover1.txt"), load("ardupilot/rover1_waypoints_latlon.csv")
    assert latlon(wpl) == latlon(csv)
    assert wpl.notes[0] == "line 2: item 0 is the home position, skipped"
    assert sum("DO_CHANGE_SPEED ignored" in n for n in wpl.notes) == 3
    assert wpl.waypoints[0].line == 4  # item 2: line 1 header, 2 home, 3 DO_CHANGE_SPEED


def test_kml_and_togeojson_conversion_agree():
    for stem in ("linestring", "point", "twopoints"):
        assert latlon(load(f"togeojson/{stem}.kml")) == latlon(load(f"togeojson/{stem}.expected.geojson"))
    assert load("togeojson/linestring.kml").name == "LineString.kml"


def test_vineyard_route_segments_and_classes():
    m = parse_mission((SHARED / "routes/vineyard-199m.csv").read_bytes(), "vineyard-199m.csv", LIMITS)
    infos = segment_infos(latlon(m), CFG.control.hybrid)
    assert len(m.waypoints) == 17 and len(infos) == 16
    # eq. (hybrid): L <= 3 m NMPC, 3 < L < 15 m PP, L >= 15 m PID; lengths by the route's design
    assert [i.segment_class for i in infos] == ["pid", "nmpc", "pp", "nmpc", "pid", "nmpc", "nmpc", "nmpc",
                                                "pid", "nmpc", "pp", "nmpc", "pid", "nmpc", "nmpc", "pp"]
    assert infos[0].length_m == pytest.approx(40.0, abs=0.01)
    assert sum(i.length_m for i in infos) == pytest.approx(199.6, abs=0.05)


def test_hazer_csv_with_23_columns_and_lat_lon_header():
    # header "NAM, NUM, FIX, ..., LAT, LON, ...": ", " separators, the first field quoted
    lines = (TD / "hazer/vehicle.csv").read_bytes().splitlines(keepends=True)
    m = parse_mission(b"".join(lines[:400]), "vehicle.csv", LIMITS)
    assert len(m.waypoints) == 399
    assert latlon(m)[0] == (39.7943158, -105.1533988)
    # the full track parks: line 437 repeats line 436 (39.7761730,-105.1745851)
    err = fail((TD / "hazer/vehicle.csv").read_bytes(), "vehicle.csv")
    assert (err.line, err.field) == (437, "lat")
    assert "same position as the previous waypoint (line 436)" in err.message


# ---------------------------------------------------------------- real files that are not missions


def test_sprayer_mission_repeats_a_waypoint():
    # items 3 (line 5) and 5 (line 7) are both at 40.071319,-105.230331 once DO_SPRAYER is dropped
    err = load_err("ardupilot/sprayer-mission.txt")
    assert err.line == 7 and "previous waypoint (line 5)" in err.message


def load_err(rel: str) -> MissionFormatError:
    return fail((TD / rel).read_bytes(), Path(rel).name)


def test_fence_and_geofence_files_have_no_waypoints():
    assert "no NAV_WAYPOINT items" in load_err("ardupilot/rover-path-planning-fence.txt").message
    err = load_err("qgroundcontrol/ce_geofence_home_base.plan")
    assert err.field == "mission.items" and "no NAV_WAYPOINT" in err.message


@pytest.mark.parametrize("rel", ["qgroundcontrol/PolygonGood.kml", "togeojson/polygon.kml"])
def test_kml_polygon_is_refused_naming_placemark_and_line(rel):
    text = (TD / rel).read_text()
    polygon_line = next(i for i, ln in enumerate(text.splitlines(), 1) if "<Polygon>" in ln)
    err = load_err(rel)
    assert (err.line, err.field) == (polygon_line, "Placemark[0]")
    assert "Polygon is not a route" in err.message


@pytest.mark.parametrize("rel", ["qgroundcontrol/PolygonBadXml.kml", "qgroundcontrol/PolygonBadCoordinatesNode.kml"])
def test_kml_with_junk_first_line(rel):
    err = load_err(rel)
    assert err.line == 1 and "not well-formed XML" in err.message


def test_geojson_polygon_names_the_feature():
    err = load_err("togeojson/polygon.expected.geojson")
    assert err.field == "features[0].geometry" and "Polygon is not a route" in err.message


def test_table_csv_is_not_a_waypoint_file():
    err = fail((SHARED / "routes/paper-table3.csv").read_bytes())
    assert err.line == 1 and "latitude,longitude" in err.message


# ---------------------------------------------------------------- CSV rules (CONTRACT.md Sec. 2)

HEAD = "latitude,longitude\n"


@pytest.mark.parametrize("body,line,field,needle", [
    (HEAD + "42.1,-77\nabc,-77\n", 3, "latitude", "not a number: 'abc'"),
    (HEAD + "42.1,-77\n42.2,1e\n", 3, "longitude", "not a number"),
    (HEAD + "nan,-77\n", 2, "latitude", "not a finite number"),
    (HEAD + "42.1,-inf\n", 2, "longitude", "not a finite number"),
    (HEAD + "42.1,-77\n90.5,-77\n", 3, "latitude", "outside [-90, 90]"),
    (HEAD + "42.1,-180.25\n", 2, "longitude", "outside [-180, 180]"),
    (HEAD + "42.1,-77\n42.2,-77\n42.2,-77\n", 4, "latitude", "zero-length segment"),
    (HEAD + "42.1,-77\n42.2,-77,5\n", 3, None, "3 fields, the header (line 1) has 2"),
    (HEAD + "42.1,-77\n42.2\n", 3, None, "1 fields"),
    (HEAD + "42.1,,\n", 2, None, "3 fields"),
    (HEAD + "42.1,\n", 2, "longitude", "empty"),
    ("42.1,-77\n42.2,-77\n", 1, None, "expected a header"),
    ("lat,lon\n", 1, None, "no waypoints after the header"),
    (HEAD + "42.1,-77\n\n\n1_0,-77\n", 5, "latitude", "not a number"),  # blank lines keep physical numbers
])
def test_bad_csv_names_line_and_field(body, line, field, needle):
    err = fail(body)
    assert err.line == line
    assert err.field == field
    assert needle in err.message
    assert f"line {line}" in str(err)


def test_empty_and_undecodable_and_too_large():
    assert fail(b"").line == 1
    assert "empty" in fail(b"  \n\n").message
    err = fail(b"latitude,longitude\n42.1,-77\n4\xff.2,-77\n")
    assert err.line == 3 and "not UTF-8" in err.message
    big = (HEAD + "42.1,-77\n" * 10).encode()
    small = ImportLimits(max_bytes=len(big) - 1, max_speed_mps=2.0, min_segment_m=0.001, controllers=("pp",))
    err = fail(big, limits=small)
    assert err.kind == "too_large" and f"over the limit of {len(big) - 1} bytes" in err.message


def test_all_problems_are_reported_in_file_order():
    err = fail(HEAD + "x,-77\n42.1,200\n42.1,-77\n42.1,-77,1\n")
    assert [(p.line, p.field) for p in err.problems] == [(2, "latitude"), (3, "longitude"), (5, None)]


def test_header_variants_delimiters_bom_crlf():
    for text in (" LAT , Lon \n42.1 , -77\n42.2,-77\n", "Latitude;Longitude\r\n42.1;-77\r\n42.2;-77\r\n",
                 "\ufefflatitude,longitude\n42.1,-77\n42.2,-77\n", "lat\tlng\n42.1\t-77\n42.2\t-77\n",
                 "id,lat,lon,note\n1,42.1,-77,a\n2,42.2,-77,b\n"):
        assert latlon(parse_mission(text.encode(), "m.csv", LIMITS)) == [(42.1, -77.0), (42.2, -77.0)], text


def test_speed_and_controller_columns():
    m = parse_mission((HEAD.strip() + ",speed,controller\n42.1,-77,1.5,PP\n42.2,-77,,\n").encode(), "m.csv", LIMITS)
    assert m.waypoints[0] == Waypoint(42.1, -77.0, 1.5, "pp", 2)
    assert m.waypoints[1] == Waypoint(42.2, -77.0, None, None, 3)
    # 0 < speed <= safety.bridge.v_clamp_mps (2.0 m/s)
    err = fail(HEAD.strip() + ",speed\n42.1,-77,0\n42.2,-77,2.5\n42.3,-77,2.0\n")
    assert [(p.line, p.field) for p in err.problems] == [(2, "speed"), (3, "speed")]
    err = fail(HEAD.strip() + ",controller\n42.1,-77,mpc\n")
    assert (err.line, err.field) == (2, "controller") and "known: pp, pid, nmpc, hybrid" in err.message


# ---------------------------------------------------------------- other formats' bad cases

WPL = "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t40.0\t-105.0\t0\t1\n"


def test_wpl_bad_cases():
    assert fail(WPL + "1\t0\t3\t16\t0\t0\t0\t0\t40.1\t-105.0\t0\n", "m.waypoints").line == 3  # 11 fields
    assert "version" in fail("QGC WPL 120\n", "m.waypoints").message
    err = fail(WPL + "1\t0\t1\t16\t0\t0\t0\t0\t4.0\t5.0\t0\t1\n", "m.waypoints")
    assert (err.line, err.field) == (3, "frame")
    err = fail(WPL + "1\t0\t3\t16\t0\t0\t0\t0\t95.0\t-105.0\t0\t1\n", "m.txt")
    assert (err.line, err.field) == (3, "latitude")
    err = fail(WPL + "1\t0\t3\tnan\t0\t0\t0\t0\t40.0\t-105.0\t0\t1\n", "m.txt")
    assert (err.line, err.field) == (3, "command")


def test_plan_bad_cases():
    err = fail('{"fileType": "Plan", "mission": {"items": [{"type": "ComplexItem", "complexItemType": "survey"}]}}',
               "m.plan")
    assert err.field == "mission.items[0]" and "'survey'" in err.message
    err = fail('{"fileType": "Plan",\n "mission": {"items": [}\n', "m.plan")
    assert err.line == 2 and "not valid JSON" in err.message
    err = fail('{"fileType": "Plan", "mission": {"items": [{"type": "SimpleItem", "command": 16, "frame": 3,'
               ' "params": [0, 0, 0, null, "x", 8.5, 0]}]}}', "m.plan")
    assert err.field == "mission.items[0].params[4]"


def test_geojson_bad_cases():
    err = fail('{"type": "LineString", "coordinates": [[8.5, 47.3], [8.6, 147.3]]}', "m.geojson")
    assert err.field == "coordinates[1][1]" and "outside [-90, 90]" in err.message
    err = fail('{"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {}, '
               '"geometry": {"type": "Point", "coordinates": [1, 2]}}, {"type": "Feature", "properties": {}, '
               '"geometry": {"type": "MultiLineString", "coordinates": []}}]}', "m.json")
    assert err.field == "features[1].geometry"
    err = fail('{"type": "Feature", "properties": {"speeds": [1.0]}, '
               '"geometry": {"type": "LineString", "coordinates": [[8.5, 47.3], [8.6, 47.3]]}}', "m.geojson")
    assert err.field == "feature.properties.speeds"


def test_kml_refuses_doctype_entities():
    bomb = ('<?xml version="1.0"?>\n<!DOCTYPE kml [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;">]>\n'
            '<kml><Placemark><name>&b;</name><Point><coordinates>1,2</coordinates></Point></Placemark></kml>')
    err = fail(bomb, "m.kml")
    assert err.line == 2 and "DOCTYPE" in err.message
    external = '<?xml version="1.0"?>\n<!DOCTYPE kml SYSTEM "file:///etc/passwd">\n<kml/>'
    assert "DOCTYPE" in fail(external, "m.kml").message


def test_kml_coordinate_line_numbers():
    kml = ('<kml xmlns="http://www.opengis.net/kml/2.2"><Document><Placemark><LineString><coordinates>\n'
           '  -77.0,42.0,0\n  -77.0,42.1,0\n  -77.0,942.2,0\n</coordinates></LineString></Placemark></Document></kml>')
    err = fail(kml, "m.kml")
    assert err.line == 4 and err.field == "Placemark[0].LineString.coordinates latitude"


# ---------------------------------------------------------------- detection and export


def test_detect_by_content_then_extension():
    assert detect_format(WPL.encode(), "mission.txt") == "wpl"
    assert detect_format(b"lat,lon\n1,2\n", "mission.txt") == "csv"
    assert detect_format(b'{"fileType": "Plan"}', "x.json") == "qgc_plan"
    assert detect_format(b'{"type": "Point", "coordinates": [1, 2]}', "x.json") == "geojson"
    assert detect_format(b"<?xml version='1.0'?><kml/>", None) == "kml"
    assert detect_format(b"junk\n<kml/>", "a.kml") == "kml"
    assert fail(b"PK\x03\x04....", "a.kmz").kind == "unsupported"


def test_export_round_trips_exactly():
    wps = (Waypoint(42.877020000123, -77.031150000987, 1.25, "pp"), Waypoint(42.8773800671, -77.03115),
           Waypoint(-0.1 + 0.2, 179.99999999999997, None, "nmpc"))
    back = parse_mission(to_csv(wps).encode(), "x.csv", LIMITS).waypoints
    assert [(w.lat_deg, w.lon_deg, w.speed_mps, w.controller) for w in back] == \
        [(w.lat_deg, w.lon_deg, w.speed_mps, w.controller) for w in wps]
    import json

    doc = to_geojson("row 7", wps)
    gj = parse_mission(json.dumps(doc).encode(), "x.geojson", LIMITS)
    assert gj.name == "row 7"
    assert [(w.lat_deg, w.lon_deg, w.speed_mps, w.controller) for w in gj.waypoints] == \
        [(w.lat_deg, w.lon_deg, w.speed_mps, w.controller) for w in wps]
    assert to_csv(wps[1:2]) == "latitude,longitude\n42.8773800671,-77.03115\n"
