"""The supervised Zenoh client session under :class:`~swarm_sitl.bus.NeighbourBus`.

``zenoh.open`` can block (a TCP connect to an unreachable router waits for its timeout), so
a supervisor thread opens the session, retrying with exponential backoff (wall seconds:
``RETRY_INITIAL_S`` doubling up to ``RETRY_MAX_S``), has the owner declare everything on
it (:meth:`SupervisedSession._declare`), then re-reads every ``LINK_POLL_S`` whether a
router is connected. Publishing never blocks (congestion control "drop"); a put while not
connected is dropped and counted (``stats["unsent"]``).
"""
from __future__ import annotations

import logging
import threading

import zenoh

from .intake import limit_receive
from .config import session_config

log = logging.getLogger(__name__)

RETRY_INITIAL_S = 0.2    # first backoff after a failed zenoh.open (wall seconds)
RETRY_MAX_S = 2.0        # backoff cap (wall seconds)
LINK_POLL_S = 0.25       # how often the supervisor re-reads whether a router is connected


class SupervisedSession:
    """Owns ``self._declared`` (whatever ``_declare(session)`` returns, with ``.session``).

    The owner sets ``_config_kwargs`` (None: no router), ``_retry``, ``stats`` (with
    ``published``, ``unsent``, ``publish_errors``, ``connect_attempts``,
    ``connect_failures``, ``last_error``), ``router``, and a name for the thread.
    """

    _declared = None

    def _init_session(self, config_kwargs: dict | None, retry: tuple[float, float]) -> None:
        self._config_kwargs = config_kwargs
        self._retry = retry
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._declared = None
        self._router_linked = False

    def _start_supervisor(self, name: str) -> None:
        if self._config_kwargs is not None:
            self._thread = threading.Thread(target=self._supervise, daemon=True, name=name)
            self._thread.start()

    def _declare(self, session: zenoh.Session):          # pragma: no cover - overridden
        raise NotImplementedError

    def close(self) -> None:
        """Stop retrying and close the session (idempotent, never raises)."""
        self._stop.set()
        with self._lock:
            declared, self._declared = self._declared, None
            self._router_linked = False
        if declared is not None:
            close_quietly(declared.session)

    @property
    def connected(self) -> bool:
        """True while a session is open and linked to a router."""
        return self._declared is not None and self._router_linked

    def _put(self, which: str, payload: bytes, publisher=None) -> bool:
        """Put on ``declared.<which>`` (or on ``publisher``, one of the declared ones)."""
        declared = self._declared
        if declared is None:
            self.stats["unsent"] += 1
            return False
        try:
            (publisher or getattr(declared, which)).put(payload)
        except Exception as exc:                        # session closing under us
            self.stats["publish_errors"] += 1
            self.stats["last_error"] = f"publish: {exc}"
            return False
        self.stats["published"] += 1
        return True

    def _supervise(self) -> None:
        """Supervisor thread: open (with backoff), declare, then watch the router link."""
        backoff = self._retry[0]
        while not self._stop.is_set():
            self.stats["connect_attempts"] += 1
            session = None
            try:
                session = zenoh.open(limit_receive(session_config("client", **self._config_kwargs)))
                declared = self._declare(session)
            except Exception as exc:
                if session is not None:
                    close_quietly(session)
                self.stats["connect_failures"] += 1
                self.stats["last_error"] = f"connect {self.router}: {exc}".splitlines()[0]
                self._stop.wait(backoff)
                backoff = min(2.0 * backoff, self._retry[1])
                continue
            with self._lock:
                if self._stop.is_set():
                    close_quietly(session)
                    return
                self._declared = declared
                self._router_linked = True
            break
        while not self._stop.wait(LINK_POLL_S):
            declared = self._declared
            if declared is None:
                return
            try:
                linked = any(True for _ in declared.session.info.routers_zid())
            except Exception:
                linked = False
            self._router_linked = linked


def close_quietly(session: zenoh.Session) -> None:
    try:
        session.close()
    except Exception as exc:                             # already closed
        log.debug("session close: %s", exc)


def undeclare_quietly(entity: object) -> None:
    try:
        entity.undeclare()
    except Exception as exc:
        log.debug("undeclare: %s", exc)
