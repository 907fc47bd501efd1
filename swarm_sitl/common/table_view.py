"""Which rows of a per-vehicle live table to draw, so it stays readable at 100 vehicles.

Pure (no terminal, no rich): the launcher's table (``swarm-sitl up``) and ``swarm-gcs
monitor`` hand it one :class:`Row` per vehicle and the room they have (terminal lines).

- Everything fits: every row, in order; no summary.
- It does not fit and no page is asked for: a summary line (counts by state, worst first)
  and the worst rows (highest ``severity``, then by key) that fit, shown in key order, and a
  note of how many are hidden and how to page.
- ``page`` N (1-based): the N-th page of all rows in key order (the last page if N is past
  it), with the summary above when the table does not fit.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import Any

from swarm_sitl.common.argtypes import checked, integer

#: Lines the caller needs besides the rows (title, header, summary, footer, margins).
RESERVED_LINES = 8
#: Fewest rows a view shows, whatever the terminal says.
MIN_ROWS = 5


def add_page_argument(parser: argparse.ArgumentParser) -> None:
    """``--page N`` of a live table (``swarm-sitl up``, ``swarm-gcs monitor``)."""
    parser.add_argument("--page", type=checked(integer, lambda v: v >= 1, "a page number is 1 or more"),
                        default=None, metavar="N",
                        help="live table taller than the terminal: show page N of every row "
                             "(default: a summary by state and the worst rows)")


@dataclass(frozen=True)
class Row:
    """One vehicle's row: ``key`` orders the table (sysid), ``state`` is counted in the
    summary, ``severity`` ranks rows for the worst-rows view (0 fine, higher worse),
    ``cells`` is whatever the caller draws."""

    key: int
    state: str
    severity: float = 0.0
    cells: Any = None


@dataclass(frozen=True)
class View:
    rows: list[Row]              # to draw, in key order
    summary: str | None          # counts by state, or None when every row is shown
    note: str | None             # what is hidden and how to see it, or None
    page: int | None             # the page shown (1-based), or None
    pages: int                   # pages of ``capacity`` rows


def capacity(terminal_lines: int) -> int:
    """Rows that fit on a terminal of ``terminal_lines`` lines."""
    return max(MIN_ROWS, int(terminal_lines) - RESERVED_LINES)


def summarise(rows: list[Row]) -> str:
    """``"100 vehicles: 97 alive, 2 starting, 1 DIED"``, the worst states first."""
    counts: dict[str, tuple[float, int]] = {}
    for row in rows:
        worst, n = counts.get(row.state, (row.severity, 0))
        counts[row.state] = (max(worst, row.severity), n + 1)
    ordered = sorted(counts.items(), key=lambda kv: (-kv[1][0], -kv[1][1], kv[0]))
    return f"{len(rows)} vehicles: " + ", ".join(f"{n} {state}" for state, (_, n) in ordered)


def select(rows: list[Row], terminal_lines: int, page: int | None = None, *,
           page_option: str = "--page") -> View:
    """The rows to draw on ``terminal_lines`` lines (see the module docstring)."""
    ordered = sorted(rows, key=lambda r: r.key)
    room = capacity(terminal_lines)
    pages = max(1, -(-len(ordered) // room))
    fits = len(ordered) <= room
    if page is not None:
        page = min(max(int(page), 1), pages)
        shown = ordered[(page - 1) * room: page * room]
        note = None if fits else f"page {page}/{pages} ({room} rows a page; {page_option} N)"
        return View(shown, None if fits else summarise(ordered), note, page, pages)
    if fits:
        return View(ordered, None, None, None, pages)
    worst = sorted(ordered, key=lambda r: (-r.severity, r.key))[:room]
    shown = sorted(worst, key=lambda r: r.key)
    hidden = len(ordered) - len(shown)
    note = (f"{hidden} more rows hidden (the worst {len(shown)} shown); "
            f"{page_option} 1..{pages} pages through all")
    return View(shown, summarise(ordered), note, None, pages)
