"""The vehicle-side MAVLink 2 endpoint: one UDP socket, streams, and a handler per message.

``MavlinkEndpoint(vehicle, params, sysid=N, clock=clock)`` serves a
:class:`VehicleControl` until cancelled (``await endpoint.run()``); ``endpoint.ready`` is
set once its sockets are bound. Ports (:mod:`.ports`, sockets in :mod:`.transport`): by
default PX4 SITL's convention (local 14580 + i streaming to the offboard port 14540 + i,
local 18570 + i streaming to the GCS 14550; i = N - 1) and, with the ArduPilot identity,
a TCP server on 5760 + 10 i; ``bind`` alone (e.g. port 0) gives one socket for everybody.

* Identity: system ``sysid``, component 1 (MAV_COMP_ID_AUTOPILOT1), HEARTBEAT type
  MAV_TYPE_HEXAROTOR, ``autopilot="px4"`` or ``"ardupilot"`` (custom_mode encoding,
  parameter encoding, altitude references: see :mod:`.modes`, :mod:`.params_protocol`,
  :mod:`.commands`).
* Peers and framing: :mod:`.links`. Incoming messages addressed to another system
  (target_system not 0 and not ours) are ignored and counted in
  ``stats["ignored_other_sysid"]``; another component likewise
  (``stats["ignored_other_component"]``).
* Dispatch: a dict from message type to handler, merged from one module per protocol
  concern (:mod:`.commands`, :mod:`.offboard`, :mod:`.params_protocol`, :mod:`.missions`,
  :mod:`.ftp`, :mod:`.links`). A handler that raises is counted
  (``stats["handler_errors"]``) and never stops the endpoint or its heartbeat.
* Streams: :mod:`.streams` (rates in wall time, ``stream_rates`` overrides defaults by
  message name, e.g. ``{"ATTITUDE": 10.0, "ESC_STATUS": 0}``). Events from
  ``vehicle.drain_events()`` become STATUSTEXT to every peer.
* Time: only from ``clock`` (any :class:`~swarm_sitl.common.clock.Clock`; a
  ``ManualClock`` runs the endpoint in virtual time). Streams, client timeouts and
  notice intervals use its wall time (:func:`~swarm_sitl.common.clock.wall_now`); message
  timestamps carry the vehicle's swarm time; signing timestamps and TIMESYNC the system's.

Signing (optional, ``signing=SigningConfig(...)``, :mod:`.signing`): every outgoing frame
is signed; signed incoming frames are verified in :mod:`.links`; an unsigned incoming
message is acted on only if the config's :class:`~.signing.UnsignedPolicy` accepts it.
A refused one is counted (``stats["unsigned_refused"]``) and answered so the sender knows
why: COMMAND_LONG/INT with COMMAND_ACK DENIED, and (at most every few seconds) a
STATUSTEXT "unsigned ... refused: needs signing". Only a frame the policy allows makes its
sender a telemetry client (:func:`~.signing.makes_client`). SETUP_SIGNING
is never obeyed (the key is set when the vehicle starts; a key sent over the link would
be lost at restart) and gets a STATUSTEXT saying so.

ArduPilot identity, GUIDED: ArduCopter accepts GUIDED on the ground and while flying without
a target, then holds position. Here GUIDED is OFFBOARD when a setpoint stream is live and
HOLD otherwise; a HOLD entered through GUIDED (or a takeoff, which ArduCopter flies in
GUIDED) keeps showing GUIDED in HEARTBEAT until another mode is asked for or entered, so
``mode GUIDED; arm throttle; takeoff 5`` in MAVProxy behaves as against ArduCopter.

Replies to an unauthenticated source are limited to a multiple of what it sent, and
notices are rate-limited per key and overall (:mod:`.budget`).

Endpoint parameters: if the vehicle's table lacks them, the endpoint appends
``SYS_FAILURE_EN`` (INT32, default 1 — a simulator exists to test failures; PX4's default
is 0) and ``MIS_TAKEOFF_ALT`` (REAL32, default 2.5 m, PX4's default).
"""
from __future__ import annotations

