"""Length units: every command reads its input in one of these and works in millimetres."""

from __future__ import annotations

from printprep.errors import InputError

__all__ = ["MM_PER_UNIT", "to_mm_factor"]

MM_PER_UNIT: dict[str, float] = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "in": 25.4}


def to_mm_factor(units: str) -> float:
    """The factor that turns a length in ``units`` into millimetres."""
    try:
        return MM_PER_UNIT[units]
    except KeyError:
        raise InputError(f"unknown unit {units!r}; expected one of {', '.join(MM_PER_UNIT)}") from None
