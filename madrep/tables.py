"""The one plain-text table formatter every command prints with."""
from __future__ import annotations

import math
from typing import Any, Sequence


def fmt_value(v: Any, digits: int = 4) -> str:
    """A cell: floats with ``digits`` significant digits (those of more than ``digits`` integer digits rounded to an
    integer, 400000 rather than 4e+05), sequences comma-joined, None as '-'."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        return f"{v:.0f}" if 10 ** digits <= abs(v) < 1e15 else f"{v:.{digits}g}"
    if isinstance(v, (list, tuple)):
        return ", ".join(map(str, v))
    return str(v)


def format_table(rows: Sequence[Sequence[Any]], header: Sequence[Any] | None = None, *, align: str = "",
                 rule: bool = True, digits: int = 4) -> str:
    """Rows as aligned columns two spaces apart.

    ``align`` has one letter per column, ``l`` or ``r`` (default: the first column left, the others
    right); ``header`` is an optional first row, underlined with dashes when ``rule``.
    """
    cells = [[fmt_value(v, digits) for v in r] for r in rows]
    if header is not None:
        head = [str(h) for h in header]
        cells = [head, ["-" * len(h) for h in head]] + cells if rule else [head] + cells
    if not cells:
        return ""
    n = max(len(r) for r in cells)
    cells = [r + [""] * (n - len(r)) for r in cells]
    align = (align or "l" + "r" * (n - 1)).ljust(n, "r")
    widths = [max(len(r[c]) for r in cells) for c in range(n)]
    return "\n".join("  ".join(v.ljust(w) if a == "l" else v.rjust(w) for v, w, a in zip(r, widths, align)).rstrip() for r in cells)
