"""The live tables at scale: which rows a terminal gets (swarm_sitl.common.table_view), and
``swarm-gcs monitor``'s view of 100 vehicles on a 30-line terminal."""
import argparse

import pytest
from rich.console import Console

from swarm_sitl.common import table_view
from swarm_sitl.common.table_view import Row, select


def fleet(n=100, died=(), starting=()):
    return [Row(i, "DIED" if i in died else "starting" if i in starting else "alive",
                3.0 if i in died else 1.0 if i in starting else 0.0, [str(i)]) for i in range(1, n + 1)]


def test_a_table_that_fits_is_drawn_whole_without_a_summary():
    view = select(fleet(6), terminal_lines=40)
    assert [r.key for r in view.rows] == [1, 2, 3, 4, 5, 6]
    assert view.summary is None and view.note is None and view.pages == 1


def test_at_100_the_summary_counts_states_and_the_worst_rows_stay_on_screen():
    view = select(fleet(100, died=(57,), starting=(3, 99)), terminal_lines=30)
    room = table_view.capacity(30)
    assert len(view.rows) == room < 100
    keys = [r.key for r in view.rows]
    assert {57, 3, 99} <= set(keys) and keys == sorted(keys)
    assert view.summary == "100 vehicles: 1 DIED, 2 starting, 97 alive"
    assert f"{100 - room} more rows hidden" in view.note and "--page 1.." in view.note


def test_pages_cover_every_row_once_and_clamp_past_the_end():
    rows = fleet(100)
    room = table_view.capacity(30)
    seen = []
    for page in range(1, select(rows, 30).pages + 1):
        view = select(rows, 30, page)
        assert view.page == page and view.summary.startswith("100 vehicles")
        seen += [r.key for r in view.rows]
    assert seen == list(range(1, 101))
    assert select(rows, 30, 999).page == -(-100 // room)


def test_a_tiny_terminal_still_shows_some_rows():
    assert len(select(fleet(100), terminal_lines=3).rows) == table_view.MIN_ROWS


def test_page_argument_refuses_zero_with_a_clear_line():
    parser = argparse.ArgumentParser()
    table_view.add_page_argument(parser)
    assert parser.parse_args(["--page", "2"]).page == 2
    with pytest.raises(SystemExit):
        parser.parse_args(["--page", "0"])


def test_monitor_at_100_vehicles_shows_the_summary_and_the_stale_one():
    from gcs.monitor import _view
    from gcs.vehicle_table import VehicleTable
    from tests.unit.test_gcs_status import healthy_vehicle

    table = VehicleTable()
    for sysid in range(1, 101):
        healthy_vehicle(table, sysid=sysid, now=0.0 if sysid == 42 else 30.0)

    class Link:                           # what _view reads of a GroundLink
        listen, bad_frames = ("127.0.0.1", 14550), 0
        clock = staticmethod(lambda: 31.0)
    Link.table = table
    console = Console(width=200, height=30, record=True, color_system=None)
    console.print(_view(Link(), 0.0, terminal_lines=30))
    text = console.export_text()
    assert "100 vehicles: 1 STALE, 99 " in text and "STALE" in text
    assert "more rows hidden" in text and len(text.splitlines()) < 45
    console = Console(width=200, record=True, color_system=None)
    console.print(_view(Link(), 0.0, terminal_lines=30, page=5))
    assert "page 5/5" in console.export_text()


def test_up_live_table_at_100_vehicles_keeps_the_dead_vehicle_on_screen(monkeypatch):
    import os
    import shutil
    from types import SimpleNamespace

    from swarm_sitl.bus.payload import NeighbourState
    from swarm_sitl.launch.launcher import UpRun

    run = object.__new__(UpRun)            # the table only: no children, no router
    run.args = SimpleNamespace(swarm="s", speedup=1.0, signing=None, page=None, json=False)
    run.scenario, run.router_endpoint, run.clock = SimpleNamespace(name="grid-100"), "tcp/x", None
    run.sysids = run.roster = list(range(1, 101))
    run.vehicles = {i: SimpleNamespace(name=f"vehicle {i}", pid=1000 + i) for i in run.sysids}
    run.endpoints, run._live = {}, object()                      # as if on a terminal
    run.exits = [{"name": "vehicle 77", "expected": False, "reason": "signal 9"}]
    state = lambda i: SimpleNamespace(state=NeighbourState(  # noqa: E731
        sysid=i, time_s=1.0, position_m=(0.0, 0.0, 5.0), velocity_mps=(0.0, 0.0, 0.0), mode="formation",
        armed=True, active=True, faulty=False, motor_failed=(False,) * 6))
    observer = SimpleNamespace(states=lambda: {i: state(i) for i in run.sysids if i != 5},
                               lost=lambda: set())
    monkeypatch.setattr(shutil, "get_terminal_size", lambda fallback=None: os.terminal_size((160, 30)))
    console = Console(width=200, record=True, color_system=None)
    console.print(run._table(observer))
    text = console.export_text()
    assert "100 vehicles: 1 DIED, 1 starting, 98 alive" in text
    assert "DIED: signal 9" in text and "more rows hidden" in text
    assert len(text.splitlines()) < 45
