"""Ground-station decoding cost: GroundLink.feed (parse + vehicle table + sequence
accounting, and signature verification when the link has a key) on a stream of
LOCAL_POSITION_NED / ESC_INFO frames.

    python benchmarks/bench_gcs.py [--frames 2000] [--reps 5] [--signing none|signed|unsigned]

``--signing``: ``none`` (default) a link without a key and unsigned frames; ``signed`` a
link with a key verifying signed frames; ``unsigned`` a link with a key receiving unsigned
frames (accepted and counted). Every frame is fresh (no replayed timestamps).

Prints messages/s and microseconds per message (figures in benchmarks/notes/gcs.md).
"""
from __future__ import annotations

import argparse
import time

from gcs.dialect import mavlink
from gcs.link import GroundLink
from swarm_sitl.mavlink import signing

KEY = signing.key_from_passphrase("bench-gcs")


def frames(count: int, signed: bool = False) -> list[bytes]:
    m = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    if signed:
        signing.Signer(signing.SigningConfig(KEY)).attach(m)
    out = []
    for k in range(count):
        msg = (m.local_position_ned_encode(k, 1, 2, -3, 0, 0, 0) if k % 2 else
               m.esc_info_encode(0, k, k, 6, 1, 15, [0] * 4, [0] * 4, [0] * 4))
        out.append(msg.pack(m))
        m.seq = (m.seq + 1) % 256
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=2000)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--signing", choices=("none", "signed", "unsigned"), default="none")
    args = ap.parse_args()
    data = frames(args.frames * args.reps, signed=args.signing == "signed")
    config = None if args.signing == "none" else signing.SigningConfig(KEY)
    with GroundLink(("127.0.0.1", 0), heartbeat_period_s=0, signing=config) as link:
        t0 = time.perf_counter()
        for f in data:
            link.feed(f, ("127.0.0.1", 1))
        dt = time.perf_counter() - t0
        summary = link.signing_summary()
    n = len(data)
    print(f"{n / dt:.0f} messages/s decoded into the vehicle table ({dt / n * 1e6:.1f} us each), "
          f"signing {args.signing}" + (f": {summary}" if summary else ""))


if __name__ == "__main__":
    main()
