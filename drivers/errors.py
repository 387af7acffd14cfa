"""The one exception tree of the ``drivers`` package.

::

    DriverError                 anything a driver reports
    ├── DecodeError             bad bytes: checksum, CRC, layout or a field value
    │                           (``field`` names the field when one is to blame)
    ├── TransportError          the port is lost or cannot be opened (drivers.transport)
    │   └── NtripError          the caster refused the request or broke the protocol
    │                           (``kind`` says how: auth, sourcetable, timeout, ...)
    └── ConfigureError          the receiver rejected a configuration command

Lower-level errors are translated into this tree once, at the edge where they occur:
:func:`decoding` turns pynmea2's ParseError/ChecksumError, ValueError, struct.error,
IndexError and UnicodeDecodeError raised while decoding into one :class:`DecodeError`
whose text names what was being decoded. The transports translate pyserial/OSError into
:class:`TransportError` the same way. Callers above drivers/ only ever catch DriverError.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from contextlib import contextmanager


class DriverError(Exception):
    """Base of every error raised by drivers/."""


class DecodeError(DriverError):
    """Bytes that do not form a valid message (checksum, CRC, layout, field)."""

    def __init__(self, message: str, *, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


class TransportError(DriverError):
    """A byte transport is lost or cannot be opened."""


class NtripError(TransportError):
    """The caster refused the request or broke the protocol. ``kind`` says how."""

    def __init__(self, message: str, kind: str = "protocol"):
        super().__init__(message)
        self.kind = kind


class ConfigureError(DriverError):
    """A receiver rejected (or did not confirm, where confirmation is required) a command."""


def _reason(exc: BaseException) -> str:
    # pynmea2 errors carry (message, data) in args; str() would print the whole tuple.
    if exc.args and isinstance(exc.args[0], str):
        return exc.args[0]
    return str(exc) or type(exc).__name__


@contextmanager
def decoding(what: str, *, field: str | None = None) -> Iterator[None]:
    """Translate lower-level decoding errors raised inside the block into one DecodeError.

    >>> with decoding("GGA latitude"):
    ...     float("x")
    Traceback (most recent call last):
    drivers.errors.DecodeError: GGA latitude: could not convert string to float: 'x'
    """
    try:
        yield
    except DriverError:
        raise
    except (ValueError, struct.error, IndexError, UnicodeDecodeError, OverflowError) as exc:
        # pynmea2.ParseError and ChecksumError are ValueError subclasses.
        raise DecodeError(f"{what}: {_reason(exc)}", field=field) from None
