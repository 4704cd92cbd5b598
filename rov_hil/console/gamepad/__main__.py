"""`python -m rov_hil.console.gamepad`: set a gamepad up before flying with it.

    list                    every input device: can it fly the mapping, and its axes
    mapping                 print the packaged mapping (copy it, edit it, hil run --gamepad-map FILE)
    check FILE              load a mapping file: OK, or the one-line error
    monitor [auto|PATH]     the stick demands and the buttons live (Ctrl+C stops)
    record PATH OUT.jsonl   record the device's events (a recorded stream for a bug report or a test)
"""

from __future__ import annotations

import argparse
import sys
import time

from rov_hil.console.gamepad.device import (
    EVDEV_HINT,
    EvdevSource,
    GamepadUnavailable,
    check_device,
    describe,
    evdev_available,
    event_paths,
)
from rov_hil.console.gamepad.mapping import MappingError, default_mapping_text, load_mapping


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m rov_hil.console.gamepad", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--map", default=None, metavar="FILE", help="mapping file (default: the packaged one)")
    sub = ap.add_subparsers(dest="cmd", required=True)
    sub.add_parser("list")
    sub.add_parser("mapping")
    c = sub.add_parser("check")
    c.add_argument("file")
    m = sub.add_parser("monitor")
    m.add_argument("device", nargs="?", default="auto")
    r = sub.add_parser("record")
    r.add_argument("device")
    r.add_argument("out")
    r.add_argument("--duration", type=float, default=30.0, metavar="S")
    args = ap.parse_args(argv)
    try:
        if args.cmd == "mapping":
            sys.stdout.write(default_mapping_text())
            return 0
        if args.cmd == "check":
            mp = load_mapping(args.file)
            print(f"{args.file}: OK: {', '.join(f'{n} <- {a.source}' for n, a in mp.axes.items())}; "
                  f"{len(mp.buttons)} buttons")
            return 0
        mapping = load_mapping(args.map)
        if not evdev_available():
            print(f"gamepad: {EVDEV_HINT}", file=sys.stderr)
            return 2
        if args.cmd == "list":
            return _list(mapping)
        if args.cmd == "monitor":
            return _monitor(args.device, mapping)
        return _record(args.device, args.out, args.duration)
    except MappingError as exc:
        print(exc, file=sys.stderr)  # already names the file
        return 2
    except GamepadUnavailable as exc:
        print(f"gamepad: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 0


def _list(mapping) -> int:
    paths = event_paths()
    if not paths:
        print("no input devices under /dev/input")
        return 1
    for p in paths:
        try:
            src = EvdevSource(p)
        except PermissionError:
            print(f"{p}: permission denied (join the 'input' group)")
            continue
        except OSError as exc:
            print(f"{p}: {exc.strerror or exc}")
            continue
        cand = check_device(src, mapping)
        verdict = "GAMEPAD" if cand.suitable else f"not for flying: {cand.why}"
        print(f"{p}: {src.name}: {verdict}; {describe(src)}")
        src.close()
    return 0


def _monitor(spec: str, mapping) -> int:
    from rov_hil.console.gamepad.service import Gamepad

    with Gamepad(spec, mapping) as pad:
        last = None
        while True:
            st = pad.status()
            s = st.sticks
            line = (f"{st.state:<10} fwd {s.forward:+.2f} lat {s.lateral:+.2f} up {s.vertical:+.2f} "
                    f"yaw {s.yaw:+.2f}  raw " + " ".join(f"{x:+.2f}" for x in st.raw))
            if st.off_centre:
                line += f"  off centre: {st.off_centre}"
            if st.state != "connected":
                line += f"  {st.detail}"
            for action in pad.take_actions():
                print(f"button: {action}")
            if line != last:
                print(line, flush=True)
                last = line
            time.sleep(0.1)


def _record(device: str, out: str, duration_s: float) -> int:
    import select

    from rov_hil.console.gamepad.replay import Recording

    try:
        src = EvdevSource(device)
    except FileNotFoundError:
        raise GamepadUnavailable(f"{device}: no such device") from None
    except PermissionError:
        raise GamepadUnavailable(f"{device}: permission denied (join the 'input' group)") from None
    values, _ = src.state()
    axes = {c: (r.minimum, r.maximum, r.flat, values.get(c, 0)) for c, r in src.ranges().items()}
    rec = Recording(src.name, axes, tuple(sorted(src.keys())))
    t0 = time.monotonic()
    print(f"recording {src.name} for {duration_s:g} s into {out} (Ctrl+C stops)", file=sys.stderr)
    try:
        while time.monotonic() - t0 < duration_s:
            ready, _, _ = select.select([src], [], [], 0.1)
            if not ready:
                continue
            try:
                events = src.read()
            except BlockingIOError:
                continue
            except OSError:
                rec.events.append((round(time.monotonic() - t0, 4), "unplug"))
                break
            t = round(time.monotonic() - t0, 4)
            rec.events += [(t, ty, c, v) for ty, c, v in events]
    except KeyboardInterrupt:
        pass
    rec.save(out)
    print(f"{len(rec.events)} events in {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
