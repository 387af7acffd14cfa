"""The software version, reported by /api/health and stored in every run's provenance."""

from importlib.metadata import PackageNotFoundError, version

try:
    VERSION = version("rownav")
except PackageNotFoundError:  # running from a source tree without an install
    VERSION = "0.0.0+src"
