"""Who may join the neighbour bus and what each may publish (docs/architecture.md, "Bus
authentication and access control").

Zenoh's own machinery, nothing home-made:

- authentication: Zenoh's user/password authenticator (``transport.auth.usrpwd``). The
  router holds a dictionary file, one ``user:password`` line per member; every client
  presents one ``user:password``. The password never crosses the link (the authenticator
  answers a nonce with an HMAC of it), but the traffic after the handshake is not
  encrypted (see README, "Security model").
- authorisation: Zenoh's access control (``access_control``: rules, subjects by username,
  policies), default deny. Roles come from the username: ``vehicle-<N>`` may publish
  (``put``) only under ``swarm/<name>/vehicle/<N>/**`` and declare only the liveliness
  token ``swarm/<name>/alive/<N>``; the ground station's ``gcs`` may also put the live
  network control ``swarm/<name>/control/**`` (``swarm-gcs network``,
  :mod:`swarm_sitl.bus.network_control`); every other user of the dictionary (the
  launcher's ``observer``, a ``reader`` for other tools) may only subscribe. Everyone may read the
  whole swarm; nobody may touch keys outside ``swarm/<name>/``.

Files: a client's credentials file is the single line ``user:password`` (the same form as a
dictionary line); files are written with mode 0600 in a 0700 directory. Passwords are 256
random bits (``secrets.token_urlsafe(32)``), fresh for every ``swarm-sitl up``.

Also runnable, for docker compose secrets (``docker-compose.yml``)::

    python -m swarm_sitl.bus.credentials DIR --vehicles 6 [--readers observer,reader] [--force]
"""
from __future__ import annotations

import argparse
import os
import re
import secrets
import shutil
import sys
from dataclasses import dataclass, field
from pathlib import Path

from swarm_sitl.common import argtypes

VEHICLE_PREFIX = "vehicle-"
GCS_USER = "gcs"            # may also put the live network control
DEFAULT_READERS = ("observer", "reader", GCS_USER)
USERS_FILE = "bus-users"
_USER = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")
_PASSWORD = re.compile(r"^[!-9;-~]{16,256}$")       # printable ASCII, no ':' nor space
_VEHICLE = re.compile(r"^vehicle-([1-9][0-9]{0,2})$")
MAX_LINE = 512


class CredentialsError(ValueError):
    """A bad credentials file, variable or dictionary; the message names it, never a secret."""


def vehicle_user(sysid: int) -> str:
    """The username of vehicle ``sysid`` (its role: it may publish as ``sysid`` only)."""
    if isinstance(sysid, bool) or not isinstance(sysid, int) or not 1 <= sysid <= 255:
        raise CredentialsError(f"sysid {sysid!r}: expected 1..255")
    return f"{VEHICLE_PREFIX}{sysid}"


def user_sysid(user: str) -> int | None:
    """The sysid a username may publish as, or None for a read-only user."""
    match = _VEHICLE.match(user)
    if match and 1 <= int(match.group(1)) <= 255:
        return int(match.group(1))
    return None


@dataclass(frozen=True)
class ClientAuth:
    """One client's Zenoh user/password (the password never appears in its repr)."""

    user: str
    password: str = field(repr=False)

    @classmethod
    def parse(cls, text: str, source: str) -> "ClientAuth":
        """``user:password`` (surrounding whitespace ignored); ``source`` names the file or
        variable in errors."""
        lines = [l.strip() for l in text.splitlines() if l.strip()]
        if len(lines) != 1:
            raise CredentialsError(f"{source}: expected one line 'user:password', found {len(lines)}")
        user, sep, password = lines[0].partition(":")
        if not sep or not _USER.match(user):
            raise CredentialsError(f"{source}: expected 'user:password' with a user of 1..64 "
                                   "letters, digits, '_', '.' or '-'")
        if not _PASSWORD.match(password):
            raise CredentialsError(f"{source}: the password must be 16..256 printable ASCII "
                                   "characters without ':' or spaces")
        return cls(user, password)

    @classmethod
    def from_file(cls, path: str | os.PathLike) -> "ClientAuth":
        try:
            with open(path, "rb") as f:
                raw = f.read(MAX_LINE + 1)
        except OSError as exc:
            raise CredentialsError(f"bus credentials file {path}: {exc.strerror or exc}") from None
        if len(raw) > MAX_LINE:
            raise CredentialsError(f"bus credentials file {path}: longer than {MAX_LINE} bytes")
        return cls.parse(raw.decode("ascii", errors="replace"), f"bus credentials file {path}")

    @classmethod
    def from_env(cls, variable: str, environ: dict | None = None) -> "ClientAuth":
        value = (os.environ if environ is None else environ).get(variable)
        if value is None:
            raise CredentialsError(f"bus credentials variable {variable}: not set")
        return cls.parse(value, f"bus credentials variable {variable}")

    def line(self) -> str:
        return f"{self.user}:{self.password}\n"


def read_usernames(dictionary_file: str | os.PathLike) -> list[str]:
    """The users of a router's dictionary file, checked line by line (passwords not kept)."""
    try:
        text = Path(dictionary_file).read_text(encoding="ascii", errors="replace")
    except OSError as exc:
        raise CredentialsError(f"bus users file {dictionary_file}: {exc.strerror or exc}") from None
    users = []
    for number, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        try:
            users.append(ClientAuth.parse(line, "").user)
        except CredentialsError as exc:
            raise CredentialsError(f"bus users file {dictionary_file}, line {number}"
                                   f"{str(exc)}") from None
    if not users:
        raise CredentialsError(f"bus users file {dictionary_file}: no 'user:password' line")
    if len(set(users)) != len(users):
        raise CredentialsError(f"bus users file {dictionary_file}: a user appears twice")
    return users


