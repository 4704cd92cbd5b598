"""Every named manoeuvre in a 0.1 m/s cross current with sensor noise: metrics as a table.

Run: python bench/bench_manoeuvres.py [--plot docs/survey.png]. Prints the Markdown rows of
the README's manoeuvre table and the wall time of each flight. Relay wear is condensed to the
operations of all six physical relays a minute (with the old figure, thruster level changes),
the busiest relay's rate and the shortest projected relay life; `hil sim --manoeuvre NAME`
prints every relay.
"""

from __future__ import annotations

import argparse
import time

from rov_hil.model import load_vehicle
from rov_hil.sim.manoeuvres import MANOEUVRES, fly_manoeuvre, plot_survey


def _condensed(r) -> list[str]:
    lines = [m.line() for m in r.metrics if not m.name.startswith("relay ") and m.name not in
             ("relay switches", "thruster level changes", "shortest relay life")]
    w = r.wear
    if w is not None:
        busiest = max(w.ops, key=w.per_min)
        life = next(m for m in r.metrics if m.name == "shortest relay life")
        lines.append(f"relay switches: {w.per_min():.0f} per minute ({w.level_changes_per_min:.0f} level changes); "
                     f"busiest {busiest} {w.per_min(busiest):.0f}/min; {life.line()}")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--plot", default=None)
    ap.add_argument("--seed", type=int, default=5)
    args = ap.parse_args()
    v = load_vehicle()
    for name in MANOEUVRES:
        t0 = time.perf_counter()
        r = fly_manoeuvre(name, v, seed=args.seed, current_east_m_s=0.1)
        wall = time.perf_counter() - t0
        sim_s = r.track[-1, 0] - r.track[0, 0]
        print(f"| `{name}` | " + "; ".join(_condensed(r)) + f" | {sim_s / wall:.0f}x real time |")
        if name == "survey" and args.plot:
            plot_survey(r, args.plot)


if __name__ == "__main__":
    main()
