"""Framing under bad bytes: pymavlink's own parser against rov_hil.link.frame_codec.FrameParser.

    python bench/bench_parser.py [--rounds 200] [--megabytes 1] [--no-results]

1. The reliability issue's stream: `rounds` times garbage (1-40 random bytes) + HEARTBEAT +
   an ATTITUDE with one flipped bit + a truncated ATTITUDE + an intact ATTITUDE, fed in
   64-byte chunks (a serial read's size) to
   - pymavlink 2.4's `MAVLink.parse_buffer` with robust_parsing (what mavutil uses), and
   - our FrameParser (which rescans from the byte after a false start, never passes on a
     frame whose CRC it could not check, and counts what it drops).
   Figures: heartbeats kept, intact ATTITUDE kept, corrupted frames and garbage passed on
   as messages (UNKNOWN_*, or a corrupted ATTITUDE).
2. One megabyte of ATTITUDE frames with bit errors at a rate of 1e-3 and random garbage
   between them: intact frames kept, and parse speed.
3. Signing: a forged frame with a huge timestamp, then the real sender's signed frame.
   pymavlink's check_signature records the timestamp before checking the signature, so the
   real frame is refused; ours checks first.

This script (a benchmark) may import pymavlink; the project's code does so only in
rov_hil/link/frame_codec.py. Appends a section to bench/RESULTS.md unless --no-results.
"""

from __future__ import annotations

import argparse
import datetime
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from _results import append_results, machine  # noqa: E402  (bench/ is the script's folder)
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from rov_hil.link.frame_codec import Codec, FrameParser  # noqa: E402
from rov_hil.link.fuzz_streams import ber_stream, rounds_stream  # noqa: E402
from rov_hil.telemetry import Attitude, CommandLong, Heartbeat  # noqa: E402

CHUNK = 64


def run_pymavlink(data: bytes) -> dict:
    mav = mavlink2.MAVLink(None)
    mav.robust_parsing = True
    msgs = []
    t0 = time.perf_counter()
    for k in range(0, len(data), CHUNK):
        msgs += mav.parse_buffer(data[k : k + CHUNK]) or []
    dt = time.perf_counter() - t0
    out = {"heartbeats": 0, "attitude_ids": [], "unknown": 0, "bad_data": 0, "s": dt}
    for m in msgs:
        t = m.get_type()
        if t == "HEARTBEAT":
            out["heartbeats"] += 1
        elif t == "ATTITUDE":
            out["attitude_ids"].append(m.time_boot_ms)
        elif t.startswith("UNKNOWN"):
            out["unknown"] += 1
        elif t == "BAD_DATA":
            out["bad_data"] += 1
    return out


def run_ours(data: bytes) -> dict:
    parser = FrameParser()
    frames = []
    t0 = time.perf_counter()
    for k in range(0, len(data), CHUNK):
        frames += parser.feed(data[k : k + CHUNK])
    dt = time.perf_counter() - t0
    out = {"heartbeats": 0, "attitude_ids": [], "unknown": 0, "bad_data": 0, "s": dt, "stats": parser.stats}
    for f in frames:
        r = f.record
        if isinstance(r, Heartbeat):
            out["heartbeats"] += 1
        elif isinstance(r, Attitude):
            out["attitude_ids"].append(r.time_boot_ms)
        elif type(r).__name__ == "OtherMessage" and r.name.startswith("UNKNOWN"):
            out["unknown"] += 1
    return out


def rounds_figures(res: dict, n: int) -> dict:
    ids = res["attitude_ids"]
    return {"heartbeats": res["heartbeats"], "intact": len(set(ids) & set(range(n))),
            "corrupted_passed": sum(10_000 <= i < 20_000 for i in ids), "unknown": res["unknown"],
            "bad_data": res["bad_data"]}


def signing_lockout() -> dict:
    """Forged frame (wrong key, timestamp near 2^48), then the real one: accepted?"""
    key, wrong = bytes(range(32)), bytes(range(1, 33))
    real = Codec(255, 190)
    real.enable_signing(key)
    forger = Codec(255, 190)
    forger.enable_signing(wrong)
    forger.mav.signing.timestamp = 2**48 - 100
    arm = CommandLong(400, (1.0,) + (0.0,) * 6, 1, 1)
    forged, genuine = forger.encode(arm), real.encode(arm)
    # pymavlink's own: a receiver with the key, unsigned not allowed.
    theirs = mavlink2.MAVLink(None)
    theirs.signing.secret_key = key
    theirs.signing.timestamp = real.mav.signing.timestamp
    theirs.robust_parsing = True
    got_theirs = [m.get_type() for m in (theirs.parse_buffer(forged + genuine) or [])]
    ours = Codec(1, 1)
    ours.enable_signing(key)
    got_ours = [type(f.record).__name__ for f in FrameParser(ours).feed(forged + genuine)]
    return {"pymavlink_accepts_real": "COMMAND_LONG" in got_theirs, "ours_accepts_real": got_ours == ["CommandLong"]}


