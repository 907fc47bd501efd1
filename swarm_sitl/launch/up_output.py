"""What ``swarm-sitl up`` prints: the live table and the text report.

The table shows one row per vehicle (sysid, MAVLink endpoint, pid, state, mode, armed,
position in swarm ENU metres); above a terminal's height a summary and the worst rows, or
the ``--page`` asked for (:mod:`swarm_sitl.common.table_view`). ``run`` is the
:class:`~swarm_sitl.launch.launcher.UpRun` being watched.
"""
from __future__ import annotations

from swarm_sitl.launch.lockstep import speedup_label


def print_report(report: dict) -> None:
    """The text report of ``up --until-converged`` (stdout)."""
    since = report.get("convergence_from_formation_s")
    verdict = (f"converged at t = {report['convergence_time_s']:.1f} s (held {report['hold_s']:g} s"
               + ("" if since is None else f"; {since:.1f} s after formation flight began") + ")"
               if report["converged"] else f"NOT converged by t = {report['ended_at_s']:.1f} s")
    if report["interrupted"] and not report["converged"]:
        verdict = f"interrupted at t = {report['ended_at_s']:.1f} s (Ctrl-C), before converging"
    if report["died"]:
        formed = ("the others formed at t = "
                  f"{report['convergence_time_s']:.1f} s" if report["formation_converged"]
                  else "the others did not form either")
        verdict = (f"NOT converged: {', '.join(report['died'])} died "
                   f"({'; '.join(e['reason'] for e in report['exited'] if not e['expected'])}); {formed}")
    print(f"{report['scenario']}: {verdict}")
    obstacle = report["min_obstacle_distance_m"]
    print(f"smallest separation vehicle-vehicle: {report['min_separation_m']} m "
          f"(pair {report['closest_pair']}), vehicle-obstacle: "
          + ("no obstacles" if obstacle is None else f"{obstacle} m"))
    for sysid, pos in report["final_positions"].items():
        print(f"  sysid {sysid}: x={pos[0]:8.2f} y={pos[1]:8.2f} z={pos[2]:6.2f} m (ENU)")
    if report["lost"]:
        print(f"lost: {report['lost']}")
    faults = report.get("faults") or []
    print(f"faults: {len(faults) or 'none'}")
    for fault in faults:
        print(f"  t = {fault['at_s']:.1f} s: {fault['text']}")


def table(run, observer):
    """The live table; above a terminal's height a summary, and the worst rows or the
    ``--page`` asked for (:mod:`swarm_sitl.common.table_view`)."""
    import shutil

    from rich.table import Table

    from swarm_sitl.common import table_view
    states, lost = observer.states(), observer.lost()
    t_now = run.clock.now() if run.clock else 0.0
    signing = getattr(run.args, "signing", None)
    rows = [_row(run, sysid, states.get(sysid), lost) for sysid in run.roster]
    lines = shutil.get_terminal_size((120, 40)).lines if run._live is not None else 10**6
    view = table_view.select(rows, lines, getattr(run.args, "page", None))   # a log: all
    table = Table(title=f"swarm {run.args.swarm!r} - {run.scenario.name} - t = {t_now:.1f} s "
                        f"(x{speedup_label(run.args)}) - router {run.router_endpoint}"
                        + ("" if signing is None else f" - signed, key id {signing.fingerprint}")
                        + ("" if (router := run._exit_of("router")) is None
                           else f" - router DIED: {router['reason']}")
                        + ("" if view.summary is None else f"\n{view.summary}"),
                  caption=view.note)
    for column in ("sysid", "MAVLink", "pid", "state", "mode", "armed", "x", "y", "z"):
        table.add_column(column, justify="right" if column in ("x", "y", "z") else "left")
    for row in view.rows:
        table.add_row(*row.cells)
    return table


#: severity of a vehicle's state in the table: the worst rows are shown first at scale
_SEVERITY = {"DIED": 3.0, "lost": 2.0, "starting": 1.0, "exited": 0.5, "alive": 0.0}


def _row(run, sysid: int, observed, lost):
    from swarm_sitl.common.table_view import Row
    child = run.vehicles.get(sysid)
    exit = run._exit_of(child.name) if child else None
    state = (("exited" if exit["expected"] else "DIED") if exit is not None
             else "lost" if sysid in lost else "alive" if observed else "starting")
    status = f"{state}: {exit['reason']}" if exit is not None else state
    cells = [str(sysid), run.endpoints.get(sysid, "-"), str(child.pid if child else "-"), status]
    if observed:
        s = observed.state
        cells += [s.mode, "yes" if s.armed else "no"] + [f"{c:.2f}" for c in s.position_m]
    else:
        cells += ["-"] * 5
    return Row(sysid, state, _SEVERITY[state], cells)
