"""Tables 2-9 as text and markdown: ours beside the thesis' printed values, or per crossing.

The thesis' scenarios get the thesis' layout (:func:`format_tables`,
:func:`markdown_tables`): one row per scenario, our value and the printed
one side by side.  Other scenarios have no printed values and may cross
the singularity more than once or never: :func:`format_crossing_tables` and
:func:`markdown_crossing_tables` give one row per crossing for the tables
of the neighbourhood and the singular point (2-4, 7-9) and one per
scenario for Tables 5 and 6, and name the runs that never entered a
neighbourhood.

Every table takes the report columns of its runs (:class:`rpr_analysis.metrics.ReportColumns`;
default the hand-derived 2-RPR's): a mechanism's tables name its task coordinates and
actuated joints, with as many columns as it has.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any

from rpr_analysis.metrics import (
    ERROR_TABLES,
    HAND_COLUMNS,
    NEVER_ENTERED,
    TABLES,
    ReportColumns,
    entered_neighbourhood,
    reached_crossings,
)
from rpr_mechanism.yaml_files import load_yaml

__all__ = [
    "NOT_REACHED",
    "RUN_TABLES",
    "STEP_TITLE",
    "THESIS_TABLES_FILE",
    "crossing_table_rows",
    "format_crossing_tables",
    "format_summary",
    "format_tables",
    "markdown_crossing_tables",
    "markdown_side_by_side",
    "markdown_tables",
    "nearest_text",
    "step_cells",
    "step_rows",
    "table_columns",
    "table_rows",
    "thesis_tables",
]

THESIS_TABLES_FILE = Path(__file__).resolve().parent / "data" / "thesis_tables.yaml"

RUN_TABLES = (5, 6)
"""Tables of the whole run (final errors, peak efforts); the others are per crossing."""

STEP_TITLE = (
    "Largest effort step within +-30 ms of a crossing / ordinary step (t >= 0.3 s), "
    "one control step each"
)
"""The title of the table of ``max_effort_step`` / ``ordinary_effort_step``, after Table 8."""

NOT_REACHED = "not reached: the run ends before it"
"""What the tables and the summary say of a crossing a stopped or truncated run does not reach."""


@lru_cache(maxsize=1)
def thesis_tables() -> dict[int, dict[str, list[float]]]:
    """The printed Tables 2-9: table number -> scenario id -> three values."""
    data = load_yaml(THESIS_TABLES_FILE.read_text())["tables"]
    return {int(n): {str(k): list(v) for k, v in rows.items()} for n, rows in data.items()}


def table_columns(
    number: int, columns: ReportColumns = HAND_COLUMNS
) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(column names, units) of a table: the errors' or the efforts' of ``columns``."""
    if number in ERROR_TABLES:
        return columns.errors, columns.error_units
    return columns.efforts, columns.effort_units


def _fmt(value: float | None, number: int, columns: ReportColumns = HAND_COLUMNS) -> str:
    if value is None:
        return "-"
    return f"{value:.4f}" if number in ERROR_TABLES else f"{value:.{columns.effort_decimals}f}"


def table_rows(number: int, results: Sequence[dict[str, Any]]) -> list[list[str]]:
    """Rows [id, ours1, thesis1, ours2, thesis2, ours3, thesis3] of one table."""
    key = TABLES[number][0]
    printed = thesis_tables()[number]
    rows = []
    for res in results:
        ours = res.get(key)
        theirs = printed.get(str(res["id"]))
        row = [
            str(res["id"]) + ("" if all(reached_crossings(res)) else f" (crossing {NOT_REACHED})")
        ]
        for j in range(3):
            row.append(_fmt(None if ours is None else ours[j], number))
            row.append(_fmt(None if theirs is None else theirs[j], number))
        rows.append(row)
    return rows


def _crossing_label(result: dict[str, Any], k: int) -> str:
    """Crossing k (0-based) of a result: ``#k+1``, with s and t where the result lists them."""
    plans = result.get("crossings") or []
    if k < len(plans):
        return f"#{k + 1} (s = {plans[k]['s']:.4f} m, t = {plans[k]['t']:.3f} s)"
    return f"#{k + 1}"


