"""``rownav serve``: minimal server (grown by the appliance issue)."""

from __future__ import annotations

from fastapi import FastAPI

from app.version import VERSION


def create_app() -> FastAPI:
    app = FastAPI(title="rownav", version=VERSION)

    @app.get("/api/health")
    def health() -> dict:
        return {"status": "ok", "version": VERSION}

    return app


def run(args) -> int:
    import uvicorn

    uvicorn.run(create_app(), host=args.host or "127.0.0.1", port=args.port or 8000, log_level="info")
    return 0
