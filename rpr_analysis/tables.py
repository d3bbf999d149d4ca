"""Tables 2-9 as text and markdown, ours beside the thesis' printed values."""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any

import yaml

from rpr_analysis.metrics import (
    EFFORT_COLUMNS,
    EFFORT_UNITS,
    ERROR_COLUMNS,
    ERROR_TABLES,
    ERROR_UNITS,
    TABLES,
)

__all__ = [
    "THESIS_TABLES_FILE",
    "format_summary",
    "format_tables",
    "markdown_tables",
    "table_columns",
    "table_rows",
    "thesis_tables",
]

THESIS_TABLES_FILE = Path(__file__).resolve().parent / "data" / "thesis_tables.yaml"


@lru_cache(maxsize=1)
def thesis_tables() -> dict[int, dict[str, list[float]]]:
    """The printed Tables 2-9: table number -> scenario id -> three values."""
    data = yaml.safe_load(THESIS_TABLES_FILE.read_text())["tables"]
    return {int(n): {str(k): list(v) for k, v in rows.items()} for n, rows in data.items()}


def table_columns(number: int) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(column names, units) of a table."""
    return (
        (ERROR_COLUMNS, ERROR_UNITS) if number in ERROR_TABLES else (EFFORT_COLUMNS, EFFORT_UNITS)
    )


def _fmt(value: float | None, number: int) -> str:
    if value is None:
        return "-"
    return f"{value:.4f}" if number in ERROR_TABLES else f"{value:.2f}"


def table_rows(number: int, results: Sequence[dict[str, Any]]) -> list[list[str]]:
    """Rows [id, ours1, thesis1, ours2, thesis2, ours3, thesis3] of one table."""
    key = TABLES[number][0]
    printed = thesis_tables()[number]
    rows = []
    for res in results:
        ours = res.get(key)
        theirs = printed.get(str(res["id"]))
        row = [str(res["id"])]
        for j in range(3):
            row.append(_fmt(None if ours is None else ours[j], number))
            row.append(_fmt(None if theirs is None else theirs[j], number))
        rows.append(row)
    return rows


def _header(number: int) -> list[str]:
    names, units = table_columns(number)
    head = ["scenario"]
    for name, unit in zip(names, units):
        head += [f"{name} [{unit}]", "thesis"]
    return head


def format_tables(results: Sequence[dict[str, Any]], label: str = "") -> str:
    """Plain-text Tables 2-9 for a terminal: our value, then the thesis' beside it."""
    out = []
    for number, (_, title) in TABLES.items():
        head = _header(number)
        rows = table_rows(number, results)
        widths = [max(len(r[i]) for r in [head] + rows) for i in range(len(head))]
        out.append(f"Table {number}: {title}{(' - ' + label) if label else ''}")
        out.append("  ".join(h.rjust(w) for h, w in zip(head, widths)))
        out.extend("  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in rows)
        out.append("")
    return "\n".join(out)


def markdown_tables(results: Sequence[dict[str, Any]], label: str = "") -> str:
    """Tables 2-9 as markdown tables (ours | thesis per column)."""
    out = []
    for number, (_, title) in TABLES.items():
        head = _header(number)
        out.append(f"### Table {number}: {title}{(' (' + label + ')') if label else ''}\n")
        out.append("| " + " | ".join(head) + " |")
        out.append("|" + "---|" * len(head))
        out.extend("| " + " | ".join(r) + " |" for r in table_rows(number, results))
        out.append("")
    return "\n".join(out)


def format_summary(result: dict[str, Any], dt: float) -> str:
    """One screen for one run: the neighbourhood, then Tables 2-9 as one line each.

    The thesis' printed value follows ours in parentheses where it has one.
    """
    lines = []
    if result.get("t_onset") is None:
        lines.append(
            f"neighbourhood: never entered (nearest {result['min_distance_deg']:.3f} deg "
            f"at t = {result['t_singular']:.3f} s)"
        )
    else:
        end = f"{result['t_exit']:.3f}" if result.get("t_exit") is not None else "end"
        lines.append(
            f"neighbourhood: t = {result['t_onset']:.3f} .. {end} s "
            f"({result['modified_steps']} steps, {result['modified_steps'] * dt * 1e3:.0f} ms); "
            f"nearest {result['min_distance_deg']:.4f} deg at t = {result['t_singular']:.3f} s"
        )
    lines.append(f"saturated steps: {result['saturated_steps']}")
    printed = thesis_tables()
    for number, (key, title) in TABLES.items():
        names, units = table_columns(number)
        ours = result.get(key)
        if ours is None:
            continue
        theirs = printed.get(number, {}).get(str(result["id"]))
        cells = []
        for j, (name, unit) in enumerate(zip(names, units)):
            cell = f"{name} {_fmt(ours[j], number)} {unit}"
            if theirs is not None:
                cell += f" ({_fmt(theirs[j], number)})"
            cells.append(cell)
        lines.append(f"T{number} {title.lower()}: " + ", ".join(cells))
    if str(result["id"]) in printed[2]:
        lines.append("(thesis values in parentheses)")
    return "\n".join(lines)
