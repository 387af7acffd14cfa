"""Suite-wide checks. The shared folder (paper routes, third-party test data) sits beside the
repository on every developer machine and in CI; tests that read it must never skip silently."""

from pathlib import Path

import pytest

SHARED = Path(__file__).resolve().parents[2] / "shared"


def pytest_sessionstart(session):
    if not (SHARED / "testdata" / "SOURCES.md").is_file() or not (SHARED / "routes").is_dir():
        raise pytest.UsageError(f"shared test data not found at {SHARED} (it must sit beside the repository)")
