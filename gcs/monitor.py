"""``swarm-gcs monitor``: the status table, live, until Ctrl-C.

Redraws a few times a second with :class:`rich.live.Live`. Taller than the terminal (100
vehicles), it shows a summary by state and the worst rows (motor faults, stale, lossy) or
``--page N`` of all rows (:mod:`swarm_sitl.common.table_view`). Rows never disappear: a vehicle
that goes silent turns dim with its heartbeat age in yellow (stale after
:data:`gcs.status.STALE_AFTER_S`) and lights up again when it comes back, from any address.
Motor faults (ESC_INFO failure flags) are red. Ctrl-C exits with status 0.
"""
from __future__ import annotations

from gcs.link import GroundLink
from gcs.status import render_table, snapshot
from swarm_sitl.common import table_view
from swarm_sitl.common.frames import DEFAULT_ORIGIN


def _view(link: GroundLink, started: float, origin=DEFAULT_ORIGIN, *, terminal_lines: int = 10**6,
          page: int | None = None):
    from rich.console import Group
    from rich.text import Text

    now = link.clock()
    document = snapshot(link.table.vehicles(), now, link.listen, origin=origin)
    vehicles = document["vehicles"]
    stale = sum(v["stale"] for v in vehicles)
    faulty = sum(bool(v["motor_faults"]) for v in vehicles)
    footer = Text(f"{len(vehicles)} vehicle(s) heard, {stale} stale, {faulty} with motor faults; "
                  f"bad frames {link.bad_frames}; up {now - started:.0f}s; Ctrl-C to quit",
                  style="dim")
    if not vehicles:
        waiting = Text(f"waiting for vehicles on {link.listen[0]}:{link.listen[1]} ...", style="yellow")
        return Group(waiting, footer)
    view = table_view.select([_row(v) for v in vehicles], terminal_lines, page)
    shown = render_table({**document, "vehicles": [row.cells for row in view.rows]})
    parts = [Text(view.summary, style="bold")] if view.summary else []
    parts += [shown] + ([Text(view.note, style="dim")] if view.note else [])
    return Group(*parts, footer)


def _row(vehicle: dict) -> table_view.Row:
    """A vehicle of the status document as a table row: motor faults first, then stale
    links, then lossy ones (what the summary view keeps on screen at scale)."""
    if vehicle["motor_faults"]:
        state, severity = "MOTOR FAULT", 3.0
    elif vehicle["stale"]:
        state, severity = "STALE", 2.0
    else:
        state = vehicle["flight_mode"] or vehicle["mode"] or "n/a"
        severity = 1.0 if vehicle["link"]["recent_loss_pct"] >= 5 else 0.0
    return table_view.Row(vehicle["sysid"], state, severity, vehicle)


def run_monitor(link: GroundLink, *, refresh_s: float = 0.5, duration_s: float | None = None,
                console=None, origin=DEFAULT_ORIGIN, page: int | None = None) -> int:
    """Run the live table until Ctrl-C (or ``duration_s``, for scripts); returns 0. Taller
    than the terminal: a summary by state and the worst rows, or ``page`` N of all rows."""
    from rich.console import Console
    from rich.live import Live

    console = console or Console()
    started = link.clock()
    next_draw = started

    def view():
        return _view(link, started, origin, terminal_lines=console.size.height, page=page)
    try:
        with Live(view(), console=console, refresh_per_second=4,
                  transient=False, auto_refresh=False) as live:
            while duration_s is None or link.clock() - started < duration_s:
                link.poll(0.1)
                if link.clock() >= next_draw:
                    live.update(view(), refresh=True)
                    next_draw = link.clock() + refresh_s
    except KeyboardInterrupt:
        pass
    return 0

