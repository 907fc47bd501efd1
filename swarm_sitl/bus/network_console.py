"""The ground station's session for live network control (``swarm-gcs network``).

A blocking client session (no event loop; one command, then closed) that hears every
vehicle's network report (``swarm/<name>/vehicle/*/network``, :mod:`.network_control`)
and puts :class:`~.network_control.ControlState` messages on the control key. On an
authenticated bus it must present the ``gcs`` user's credentials (the router's ACL lets
only that user put on the control key; a put from anyone else is dropped by the router,
so no vehicle ever reports the new sequence number and the command says so).

Bounded: one ring of ``REPORT_RING`` reports drained on each call, the newest report per
sysid kept (at most 255); a report that does not decode, or whose sysid is not its key's,
is counted in ``rejected`` and dropped.
"""
from __future__ import annotations

import time

import zenoh

from .config import check_endpoint, check_swarm_name, control_key, session_config, vehicle_key
from .credentials import ClientAuth
from .intake import limit_receive, sample_sysid
from .network_control import ControlState, Report, decode_report
from .session import close_quietly

REPORT_RING = 1024
MAX_VEHICLES = 255


class NetworkConsole:
    """``with NetworkConsole(swarm, router, auth) as console: console.reports()``."""

    def __init__(self, swarm: str, router: str, auth: ClientAuth | None = None) -> None:
        self.swarm = check_swarm_name(swarm)
        self.router = check_endpoint(router)
        self._auth = auth
        self._session = None
        self._sub = None
        self._pub = None
        self._reports: dict[int, Report] = {}
        self.rejected = 0

    def __enter__(self) -> "NetworkConsole":
        try:
            self._session = zenoh.open(limit_receive(session_config(
                "client", connect=(self.router,), auth=self._auth)))
        except zenoh.ZError as exc:
            raise ConnectionError(f"no Zenoh router at {self.router}: {exc}".splitlines()[0]) from None
        self._sub = self._session.declare_subscriber(vehicle_key(self.swarm, "*", "network"),
                                                     zenoh.handlers.RingChannel(REPORT_RING))
        self._pub = self._session.declare_publisher(control_key(self.swarm))
        return self

    def __exit__(self, *exc: object) -> None:
        session, self._session = self._session, None
        if session is not None:
            close_quietly(session)

    def reports(self) -> dict[int, Report]:
        """The newest report of every vehicle heard so far (drains the ring)."""
        for _ in range(REPORT_RING):
            try:
                sample = self._sub.try_recv()
                if sample is None:
                    break
                key, payload = str(sample.key_expr), sample.payload.to_bytes()
            except Exception:
                break
            sysid = sample_sysid(key, self.swarm, "network")
            try:
                report = decode_report(payload)
            except ValueError:
                self.rejected += 1
                continue
            if report.sysid != sysid or (sysid not in self._reports
                                         and len(self._reports) >= MAX_VEHICLES):
                self.rejected += 1
                continue
            previous = self._reports.get(sysid)
            if previous is None or report.time_s >= previous.time_s:
                self._reports[sysid] = report
        return dict(self._reports)

    def gather(self, wait_s: float) -> dict[int, Report]:
        """Listen ``wait_s`` wall seconds (vehicles report about once a second)."""
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline:
            time.sleep(0.05)
            self.reports()
        return self.reports()

    def publish(self, state: ControlState) -> None:
        self._pub.put(state.encode())

    def push(self, state: ControlState, sysids, timeout_s: float, period_s: float = 0.5) -> set[int]:
        """Put ``state`` every ``period_s`` until every vehicle of ``sysids`` reports its
        ``seq`` (or ``timeout_s`` wall seconds); returns the sysids that did not."""
        deadline = time.monotonic() + timeout_s
        missing = set(sysids)
        next_put = 0.0
        while missing and time.monotonic() < deadline:
            if time.monotonic() >= next_put:
                self.publish(state)
                next_put = time.monotonic() + period_s
            time.sleep(0.05)
            missing = {s for s in missing if self.reports().get(s) is None
                       or self.reports()[s].seq < state.seq}
        return missing