def report(n: int, theirs: dict, ours: dict, mb: float, ber: dict, sig: dict) -> str:
    from importlib.metadata import version

    today = datetime.date.today().isoformat()
    lines = [f"\n## Framing under bad bytes: pymavlink vs FrameParser (`python bench/bench_parser.py`), {today}",
             f"Machine: {machine()}; pymavlink {version('pymavlink')}. Stream 1: {n} rounds of garbage (1-40 B) + "
             "HEARTBEAT + ATTITUDE with one flipped bit + truncated ATTITUDE + intact ATTITUDE, in 64-byte reads. "
             f"Stream 2: {mb:g} MB of ATTITUDE with bit errors at 1e-3 and garbage between frames.", "",
             "| figure | pymavlink parse_buffer (robust_parsing) | FrameParser | bar |", "|---|---|---|---|",
             f"| heartbeats kept (of {n}) | {theirs['heartbeats']} | {ours['heartbeats']} | >= 99 % |",
             f"| intact ATTITUDE kept (of {n}) | {theirs['intact']} | {ours['intact']} | >= 99 % |",
             f"| corrupted frames passed on | {theirs['corrupted_passed']} | {ours['corrupted_passed']} | 0 |",
             f"| garbage passed on as UNKNOWN_* | {theirs['unknown']} | {ours['unknown']} | 0 |",
             f"| BAD_DATA messages handed to the caller | {theirs['bad_data']} | 0 (counted: "
             f"{ours['stats'].bad_bytes} bad bytes, {ours['stats'].crc_errors} CRC, "
             f"{ours['stats'].unknown_ids} unknown-id frames) | |",
             f"| {mb:g} MB at BER 1e-3: intact frames kept (of {ber['clean']}) | {ber['theirs_kept']} "
             f"({100 * ber['theirs_kept'] / ber['clean']:.2f} %) | {ber['ours_kept']} "
             f"({100 * ber['ours_kept'] / ber['clean']:.2f} %) | >= 99 % |",
             f"| parse speed on that stream | {ber['theirs_mb_s']:.2f} MB/s | {ber['ours_mb_s']:.2f} MB/s | |",
             f"| signing: real frame after a forged one with a huge timestamp | "
             f"{'accepted' if sig['pymavlink_accepts_real'] else 'REFUSED (locked out)'} | "
             f"{'accepted' if sig['ours_accepts_real'] else 'REFUSED'} | accepted |",
             "",
             "Why pymavlink loses frames: after a false start (a 0xFD inside garbage) it trusts the bogus "
             "length and swallows the bytes after it, good frames included; frames with an id it does not "
             "know skip the CRC check and come out as UNKNOWN_*. FrameParser rescans from the byte after a "
             "false start, looks ahead for a complete CRC-valid frame before waiting on a long bogus length, "
             "and drops (and counts) every frame it cannot check."]
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=200)
    ap.add_argument("--megabytes", type=float, default=1.0)
    ap.add_argument("--no-results", action="store_true", help="print only, do not append to bench/RESULTS.md")
    args = ap.parse_args()
    data = rounds_stream(args.rounds)
    theirs_raw, ours_raw = run_pymavlink(data), run_ours(data)
    theirs, ours = rounds_figures(theirs_raw, args.rounds), rounds_figures(ours_raw, args.rounds)
    ours["stats"] = ours_raw["stats"]
    stream, clean, sent = ber_stream(args.megabytes)
    t_ber, o_ber = run_pymavlink(stream), run_ours(stream)
    ber = {"clean": len(clean), "theirs_kept": len(set(t_ber["attitude_ids"]) & clean),
           "ours_kept": len(set(o_ber["attitude_ids"]) & clean),
           "theirs_mb_s": len(stream) / 1e6 / t_ber["s"], "ours_mb_s": len(stream) / 1e6 / o_ber["s"]}
    sig = signing_lockout()
    print("rounds:", {"pymavlink": theirs, "ours": {k: v for k, v in ours.items() if k != "stats"}})
    print("ber:", ber)
    print("signing:", sig)
    text = report(args.rounds, theirs, ours, args.megabytes, ber, sig)
    print(text)
    if not args.no_results:
        append_results(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
