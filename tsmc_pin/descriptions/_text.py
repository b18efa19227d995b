"""Small text helpers of the description readers' messages."""

from __future__ import annotations

from collections.abc import Iterable


def one_line(text: str) -> str:
    """``text`` with its line breaks and runs of white space folded into single spaces."""
    return " ".join(text.split())


def clip(text: str, limit: int = 40) -> str:
    """``text``, cut to ``limit`` characters with ``...`` when longer."""
    return text if len(text) <= limit else text[: limit - 3] + "..."


def fmt(values: Iterable[float]) -> str:
    """Numbers as ``(1, 2.5, 3)``, six significant digits."""
    return "(" + ", ".join(f"{float(v):.6g}" for v in values) + ")"