import asyncio
import logging
from collections import Counter
from typing import Mapping

from swarm_sitl.common.clock import Clock, sleep_wall, wall_now
from swarm_sitl.common.frames import DEFAULT_ORIGIN, check_origin
from swarm_sitl.mavlink import (budget, commands, failure_injection, ftp, links, missions, mode_setting, modes,
                               nav_commands, offboard, params_protocol, ports, streams, transport)
from swarm_sitl.mavlink import signing as sg
from swarm_sitl.mavlink.context import Address, Sender
from swarm_sitl.common.param_table import Parameter, ParamTable
from swarm_sitl.common.vehicle_api import Severity, VehicleControl, VehicleSnapshot

log = logging.getLogger(__name__)

COMPONENT_ID = 1
DEFAULT_BASE_PORT = ports.DEFAULT_BASE
DEFAULT_GCS = ("127.0.0.1", ports.GCS_REMOTE)
NOTICE_INTERVAL_S = 5.0
MAX_EVENT_WAIT_S = 0.1
"""Events become STATUSTEXT within this many seconds even when no stream is due."""


default_bind = ports.default_bind
convention = ports.convention


def endpoint_parameters() -> list[Parameter]:
    """Parameters the endpoint needs, with the defaults it uses when the vehicle lacks them."""
    return [
        Parameter("SYS_FAILURE_EN", 1.0, 0.0, 1.0, kind="INT32",
                  description="1: accept MAV_CMD_INJECT_FAILURE (simulator default; PX4's is 0)"),
        Parameter("MIS_TAKEOFF_ALT", 2.5, 0.5, 100.0,
                  description="takeoff height above home, m, when NAV_TAKEOFF altitude is NaN"),
    ]


