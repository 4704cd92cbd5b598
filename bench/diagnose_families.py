"""The blind run's families of flights as they really are (rov_hil.diagnose.families): one
flight per job, diagnosed blind and judged; a summary per family and magnitude.

Run by bench_diagnose.py (--families, --family-flights, --family-scales).
"""

from __future__ import annotations

import time
from pathlib import Path


def family_job(job: tuple[str, int, float, float, str]) -> dict:
    """Fly one family flight, diagnose it (or be refused) and judge the answer (a worker)."""
    from rov_hil.diagnose.families import fly_family, judge
    from rov_hil.diagnose.workflow import diagnose
    from rov_hil.errors import UserError
    from rov_hil.model import load_vehicle

    family, seed, duration, scale, tmp = job
    path = Path(tmp) / f"{family}_{seed}_{scale:g}.tlog"
    ff = fly_family(family, seed, path, duration_s=duration, scale=scale)
    t0 = time.perf_counter()
    d, refusal = None, ""
    try:
        d = diagnose(path, load_vehicle(), workers=1, progress=False)
    except UserError as exc:
        refusal = str(exc)
    seconds = time.perf_counter() - t0
    path.unlink(missing_ok=True)
    right, outcome = judge(ff, d, refusal)
    return {
        "family": family, "seed": seed, "scale": scale, "effect": ff.effect,
        "truth": {k: round(v, 4) for k, v in ff.parameters.items()},
        "mess": repr(ff.mess) if ff.mess is not None else "", "change_s": ff.change_s,
        "right": right, "outcome": outcome, "seconds": seconds,
        "verdict": d.verdict.value if d is not None else "refused",
        "gap_before": d.gap_before.total if d is not None else None,
        "gap_after": d.gap_after.total if d is not None else None,
        "notes": d.data.notes if d is not None else [],
    }


def summarise_families(results: list[dict]) -> str:
    """Right answers per family (bar: >= 9 of 10 at the full magnitude), the detection
    limit over the smaller magnitudes, every wrong answer, and the slowest flight."""
    lines = ["families of flights as they really are (right: see rov_hil.diagnose.families.judge)"]
    families = sorted({r["family"] for r in results})
    scales = sorted({r["scale"] for r in results})
    lines.append(f"{'family':<18s}" + "".join(f"{'x' + format(s, 'g'):>12s}" for s in scales) + "   median s   max s")
    for fam in families:
        row = f"{fam:<18s}"
        for sc in scales:
            rs = [r for r in results if r["family"] == fam and r["scale"] == sc]
            row += f"{sum(r['right'] for r in rs):>7d}/{len(rs):<4d}" if rs else f"{'-':>12s}"
        secs = sorted(r["seconds"] for r in results if r["family"] == fam)
        row += f"   {secs[len(secs) // 2]:8.1f}   {secs[-1]:5.1f}"
        lines.append(row)
    wrong = [r for r in results if not r["right"]]
    if wrong:
        lines.append("wrong answers:")
        for r in sorted(wrong, key=lambda r: (r["family"], r["scale"], r["seed"])):
            lines.append(f"  {r['family']} x{r['scale']:g} seed {r['seed']} ({r['effect']} {r['truth']} {r['mess']}): "
                         f"{r['outcome'][:300]}")
    lines.append(f"slowest flight: {max(r['seconds'] for r in results):.1f} s (one core each, two flights at once)")
    return "\n".join(lines)


__all__ = ["family_job", "summarise_families"]