def crossing_table_rows(
    number: int, results: Sequence[dict[str, Any]], columns: ReportColumns = HAND_COLUMNS
) -> list[list[str]]:
    """Rows [id, crossing, value per column] of one table, one per crossing of each run.

    Tables 5 and 6 (:data:`RUN_TABLES`): rows [id, value per column],
    one per run; a run with no crossing has no row in the other tables.
    """
    width = len(table_columns(number, columns)[0])
    key = TABLES[number][0]
    rows = []
    for res in results:
        if number in RUN_TABLES:
            lines = [([], res.get(key))]
        else:
            values = res.get(f"{key}_per_crossing", [res.get(key)])
            unreached = {k for k, r in enumerate(reached_crossings(res)) if not r}
            lines = [
                ([_crossing_label(res, k) + (f", {NOT_REACHED}" if k in unreached else "")], v)
                for k, v in enumerate(values)
            ]
        for label, values in lines:
            rows.append(
                [str(res["id"]), *label]
                + [
                    _fmt(None if values is None else values[j], number, columns)
                    for j in range(width)
                ]
            )
    return rows


def _header(number: int, thesis: bool, columns: ReportColumns = HAND_COLUMNS) -> list[str]:
    names, units = table_columns(number, columns)
    head = ["scenario"] if thesis or number in RUN_TABLES else ["scenario", "crossing"]
    for name, unit in zip(names, units):
        head += [f"{name} [{unit}]", "thesis"] if thesis else [f"{name} [{unit}]"]
    return head