class MavlinkEndpoint:
    """One vehicle's MAVLink 2 UDP endpoint (see the module docstring)."""

    def __init__(self, vehicle: VehicleControl, params: ParamTable, *, sysid: int,
                 bind: Address | None = None, gcs: Address | None = DEFAULT_GCS, clock: Clock,
                 gcs_bind: Address | None = None, offboard_peer: Address | None = None,
                 tcp_bind: Address | None = None, local_frame: str = "home",
                 autopilot: str = modes.PX4, origin: tuple[float, float, float] = DEFAULT_ORIGIN,
                 stream_rates: Mapping[str, float] | None = None,
                 client_timeout_s: float = links.CLIENT_TIMEOUT_S,
                 signing: sg.SigningConfig | None = None) -> None:
        from swarm_sitl.mavlink import dialect   # generated on first use (see .generation)

        if not (isinstance(sysid, int) and 1 <= sysid <= 255):
            raise ValueError(f"sysid must be an integer 1..255, got {sysid!r}")
        origin = check_origin(origin)              # ValueError naming what is wrong
        self.dialect = dialect
        self.vehicle = vehicle
        self.params = params
        self.sysid = sysid
        self.compid = COMPONENT_ID
        self.autopilot = modes.check_autopilot(autopilot)
        self.origin = origin
        if bind is None:
            conv = ports.convention(sysid, autopilot=self.autopilot)
            bind, gcs_bind, offboard_peer, tcp_bind = (conv[k] for k in ("bind", "gcs_bind", "offboard_peer", "tcp_bind"))
        self.bind, self.gcs_bind, self.tcp_bind = bind, gcs_bind, tcp_bind
        self.gcs = gcs
        self.clock = clock
        self.ready = asyncio.Event()
        self.stats: Counter = Counter(rx=0, tx=0, bad_frames=0, ignored_other_sysid=0)
        self.signing = signing
        # signing timestamps stay on the system's UNIX time (links.Link's default): the
        # spec defines them as wall time since 2015-01-01 UTC, shared with other systems
        self.link = links.Link(dialect, sysid, self.compid, gcs, self.stats, client_timeout_s, signing=signing)
        self.link.offboard = offboard_peer
        if local_frame not in ("home", "swarm"):
            raise ValueError(f"local_frame must be 'home' or 'swarm', got {local_frame!r}")
        self.stream_context = streams.StreamContext(dialect, self.autopilot, self.origin, local_frame=local_frame)
        self._streams = streams.default_streams(dialect)
        self._on_request = {**{m: s.builder for m, s in self._streams.items()},
                            **streams.on_request_builders(dialect)}
        rates = {m: s.default_hz for m, s in self._streams.items()}
        by_name = {s.name: m for m, s in self._streams.items()}
        for name, hz in (stream_rates or {}).items():
            if name not in by_name:
                raise ValueError(f"stream_rates: unknown stream {name!r} (known: {', '.join(by_name)})")
            rates[by_name[name]] = float(hz)
        self.schedule = streams.StreamSchedule(rates)
        self.command_handlers = {**commands.handlers(dialect), **missions.command_handlers(dialect),
                                 **nav_commands.command_handlers(dialect)}
        self._handlers = {}
        for module in (commands, offboard, params_protocol, missions, ftp, links, mode_setting, nav_commands):
            self._handlers.update(module.HANDLERS)
        self._handlers = failure_injection.gated({**self._handlers, "SETUP_SIGNING": self._on_setup_signing})
        if self.autopilot == modes.ARDUPILOT:
            self.command_handlers = {**self.command_handlers,
                                     **mode_setting.ardupilot_command_handlers(dialect)}
        for p in endpoint_parameters():
            if p.name not in params:
                params.add(p)
        self._transport: transport.Transport | None = None
        self._tasks: set[asyncio.Task] = set()
        self.budget = budget.ReplyBudget()
        self._notices = budget.NoticeLimiter(NOTICE_INTERVAL_S)
        self._last_snapshot: VehicleSnapshot | None = None
        self._statustext_id = 0
        self._commanded = False
        self._last_heartbeat_state: tuple | None = None

    # ---- lifecycle -------------------------------------------------------------------
    @property
    def address(self) -> Address:
        """The bound primary (host, port) (useful with port 0)."""
        if self._transport is None or not self._transport.udp:
            return self.bind
        return self._transport.sockname(0)

    @property
    def addresses(self) -> dict:
        """Every bound local address: ``udp`` (primary first), ``tcp`` (or None)."""
        t = self._transport
        if t is None:
            return {"udp": [self.bind] + ([self.gcs_bind] if self.gcs_bind else []), "tcp": self.tcp_bind}
        return {"udp": [t.sockname(k) for k in range(len(t.udp))], "tcp": t.tcp_address}

    async def run(self, *, streams: bool = True) -> None:
        """Bind, signal ``ready``, stream and serve until cancelled. ``streams=False``: the
        owner sends the streams by calling :meth:`stream_tick` (one wake-up shared with its
        own loop, ``vehicles.process``)."""
        tr = transport.Transport(self._on_datagram, self.stats)
        await tr.open([self.bind] + ([self.gcs_bind] if self.gcs_bind else []), self.tcp_bind,
                      who=f"MAVLink endpoint of sysid {self.sysid}")
        tr.assign(self.link.offboard, 0)
        tr.assign(self.gcs, 1)
        self._transport = tr
        try:
            self.ready.set()
            await (self._stream_loop() if streams else asyncio.get_running_loop().create_future())
        finally:
            for task in list(self._tasks):
                task.cancel()
            tr.close()
            self._transport = None

    # ---- EndpointContext -------------------------------------------------------------
    def now_wall(self) -> float:
        """The clock's wall time (streams, client timeouts and notices are paced in it)."""
        return wall_now(self.clock)

    def stream_builders(self) -> dict:
        return {m: s.builder for m, s in self._streams.items()}

    def reply(self, sender: Sender, msg) -> bool:
        return self._reply_frames(sender, [self.link.encode(msg)])

    def _reply_frames(self, sender: Sender, frames: list[bytes]) -> bool:
        size = sum(map(len, frames))
        if not sender.authenticated and not self.budget.spend(sender.address, size):
            self.stats["throttled_replies"] += 1
            self.stats["throttled_bytes"] += size
            return False
        self._send_frames(frames, [sender.address])
        return True

    def broadcast(self, msg) -> None:
        self._send_frames([self.link.encode(msg)], self.link.destinations(self.now_wall()))

    def notice(self, severity: Severity, text: str, key: str | None = None) -> None:
        if not self._notices.allow(key, self.now_wall()):
            self.stats["notices_suppressed"] += 1
            return
        frames = [self.link.encode(m) for m in self._statustext(severity, text)]
        self._send_frames(frames, self.link.destinations(self.now_wall()))

    def count(self, key: str, n: int = 1) -> None:
        self.stats[key] += n

    def send_message_now(self, msgid: int, sender: Sender) -> bool:
        builder = self._on_request.get(msgid)
        if builder is None:
            return False
        snap = self.snapshot()
        if snap is None:
            return False
        messages = builder(self.stream_context, snap)
        if not messages:
            return False
        self._reply_frames(sender, [self.link.encode(m) for m in messages])
        return True

    def spawn(self, coro) -> None:
        task = asyncio.get_running_loop().create_task(self._guarded(coro))
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    # ---- internals -------------------------------------------------------------------
    async def _guarded(self, coro) -> None:
        try:
            await coro
        except asyncio.CancelledError:
            raise
        except Exception:
            self.stats["handler_errors"] += 1
            log.exception("mavlink background task failed")

    def _statustext(self, severity: Severity, text: str) -> list:
        self._statustext_id, messages = streams.statustext(self.dialect, severity, text, self._statustext_id)
        return messages

    def _send_frames(self, frames: list[bytes], destinations: list[Address]) -> None:
        if self._transport is None or not frames:
            return
        datagrams = links.Link.batch(frames)
        for address in destinations:
            self._transport.send(datagrams, address)
            self.stats["tx"] += len(frames)

    def snapshot(self) -> VehicleSnapshot | None:
        """The vehicle's snapshot now, or the last good one if that call fails."""
        try:
            self._last_snapshot = self.vehicle.snapshot()
        except Exception:
            self.stats["snapshot_errors"] += 1
            log.exception("vehicle.snapshot() failed; streaming the last good snapshot")
        return self._last_snapshot

    async def _stream_loop(self) -> None:
        while True:
            await sleep_wall(self.clock, self.stream_tick())

    def stream_tick(self) -> float:
        """Send the streams due now and the events; returns the wall seconds (of the clock)
        until something is due (at most MAX_EVENT_WAIT_S)."""
        now = self.now_wall()
        try:
            self._stream_once(now)
        except Exception:
            self.stats["stream_errors"] += 1
            log.exception("mavlink stream tick failed")
        return min(MAX_EVENT_WAIT_S, self.schedule.next_due(now) - self.now_wall())

    def _stream_once(self, now: float) -> None:
        snap = self.snapshot()          # one per stream tick: the mission poll's and every stream's
        missions.poll(self, now, snap)
        frames: list[bytes] = []
        due = self.schedule.due(now)
        if self._commanded:
            # a command or setpoint may have changed mode/armed: show it at once (within
            # MAX_EVENT_WAIT_S), not at the next 1 Hz heartbeat
            self._commanded = False
            hb = self.dialect.MAVLINK_MSG_ID_HEARTBEAT
            if (snap is not None and hb not in due and self.schedule.interval_s(hb) is not None
                    and (snap.mode, snap.armed) != self._last_heartbeat_state):
                due.append(hb)
        if due:
            if snap is not None:
                if self.dialect.MAVLINK_MSG_ID_HEARTBEAT in due:
                    self._last_heartbeat_state = (snap.mode, snap.armed)
                for msgid in due:
                    try:
                        messages = self._streams[msgid].builder(self.stream_context, snap)
                        frames.extend(self.link.encode(m) for m in messages)
                    except Exception:
                        self.stats["stream_errors"] += 1
                        log.exception("building %s failed", self._streams[msgid].name)
        try:
            events = self.vehicle.drain_events()
        except Exception:
            self.stats["event_errors"] += 1
            events = []
        for event in events:
            frames.extend(self.link.encode(m) for m in self._statustext(event.severity, event.text))
        if frames:
            self._send_frames(frames, self.link.destinations(now))

    def _on_datagram(self, data: bytes, address: Address) -> None:
        self.stats["rx_datagrams"] += 1
        self.budget.earn(address, len(data), self.now_wall())
        bad_before = self.stats["signing_bad_signature"]
        messages = self.link.decode(data)
        if self.stats["signing_bad_signature"] > bad_before:
            self.notice(Severity.WARNING, "bad MAVLink signature: sender has another key",
                        key="bad signature")
        for msg in messages:
            self.stats["rx"] += 1
            kind = msg.get_type()
            if sg.makes_client(self.signing, kind, msg._swarm_signed):
                if kind == "HEARTBEAT" and address not in self.link.clients:
                    self._greet(address)
                self.link.heard(address, self.now_wall())
            target = getattr(msg, "target_system", 0)
            if target not in (0, self.sysid):
                self.stats["ignored_other_sysid"] += 1
                continue
            component = getattr(msg, "target_component", 0)
            if component not in (0, self.compid):
                self.stats["ignored_other_component"] += 1
                continue
            handler = self._handlers.get(kind)
            if handler is None:
                self.stats["unhandled"] += 1
                continue
            sender = Sender(address, msg.get_srcSystem(), msg.get_srcComponent(),
                            authenticated=self.signing is not None and msg._swarm_signed)
            if self.signing is not None and not msg._swarm_signed and not self._unsigned_ok(msg, sender):
                continue
            self._commanded = True
            try:
                handler(self, msg, sender)
            except Exception:
                self.stats["handler_errors"] += 1
                log.exception("handling %s failed", msg.get_type())

    def _greet(self, address: Address) -> None:
        """A new client's first HEARTBEAT is answered with ours at once: ground stations
        detect the vehicle without waiting up to a second for the 1 Hz stream."""
        snap = self.snapshot()
        if snap is None or self.schedule.interval_s(self.dialect.MAVLINK_MSG_ID_HEARTBEAT) is None:
            return
        frames = [self.link.encode(m) for m in streams.heartbeat(self.stream_context, snap)]
        if self._reply_frames(Sender(address, 0, 0), frames):
            self.stats["clients_greeted"] += 1

    def _unsigned_ok(self, msg, sender: Sender) -> bool:
        """Apply the unsigned policy to an unsigned message; answer a refusal."""
        kind = msg.get_type()
        command = msg.command if kind in sg.COMMAND_MESSAGES else None
        if sg.unsigned_accepted(self.signing.unsigned, kind, command):
            self.stats["unsigned_accepted"] += 1
            return True
        self.stats["unsigned_refused"] += 1
        what = kind if command is None else f"{kind} {command}"
        if command is not None:
            self.reply(sender, self.dialect.MAVLink_command_ack_message(
                command, self.dialect.MAV_RESULT_DENIED, 0, 0, sender.sysid, sender.compid))
        # short: "unsigned COMMAND_LONG 400 refused: needs signing" fits one STATUSTEXT (50)
        self.notice(Severity.WARNING, f"unsigned {what} refused: needs signing",
                    key=f"unsigned {what}")
        return False

    def _on_setup_signing(self, ctx, msg, sender: Sender) -> None:
        """SETUP_SIGNING is not obeyed: keys are set at start (--signing-key / env)."""
        self.stats["setup_signing_ignored"] += 1
        self.notice(Severity.WARNING, "SETUP_SIGNING ignored: the signing key is set when the vehicle "
                    "starts (swarm-vehicle --signing-key FILE or --signing-passphrase-env VAR)",
                    key="setup_signing")
