"""``swarm-gcs network show | set | partition | heal``: the radio, live, over the bus.

Not MAVLink: these talk to the vehicles over the Zenoh bus (``--router``, ``--swarm``),
through :class:`swarm_sitl.bus.network_console.NetworkConsole`. On an authenticated bus
(``swarm-sitl up``'s default) give the ground station's credentials, the ``gcs.cred`` file
beside the run's ``reader.cred`` (``--bus-credentials``); the router's ACL lets only that
user change the network. On an open bus (``--bus-auth none``) anyone can.

- ``show [--json] [--sync]``: each vehicle's applied model (``seq`` and parameters),
  partition, radios off, neighbour count and oldest neighbour age; exit 0 when every
  vehicle reports the same model, 1 otherwise. ``--sync`` re-publishes the newest state
  reported, so a vehicle that joined late converges.
- ``set [--loss P] [--latency S] [--jitter S] [--range M] [--rate HZ]``: change the base
  link (the others keep their value), ``partition 1,2,3 4,5,6``: split the swarm live,
  ``heal``: end the live partition and turn every radio on (scheduled faults stay).
  Each starts from the newest state the vehicles report, bumps ``seq`` and publishes until
  every vehicle reporting shows it (``--timeout``); exit 0 then, 4 if some did not, 3 when
  no vehicle was heard.
"""
from __future__ import annotations


import json
import sys

from swarm_sitl.common import argtypes

#: ``set`` option -> LinkParams field (the error names the option).
SET_OPTIONS = {"loss": "loss", "latency": "latency_s", "jitter": "jitter_s", "range": "range_m",
               "rate": "rate_hz"}
EXIT_OK, EXIT_DISAGREE, EXIT_USAGE, EXIT_NOT_HEARD, EXIT_NOT_APPLIED, EXIT_LOCAL = 0, 1, 2, 3, 4, 5


def _groups(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(s) for s in text.split(",") if s.strip())
    except ValueError:
        raise ValueError(f"group {text!r}: expected comma-separated sysids, e.g. 1,2,3") from None


def add_network_parser(sub) -> None:
    p = sub.add_parser("network", help="show or change the radio between the vehicles, live (Zenoh bus)")
    p.add_argument("--router", default="tcp/127.0.0.1:7447", help="Zenoh router (default %(default)s)")
    p.add_argument("--swarm", default="default", help="swarm name (default %(default)s)")
    p.add_argument("--bus-credentials", metavar="FILE", help="'gcs:password' file (gcs.cred of the run)")
    p.add_argument("--bus-credentials-env", metavar="VAR", help="the same in environment variable VAR")
    p.add_argument("--wait", type=argtypes.positive_number, default=2.0, metavar="S",
                   help="seconds to hear the vehicles' reports (default 2; they report ~1/s)")
    actions = p.add_subparsers(dest="network_action", metavar="ACTION", required=True)
    show = actions.add_parser("show", help="each vehicle's applied model")
    show.add_argument("--json", action="store_true", help="one JSON object")
    show.add_argument("--sync", action="store_true", help="re-publish the newest state reported")
    s = actions.add_parser("set", help="change the base link parameters")
    s.add_argument("--loss", type=argtypes.number, metavar="P", help="loss probability 0..1")
    s.add_argument("--latency", type=argtypes.number, metavar="S", help="mean delay, s (0..10)")
    s.add_argument("--jitter", type=argtypes.number, metavar="S", help="delay std deviation, s (0..10)")
    s.add_argument("--range", type=argtypes.number, metavar="M", help="radio range, m")
    s.add_argument("--rate", type=argtypes.number, metavar="HZ",
                   help="samples/s a receiver takes from one sender (0.1..1e6)")
    part = actions.add_parser("partition", help="split the swarm into groups that cannot hear each other")
    part.add_argument("groups", nargs="+", type=argtypes.from_validator(_groups), metavar="I,J,...")
    actions.add_parser("heal", help="end the live partition, every radio on")


def _auth(args):
    from swarm_sitl.bus.auth_options import bus_auth_from_args
    return bus_auth_from_args(args)