def access_control(swarm: str, users: list[str]) -> dict:
    """Zenoh ``access_control`` config for swarm ``swarm`` (default deny; see module doc)."""
    root = f"swarm/{swarm}"
    rules = [
        {"id": "read", "permission": "allow", "flows": ["ingress"],
         "messages": ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"],
         "key_exprs": [f"{root}/**"]},
        # What the router sends a member: samples, tokens, and the subscriptions that tell
        # a publisher someone listens (writer-side filtering).
        {"id": "deliver", "permission": "allow", "flows": ["egress"],
         "messages": ["put", "liveliness_token", "declare_subscriber"],
         "key_exprs": [f"{root}/**"]},
    ]
    subjects = [{"id": "members", "usernames": list(users)}]
    policies = [{"id": "members", "rules": ["read", "deliver"], "subjects": ["members"]}]
    if GCS_USER in users:
        rules.append({"id": "control", "permission": "allow", "flows": ["ingress"],
                      "messages": ["put"], "key_exprs": [f"{root}/control/**"]})
        subjects.append({"id": GCS_USER, "usernames": [GCS_USER]})
        policies.append({"id": GCS_USER, "rules": ["control"], "subjects": [GCS_USER]})
    for user in users:
        sysid = user_sysid(user)
        if sysid is None:
            continue
        rules.append({"id": f"publish-{sysid}", "permission": "allow", "flows": ["ingress"],
                      "messages": ["put"], "key_exprs": [f"{root}/vehicle/{sysid}/**"]})
        rules.append({"id": f"token-{sysid}", "permission": "allow", "flows": ["ingress"],
                      "messages": ["liveliness_token"], "key_exprs": [f"{root}/alive/{sysid}"]})
        subjects.append({"id": user, "usernames": [user]})
        policies.append({"id": user, "rules": [f"publish-{sysid}", f"token-{sysid}"],
                         "subjects": [user]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def _write_private(path: Path, text: str, *, replace: bool) -> None:
    flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if replace else os.O_EXCL)
    fd = os.open(path, flags, 0o600)
    try:
        os.fchmod(fd, 0o600)
        os.write(fd, text.encode("ascii"))
    finally:
        os.close(fd)


@dataclass
class SwarmCredentials:
    """Fresh credentials of one swarm: the router's dictionary and one file per client."""

    directory: Path
    users_file: Path
    vehicles: dict[int, Path]
    readers: dict[str, Path]

    @classmethod
    def create(cls, directory: str | os.PathLike, sysids, readers=DEFAULT_READERS, *,
               replace: bool = False) -> "SwarmCredentials":
        """Write ``bus-users`` (the router's) and ``<user>.cred`` for every vehicle of
        ``sysids`` and every reader into ``directory`` (made 0700; files 0600)."""
        directory, sysids = Path(directory), list(sysids)
        directory.mkdir(mode=0o700, parents=True, exist_ok=True)
        os.chmod(directory, 0o700)
        clients = [vehicle_user(s) for s in sysids] + [str(r) for r in readers]
        for reader in readers:
            if not _USER.match(reader) or user_sysid(reader) is not None:
                raise CredentialsError(f"reader name {reader!r}: use letters, digits, '_ . -' "
                                       f"and not the form {VEHICLE_PREFIX}N")
        if len(set(clients)) != len(clients):
            raise CredentialsError("a vehicle or reader appears twice")
        auths = [ClientAuth(user, secrets.token_urlsafe(32)) for user in clients]
        try:
            files = {}
            for auth in auths:
                files[auth.user] = directory / f"{auth.user}.cred"
                _write_private(files[auth.user], auth.line(), replace=replace)
            users_file = directory / USERS_FILE
            _write_private(users_file, "".join(a.line() for a in auths), replace=replace)
        except FileExistsError as exc:
            raise CredentialsError(f"{exc.filename} exists: remove it, pick another directory "
                                   "or pass --force") from None
        return cls(directory, users_file,
                   {s: files[vehicle_user(s)] for s in sysids}, {r: files[r] for r in readers})

    def remove(self) -> None:
        """Delete the directory and every file in it (never raises)."""
        shutil.rmtree(self.directory, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m swarm_sitl.bus.credentials",
        description="Write fresh bus credentials (router dictionary + one file per client), "
                    "e.g. for docker compose secrets.")
    parser.add_argument("directory", help="where to write them (created 0700; files 0600)")
    parser.add_argument("--vehicles", type=argtypes.sysid, default=6, metavar="N",
                        help="vehicles 1..N get vehicle-I.cred (default 6)")
    parser.add_argument("--readers", default=",".join(DEFAULT_READERS),
                        help="comma-separated read-only users (default %(default)s)")
    parser.add_argument("--force", action="store_true", help="replace existing files")
    args = parser.parse_args(argv)
    readers = [r for r in args.readers.split(",") if r]
    try:
        made = SwarmCredentials.create(args.directory, range(1, args.vehicles + 1), readers,
                                       replace=args.force)
    except (CredentialsError, OSError) as exc:
        print(f"swarm_sitl.bus.credentials: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {made.users_file} and {len(made.vehicles) + len(made.readers)} client files "
          f"in {made.directory}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
