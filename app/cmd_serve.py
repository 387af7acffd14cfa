"""``rownav serve [--config FILE] [--sim] [--sim-rate K] [--host H] [--port P] [--viewer-port V] [--db PATH]``.

Loads the configuration (command-line values override ``server.*``), migrates the database,
makes sure an operator token exists (printing a generated one once), and runs the app factory
under uvicorn. The control-loop runtime is attached by :func:`build_runtime` (None until the
runtime exists); ``--sim``/``--sim-rate``/``--viewer-port`` are kept on ``app.state`` for it.
"""

from __future__ import annotations

import os
import sys
from typing import Any

from app.config import ConfigError, load_config
from nav.config import Config


def effective_config(args: Any) -> Config:
    """The file's configuration with the command line's host/port/viewer-port/db applied."""
    cfg = load_config(getattr(args, "config", None))
    overrides = {k: v for k, v in (("host", getattr(args, "host", None)), ("port", getattr(args, "port", None)),
                                   ("viewer_port", getattr(args, "viewer_port", None)),
                                   ("db_path", getattr(args, "db", None))) if v is not None}
    if not overrides:
        return cfg
    data = cfg.model_dump()
    data["server"].update(overrides)
    try:
        return Config.model_validate(data)
    except ValueError as exc:
        raise ConfigError(f"command line: {exc}") from None


def build_runtime(cfg: Config, args: Any) -> Any:
    """The control-loop runtime for ``app.state.runtime``: hardware ports, or ``--sim`` at ``--sim-rate``.

    Nothing starts here; the app's lifespan calls ``runtime.start()`` after the migrations.
    """
    from app.runtime import Runtime

    rate = float(getattr(args, "sim_rate", 1.0) or 1.0)
    if not (rate > 0 and rate <= 1000):
        raise ConfigError(f"--sim-rate must be a number in (0, 1000], got {rate}")
    return Runtime(cfg, cfg.server.db_path, sim=bool(getattr(args, "sim", False)), sim_rate=rate,
                   viewer_port=cfg.server.viewer_port, tune_gc=True)


def tune_interpreter(cfg: Config) -> None:
    """The GIL switch interval for a process whose 10 Hz control thread shares it with uvicorn.

    A thread that wakes up (the control loop at its deadline) while another thread runs Python
    code waits a whole switch interval before the interpreter makes the busy thread let go of
    the GIL: CPython's default 5 ms is then the entire 5 ms budget of issue 4 (one CPU-bound
    thread next to a 10 Hz sleeper: wake-ups 5.3 ms late at 5 ms, 1.3 ms at 1 ms). Under
    ``rownav bench loop`` the share of control periods more than 5 ms off fell from ~15 % to ~10 %
    (``server.gil_switch_interval_s``, 1 ms by default). The cost is more frequent hand-offs
    between the HTTP threads, not measurable in the status request rate.
    """
    sys.setswitchinterval(cfg.server.gil_switch_interval_s)


def run(args: Any) -> int:
    import uvicorn

    from app.auth import ENV_VAR, AuthSetupError
    from app.db import DatabaseError, make_engine, session_factory
    from app.server import create_app, prepare_database

    try:
        cfg = effective_config(args)
    except ConfigError as exc:
        print(f"rownav serve: {exc}", file=sys.stderr)
        return 2
    db_path = cfg.server.db_path
    engine = make_engine(db_path, cfg.server.db_busy_timeout_s)
    try:
        token = prepare_database(cfg, db_path, session_factory(engine))
    except (DatabaseError, AuthSetupError) as exc:
        print(f"rownav serve: {exc}", file=sys.stderr)
        return 2
    finally:
        engine.dispose()
    if os.environ.get(ENV_VAR, "").strip():
        print(f"rownav: operator token: the value of {ENV_VAR}", flush=True)
    elif token is None:
        print("rownav: operator token was shown at first start (stored hashed); lost it? start with "
              f"{ENV_VAR}=<a long secret> to set one", flush=True)
    try:
        runtime = build_runtime(cfg, args)
    except ConfigError as exc:
        print(f"rownav serve: {exc}", file=sys.stderr)
        return 2
    tune_interpreter(cfg)
    app = create_app(cfg, db_path, runtime=runtime)
    app.state.sim = bool(getattr(args, "sim", False))
    app.state.sim_rate = float(getattr(args, "sim_rate", 1.0) or 1.0)
    app.state.viewer_port = cfg.server.viewer_port
    print(f"rownav: http://{cfg.server.host}:{cfg.server.port}  (database {db_path})", flush=True)
    uvicorn.run(app, host=cfg.server.host, port=cfg.server.port, log_level="info")
    return 0