def _text(title: str, head: list[str], rows: list[list[str]]) -> list[str]:
    """A table as right-aligned text lines, its title first."""
    widths = [max(len(r[i]) for r in [head] + rows) for i in range(len(head))]
    return [
        title,
        "  ".join(h.rjust(w) for h, w in zip(head, widths)),
        *("  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in rows),
        "",
    ]


def _markdown(title: str, head: list[str], rows: list[list[str]]) -> list[str]:
    """A table as markdown lines, its title a level-3 heading."""
    return [
        f"### {title}\n",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
        *("| " + " | ".join(r) + " |" for r in rows),
        "",
    ]


def step_cells(result: dict[str, Any], columns: ReportColumns = HAND_COLUMNS) -> list[str]:
    """``max / ordinary (ratio x)`` per effort of a result; ``-`` where a figure is None."""
    largest, ordinary = result.get("max_effort_step"), result.get("ordinary_effort_step")
    d = columns.effort_decimals
    cells = []
    for j in range(len(columns.efforts)):
        if largest is None or ordinary is None:
            cells.append("-" if largest is None else f"{largest[j]:.{d}f} / -")
        else:
            ratio = f" ({largest[j] / ordinary[j]:.1f}x)" if ordinary[j] > 0 else ""
            cells.append(f"{largest[j]:.{d}f} / {ordinary[j]:.{d}f}{ratio}")
    return cells


def step_rows(
    results: Sequence[dict[str, Any]], columns: ReportColumns = HAND_COLUMNS
) -> list[list[str]]:
    """Rows [id, one cell per effort] of the effort-step table (:func:`step_cells`), one per run."""
    return [[str(res["id"]), *step_cells(res, columns)] for res in results]


def _step_header(columns: ReportColumns = HAND_COLUMNS) -> list[str]:
    return ["scenario"] + [f"{n} [{u}]" for n, u in zip(columns.efforts, columns.effort_units)]


def _tables(
    results: Sequence[dict[str, Any]],
    title: Callable[[int | None, str], str],
    render: Callable[[str, list[str], list[list[str]]], list[str]],
    thesis: bool,
    columns: ReportColumns = HAND_COLUMNS,
) -> list[str]:
    """Tables 2-9 rendered, the effort steps (:data:`STEP_TITLE`) after Table 8."""
    out = []
    for number, (_, name) in TABLES.items():
        rows = (
            table_rows(number, results) if thesis else crossing_table_rows(number, results, columns)
        )
        if rows:
            out += render(title(number, name), _header(number, thesis, columns), rows)
        if number == 8:
            out += render(
                title(None, STEP_TITLE), _step_header(columns), step_rows(results, columns)
            )
    return out


def nearest_text(result: dict[str, Any], digits: int) -> str:
    """Where a run came nearest to its first crossing's singularity, or that it ends before it.

    In degrees (``min_distance_deg``), or unitless (``min_distance``: a mechanism without
    ``singularity_angle``, whose distance is the unitless measure of A).
    """
    if result["t_singular"] is None:
        return "it ends before its first crossing"
    if "min_distance" in result:
        distance = f"{result['min_distance']:.{digits}f} (unitless measure of A)"
    else:
        distance = f"{result['min_distance_deg']:.{digits}f} deg"
    return f"nearest {distance} at t = {result['t_singular']:.3f} s"


def _never_entered(results: Sequence[dict[str, Any]]) -> list[str]:
    """One line per run that never ran the modified law."""
    return [
        f"{res['id']}: {NEVER_ENTERED} ({nearest_text(res, 3)})"
        for res in results
        if not entered_neighbourhood(res)
    ]


def format_tables(results: Sequence[dict[str, Any]], label: str = "") -> str:
    """Plain-text Tables 2-9 for a terminal: our value, then the thesis' beside it."""
    suffix = f" - {label}" if label else ""
    return "\n".join(
        _tables(results, lambda n, name: _numbered(n, name) + suffix, _text, thesis=True)
    )


def markdown_tables(results: Sequence[dict[str, Any]], label: str = "") -> str:
    """Tables 2-9 as markdown tables (ours | thesis per column)."""
    suffix = f" ({label})" if label else ""
    return "\n".join(
        _tables(results, lambda n, name: _numbered(n, name) + suffix, _markdown, thesis=True)
    )


def markdown_side_by_side(
    first: Sequence[dict[str, Any]],
    second: Sequence[dict[str, Any]],
    labels: tuple[str, str],
    numbers: Sequence[int] = (2, 3, 4, 5, 6, 7, 8),
) -> str:
    """Tables ``numbers`` of two sets of runs of the same scenarios as markdown, then the steps.

    One row per scenario (paired in order), each column twice: ``labels[0]``
    (``first``'s value) and ``labels[1]`` (``second``'s); the effort steps
    (:data:`STEP_TITLE`) last, in the same pairing.  The values of the first crossing.
    """
    out = []
    for number in numbers:
        key, name = TABLES[number]
        names, units = table_columns(number)
        head = ["scenario"] + [
            f"{column} [{unit}] {label}" for column, unit in zip(names, units) for label in labels
        ]
        rows = []
        for a, b in zip(first, second):
            cells = []
            for j in range(3):
                cells += [_fmt(None if r[key] is None else r[key][j], number) for r in (a, b)]
            rows.append([str(a["id"]), *cells])
        out += _markdown(f"Table {number}: {name}", head, rows)
    head = ["scenario"] + [
        f"{column} [{unit}] {label}"
        for column, unit in zip(HAND_COLUMNS.efforts, HAND_COLUMNS.effort_units)
        for label in labels
    ]
    rows = []
    for a, b in zip(first, second):
        pairs = zip(step_cells(a), step_cells(b))
        rows.append([str(a["id"]), *(cell for pair in pairs for cell in pair)])
    return "\n".join(out + _markdown(STEP_TITLE, head, rows))


def _numbered(number: int | None, name: str) -> str:
    """``Table <number>: <name>``; the name alone for a table the thesis has not (None)."""
    return name if number is None else f"Table {number}: {name}"


def _per(number: int | None, name: str) -> str:
    """The title of a table in the per-crossing layout."""
    if number is None:
        return name
    return f"Table {number}: {name}, per {'run' if number in RUN_TABLES else 'crossing'}"


def format_crossing_tables(
    results: Sequence[dict[str, Any]], label: str = "", columns: ReportColumns = HAND_COLUMNS
) -> str:
    """Plain-text Tables 2-9 per crossing (no thesis values), then the runs that never switched.

    ``columns``: the runs' report columns (one mechanism's, or the hand 2-RPR's).
    """
    suffix = f" - {label}" if label else ""
    lines = _tables(results, lambda n, name: _per(n, name) + suffix, _text, False, columns)
    return "\n".join(lines + _never_entered(results))


def markdown_crossing_tables(results: Sequence[dict[str, Any]], label: str = "") -> str:
    """Tables 2-9 per crossing as markdown, then the runs that never switched."""
    suffix = f" ({label})" if label else ""
    lines = _tables(results, lambda n, name: _per(n, name) + suffix, _markdown, thesis=False)
    return "\n".join(lines + [f"{line}\n" for line in _never_entered(results)])


def _summary_line(
    number: int,
    title: str,
    ours: list[float],
    theirs: list[float] | None,
    prefix: str = "",
    columns: ReportColumns = HAND_COLUMNS,
) -> str:
    """``T<n> <title>: name value unit (thesis), ...`` for one table."""
    names, units = table_columns(number, columns)
    cells = []
    for j, (name, unit) in enumerate(zip(names, units)):
        cell = f"{name} {_fmt(ours[j], number, columns)} {unit}"
        if theirs is not None:
            cell += f" ({_fmt(theirs[j], number)})"
        cells.append(cell)
    return f"{prefix}T{number} {title.lower()}: " + ", ".join(cells)


def format_summary(
    result: dict[str, Any], dt: float, thesis: bool = False, columns: ReportColumns = HAND_COLUMNS
) -> str:
    """One screen for one run: the neighbourhood, then Tables 2-9 as one line each.

    The effort steps (largest near a crossing / ordinary) follow Table 8.

    ``thesis``: the run is one of the thesis' scenarios, so the thesis'
    printed value follows ours in parentheses where it has one.  With
    several crossings, the tables of the neighbourhood and the singular
    point follow per crossing.  A run that never entered a neighbourhood
    says so instead of giving those tables, and its final error is not
    called the steady state after the neighbourhood.  A crossing the run
    does not reach (it stopped or was cut before it) gets one line saying so.
    ``columns``: the run's report columns (default the hand 2-RPR's).
    """
    lines = []
    entered = entered_neighbourhood(result)
    if not entered:
        lines.append(f"{NEVER_ENTERED} ({nearest_text(result, 3)})")
    else:
        end = f"{result['t_exit']:.3f}" if result.get("t_exit") is not None else "end"
        onset = "-" if result["t_onset"] is None else f"{result['t_onset']:.3f}"
        blended = result.get("blended_steps", 0)
        lines.append(
            f"neighbourhood: t = {onset} .. {end} s "
            f"({result['modified_steps']} steps, {result['modified_steps'] * dt * 1e3:.0f} ms"
            + (f"; blended law on {blended} steps around it" if blended else "")
            + f"); {nearest_text(result, 4)}"
        )
    lines += [
        f"crossing {_crossing_label(result, k)}: {NOT_REACHED} (no figures)"
        for k, reached in enumerate(reached_crossings(result))
        if not reached
    ]
    lines.append(f"saturated steps: {result['saturated_steps']}")
    printed = thesis_tables() if thesis else {}
    crossings = len(result.get("t_onset_per_crossing", [None]))
    for number, (key, title) in TABLES.items():
        ours = result.get(key)
        theirs = printed.get(number, {}).get(str(result["id"]))
        if number == 5 and not entered:
            lines.append(_summary_line(number, "final errors", ours, theirs, "", columns))
        elif crossings > 1 and number not in RUN_TABLES:
            for k, values in enumerate(result[f"{key}_per_crossing"]):
                if values is not None:
                    prefix = f"crossing {_crossing_label(result, k)}: "
                    lines.append(_summary_line(number, title, values, None, prefix, columns))
        elif ours is not None:
            lines.append(_summary_line(number, title, ours, theirs, "", columns))
        if number == 8 and result.get("ordinary_effort_step") is not None:
            cells = ", ".join(
                f"{name} {cell} {unit}"
                for name, unit, cell in zip(
                    columns.efforts, columns.effort_units, step_cells(result, columns)
                )
            )
            lines.append(f"effort steps, largest near a crossing / ordinary: {cells}")
    if thesis and str(result["id"]) in thesis_tables()[2]:
        lines.append("(thesis values in parentheses)")
    return "\n".join(lines)
