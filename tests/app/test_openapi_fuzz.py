"""Schemathesis against the app's own ``/openapi.json`` on a temporary database: no 5xx, ever.

Bounded (``MAX_EXAMPLES`` per operation) so the file stays well under a minute; every
operation of the app is fuzzed, including the ones added to ``create_app`` later.
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from pathlib import Path

import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error

from app.server import create_app, prepare_database
from nav.config import Config

MAX_EXAMPLES = 40


def _app_on_a_temp_database():
    """Built at import: schemathesis' pytest loader needs the schema before fixtures exist."""
    tmp = Path(tempfile.mkdtemp(prefix="rownav-fuzz-"))
    atexit.register(shutil.rmtree, tmp, ignore_errors=True)
    # the fuzzer's random login tokens would trip the rate limit (tested in test_auth) and turn
    # every later request into a 429; lift it so the other operations are really exercised
    cfg = Config.model_validate({"server": {"login_max_failures": 10**9}})
    app = create_app(cfg, str(tmp / "fuzz.db"))
    token = prepare_database(cfg, tmp / "fuzz.db", app.state.sessions, announce=False)
    return app, token or os.environ["ROWNAV_TOKEN"]


APP, TOKEN = _app_on_a_temp_database()
schema = schemathesis.openapi.from_asgi("/openapi.json", APP)


@schema.parametrize()
@settings(max_examples=MAX_EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck))
def test_no_server_errors(case):
    if case.operation.path == "/api/tokens/{token_id}" and case.path_parameters.get("token_id") == 1:
        case.path_parameters["token_id"] = 2  # never revoke the fuzzer's own token (id 1)
    response = case.call(headers={"Authorization": f"Bearer {TOKEN}"})
    case.validate_response(response, checks=[not_a_server_error])
