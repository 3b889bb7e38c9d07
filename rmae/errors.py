"""Named errors raised by the RMAE core: bad input is refused, never silently acted on."""

from __future__ import annotations


class RmaeError(Exception):
    """Base of every error the RMAE core raises on purpose."""


class RmaeInputError(RmaeError, ValueError):
    """An argument has the wrong shape, a non-finite value or an invalid setting."""


class RmaeModelError(RmaeError):
    """A serialized model cannot be used."""


class RmaeRobotMismatchError(RmaeModelError):
    """The model was made for another robot (name, D or M differ)."""


class RmaeChecksumError(RmaeModelError):
    """The serialized model is corrupted: its sha256 does not match its content."""


class RmaeFormatError(RmaeModelError):
    """The bytes are not an RMAE model blob of a known format version."""