def check_action(args) -> dict:
    """The base link changes ``set`` asks for (checked, the error naming the option), after
    checking ``partition``'s groups; ValueError with one line."""
    from swarm_sitl.sim.radio import PERFECT, check_groups
    if args.network_action == "partition":
        check_groups(tuple(args.groups))
    if args.network_action != "set":
        return {}
    changes = {SET_OPTIONS[o]: getattr(args, o) for o in SET_OPTIONS if getattr(args, o) is not None}
    if not changes:
        raise ValueError("set: give at least one of --loss, --latency, --jitter, --range, --rate")
    for option, field in SET_OPTIONS.items():
        if field in changes:
            try:
                PERFECT.with_(**{field: changes[field]})
            except ValueError as exc:
                raise ValueError(f"--{option}: {str(exc).split(': ', 1)[-1]}") from None
    return changes


def _new_state(args, changes: dict, newest):
    """The ControlState the action asks for, over ``newest`` (a Report)."""
    from swarm_sitl.bus.network_control import control_state
    params, groups, radios = newest.params(), newest.partition, newest.radios_off
    if args.network_action == "set":
        params = params.with_(**changes)
    elif args.network_action == "partition":
        groups = [list(g) for g in args.groups]
    else:                                              # heal
        groups, radios = [], []
    return control_state(newest.seq + 1, params, groups, radios)


def _model_of(report) -> dict:
    return {"seq": report.seq, "base": report.params().as_dict(), "partition": report.partition,
            "radios_off": report.radios_off}


def _show(reports: dict, as_json: bool) -> int:
    models = {s: _model_of(r) for s, r in reports.items()}
    agree = len({json.dumps(m, sort_keys=True) for m in models.values()}) <= 1
    if as_json:
        print(json.dumps({"schema": "swarm-gcs/network/1", "agree": agree, "vehicles": [
            {"sysid": s, **models[s], "scheduled": reports[s].scheduled,
             "neighbours": reports[s].neighbours, "oldest_age_s": reports[s].oldest_age_s,
             "link": reports[s].link} for s in sorted(reports)]}))
    else:
        for s in sorted(reports):
            r, m = reports[s], models[s]
            base = ", ".join(f"{k}={'none' if v is None else f'{v:g}'}" for k, v in m["base"].items())
            age = "-" if r.oldest_age_s is None else f"{r.oldest_age_s:.2f} s"
            print(f"vehicle {s}: seq {r.seq}; {base}; partition {m['partition'] or 'none'}; "
                  f"radios off {m['radios_off'] or 'none'}; neighbours {r.neighbours}, oldest {age}")
        print("all vehicles agree" if agree else "vehicles DISAGREE on the model")
    return EXIT_OK if agree else EXIT_DISAGREE


def run_network(args) -> int:
    from swarm_sitl.bus.config import BusConfigError
    from swarm_sitl.bus.credentials import CredentialsError
    from swarm_sitl.bus.network_console import NetworkConsole
    try:
        changes = check_action(args)
        console = NetworkConsole(args.swarm, args.router, _auth(args))
    except (CredentialsError, BusConfigError, ValueError) as exc:
        return _fail(str(exc), EXIT_USAGE)
    try:
        with console:
            reports = console.gather(args.wait)
            if not reports:
                return _fail(f"no vehicle network report heard on swarm {args.swarm!r} via "
                             f"{args.router} within {args.wait:g} s", EXIT_NOT_HEARD)
            newest = max(reports.values(), key=lambda r: r.seq)
            if args.network_action == "show":
                if args.sync and newest.seq > 0:
                    from swarm_sitl.bus.network_control import control_state
                    state = control_state(newest.seq, newest.params(), newest.partition, newest.radios_off)
                    console.push(state, reports, args.wait + 3.0)
                    reports = console.reports()
                return _show(reports, args.json)
            state = _new_state(args, changes, newest)
            missing = console.push(state, reports, args.wait + 3.0)
    except ConnectionError as exc:
        return _fail(str(exc), EXIT_LOCAL)
    if missing:
        return _fail(f"seq {state.seq} not reported by vehicle(s) {', '.join(map(str, sorted(missing)))} "
                     "(on an authenticated bus: are these the gcs credentials?)", EXIT_NOT_APPLIED)
    print(f"network: seq {state.seq} applied by vehicle(s) {', '.join(map(str, sorted(reports)))}")
    return EXIT_OK


def _fail(message: str, code: int) -> int:
    print(f"swarm-gcs network: error: {message}", file=sys.stderr)
    return code



