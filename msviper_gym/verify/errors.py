"""The errors of the verifier: a bad spec, a failed repair."""

from __future__ import annotations

from msviper_gym.errors import MsviperError

__all__ = ["RepairError", "SpecError", "VerifyError"]


class VerifyError(MsviperError, ValueError):
    """Base class of the verifier's errors (bad input to a verification)."""


class SpecError(VerifyError):
    """A property file that cannot be used: bad TOML, an unknown key, feature, group or action,
    a selector outside the layout, an empty region, or a spec written for another layout.

    The message is one line: ``FILE:LINE: property 'NAME', key 'KEY': what is wrong; what was
    expected.`` with a did-you-mean where a close name exists. :attr:`line`, :attr:`property`
    and :attr:`key` hold the parts (``None`` where they do not apply).
    """

    def __init__(
        self,
        message: str,
        *,
        source: str | None = None,
        line: int | None = None,
        property: str | None = None,
        key: str | None = None,
    ) -> None:
        self.source, self.line, self.property, self.key = source, line, property, key
        where = []
        if source is not None:
            where.append(f"{source}:{line}" if line is not None else source)
        elif line is not None:
            where.append(f"line {line}")
        parts = []
        if property is not None:
            parts.append(f"property {property!r}")
        if key is not None:
            parts.append(f"key {key!r}")
        prefix = ": ".join(x for x in (" ".join(where), ", ".join(parts)) if x)
        super().__init__(f"{prefix}: {message}" if prefix else message)
        self.detail = message


class RepairError(VerifyError):
    """A repair that cannot make every property hold (conflicting properties, no allowed
    action, or a property the verifier could not decide)."""
