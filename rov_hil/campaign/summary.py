"""What a campaign leaves for people and programs: a parquet table and a Markdown summary with plots.

Diagnose campaigns: DIR/summary.parquet (one row per flight) and DIR/summary.md with the
effects found across flights and each parameter against flight date with its interval
and, when the dates spread, a weighted trend with its slope and the slope's 95% interval.
Sweeps: DIR/results.parquet (one row per simulated vehicle) and DIR/summary.md with every
metric against every varied quantity, and the success rate against the current.
"""

from __future__ import annotations

import datetime as dt
import json
import math
from pathlib import Path

import numpy as np

from rov_hil.files import StagedFile, write_atomic

DAY_S = 86400.0


# What each summary writes in the campaign folder (glob patterns), besides the tables.
DIAGNOSE_SUMMARY_FILES = ("summary.parquet", "summary.md", "effects.png", "trend_*.png")
SWEEP_SUMMARY_FILES = ("summary.md", "sweep_*.png", "success_vs_current.png")


def _save(fig, path: Path, *, dpi: int) -> None:
    """A figure as a PNG, whole or not at all; the figure is closed either way."""
    import matplotlib.pyplot as plt

    try:
        with StagedFile(path) as tmp:
            fig.savefig(tmp, dpi=dpi)
    finally:
        plt.close(fig)


# -- tables --------------------------------------------------------------------------------------


def write_parquet(rows: list[dict], path: Path) -> None:
    """Rows (dicts with scalar values; missing keys are nulls) as one parquet file, atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    columns: dict[str, None] = {}
    for r in rows:
        for k in r:
            columns.setdefault(k, None)
    data = {k: [r.get(k) for r in rows] for k in columns}
    table = pa.table(data) if rows else pa.table({"flight": pa.array([], pa.string())})
    with StagedFile(path) as tmp:
        pq.write_table(table, tmp)


def diagnose_table_rows(records: list[dict]) -> list[dict]:
    """Flatten the per-flight records into parquet rows (parameters as value/lo/hi columns)."""
    keys = sorted({k for r in records if r.get("ok") for k in r["row"]["parameters"]})
    rows = []
    for rec in records:
        row = rec.get("row") or {}
        date = row.get("date")
        out = {
            "flight": rec.get("flight"), "name": rec.get("id"), "ok": bool(rec.get("ok")),
            "error": rec.get("error"), "vehicle": row.get("vehicle"),
            "date": dt.datetime.fromisoformat(date) if date else None,
            "duration_s": row.get("duration_s"), "verdict": row.get("verdict") if rec.get("ok") else "error",
            "effects": " + ".join(row.get("effects", [])), "n_effects": len(row.get("effects", [])),
            "ambiguous_between": " or ".join(row.get("ambiguous_between", [])),
            "gap_before": row.get("gap_before"), "gap_after": row.get("gap_after"),
            "gap_reduction": row.get("gap_reduction"),
            "diagnose_s": row.get("diagnose_s"), "task_s": rec.get("seconds"), "task_cpu_s": rec.get("cpu_s"),
            "worker": rec.get("worker"),
            "report": row.get("report"),
        }
        params = row.get("parameters", {})
        for k in keys:
            p = params.get(k, {})
            out[k] = p.get("value")
            out[f"{k}.lo"] = p.get("lo")
            out[f"{k}.hi"] = p.get("hi")
        out["parameters_json"] = json.dumps(params)
        rows.append(out)
    return rows


# -- trends --------------------------------------------------------------------------------------


def weighted_trend(t_days: np.ndarray, y: np.ndarray, sigma: np.ndarray | None) -> dict | None:
    """Straight line y = a + b t by weighted least squares; b's 95% interval (Student t).

    Weights are 1/sigma^2 from each flight's interval; the scatter about the line scales
    the covariance when it exceeds what the intervals claim (a trend is not made surer than
    its flights agree). None with fewer than three flights or no spread of dates.
    """
    from scipy import stats

    n = len(t_days)
    if n < 3 or np.ptp(t_days) <= 0:
        return None
    w = np.ones(n) if sigma is None else 1.0 / np.maximum(sigma, 1e-12) ** 2
    X = np.column_stack([np.ones(n), t_days])
    WX = X * w[:, None]
    cov = np.linalg.inv(X.T @ WX)
    coef = cov @ (WX.T @ y)
    resid = y - X @ coef
    chi2 = float(np.sum(w * resid ** 2)) / (n - 2)
    cov = cov * max(chi2, 1.0) if sigma is not None else cov * chi2
    se = math.sqrt(cov[1, 1])
    half = float(stats.t.ppf(0.975, n - 2)) * se
    return {"intercept": float(coef[0]), "slope_per_day": float(coef[1]),
            "slope_ci95": [float(coef[1] - half), float(coef[1] + half)], "n": n}


# -- diagnose summary ----------------------------------------------------------------------------


def write_diagnose_summary(out: Path, records: list[dict]) -> dict:
    """summary.parquet, summary.md and its plots for a diagnose campaign; returns the figures."""
    import matplotlib

    matplotlib.use("Agg")
    rows = diagnose_table_rows(records)
    write_parquet(rows, out / "summary.parquet")
    ok = [r for r in records if r.get("ok")]
    failed = [r for r in records if not r.get("ok")]
    ok.sort(key=lambda r: (r["row"].get("date") or "", r["id"]))
    L = [f"# Campaign: {len(records)} flights diagnosed\n"]
    verdicts: dict[str, int] = {}
    for r in ok:
        for e in r["row"]["effects"] or [r["row"]["verdict"]]:
            verdicts[e] = verdicts.get(e, 0) + 1
    L.append(f"{len(ok)} diagnosed, {len(failed)} failed. Effects named: "
             + (", ".join(f"`{k}` x{v}" for k, v in sorted(verdicts.items(), key=lambda kv: -kv[1])) or "none")
             + ".\n")
    L.append("Table: `summary.parquet` (one row per flight; parameters as `effect.parameter` with `.lo`/`.hi` "
             "95% interval columns). Each flight's own report is in its folder.\n")
    trends = {}
    if ok:
        _plot_effects(ok, out / "effects.png")
        L.append("![effects across flights](effects.png)\n")
        keys = sorted({k for r in ok for k in r["row"]["parameters"]})
        for key in keys:
            pts = [(r["row"].get("date"), r["row"]["parameters"][key]) for r in ok if key in r["row"]["parameters"]]
            trend = _plot_parameter(key, pts, out / f"trend_{key.replace('.', '_')}.png")
            trends[key] = trend
            L.append(f"### `{key}`\n")
            vals = [p["value"] for _, p in pts if p["value"] is not None]
            L.append(f"{len(vals)} flights; values {min(vals):.4g} to {max(vals):.4g}." if vals else "no values.")
            if trend:
                lo, hi = trend["slope_ci95"]
                sure = "a trend" if lo > 0 or hi < 0 else "no trend distinguishable from none"
                L.append(f" Weighted trend: {trend['slope_per_day']:+.4g} per day (95% interval [{lo:+.4g}, "
                         f"{hi:+.4g}]): {sure}.")
            elif len(vals) >= 3:
                L.append(" The flights share one date: no trend over time can be fitted.")
            L.append(f"\n\n![{key} against flight date](trend_{key.replace('.', '_')}.png)\n")
    L.append("## Flights\n")
    L.append("| flight | date (UTC) | duration | verdict | effects | gap before -> after (x noise) | time |\n"
             "|---|---|---|---|---|---|---|")
    for r in ok:
        row = r["row"]
        gb, ga = row.get("gap_before"), row.get("gap_after")
        gap = f"{gb:.2f} -> {ga:.2f}" if gb is not None and ga is not None else "-"
        dur = f"{row['duration_s']:.0f} s" if row.get("duration_s") is not None else "-"
        between = row.get("ambiguous_between")
        verdict = row["verdict"] + (f" ({' or '.join(between)})" if between else "")
        L.append(
            f"| [{r['id']}]({r['id']}/report.md) | {row.get('date') or '-'} | {dur} | {verdict} | "
            f"{' + '.join(row['effects']) or '-'} | {gap} | {r.get('seconds', 0):.1f} s |"
        )
    if failed:
        L.append("\n## Failed\n")
        for r in failed:
            L.append(f"- `{r.get('flight')}`: {r.get('error')}")
    L.append("")
    times = [r["seconds"] for r in ok if r.get("seconds")]
    if times:
        L.append(f"Per-flight task time: median {np.median(times):.1f} s, max {max(times):.1f} s.\n")
    write_atomic(out / "summary.md", "\n".join(L))
    return {"diagnosed": len(ok), "trends": trends, "verdicts": verdicts}


def _dates(values: list[str | None]) -> tuple[np.ndarray, list]:
    ts = [dt.datetime.fromisoformat(v) if v else None for v in values]
    t0 = min((t for t in ts if t), default=None)
    days = np.array([((t - t0).total_seconds() / DAY_S) if t and t0 else np.nan for t in ts])
    return days, ts


def _plot_effects(ok: list[dict], path: Path) -> None:
    import matplotlib.pyplot as plt

    names = sorted({e for r in ok for e in (r["row"]["effects"] or [r["row"]["verdict"]])})
    fig, ax = plt.subplots(figsize=(max(6, 0.3 * len(ok) + 3), 1.0 + 0.45 * len(names)))
    for i, r in enumerate(ok):
        effects = r["row"]["effects"] or [r["row"]["verdict"]]
        for order, e in enumerate(effects):
            ax.scatter(
                i,
                names.index(e),
                s=60 if order == 0 else 30,
                color="tab:blue" if order == 0 else "tab:orange",
                marker="o" if order == 0 else "s",
            )
    ax.set_yticks(range(len(names)), names)
    ax.set_xticks(range(len(ok)), [r["id"] for r in ok], rotation=70, fontsize=7)
    ax.set_xlabel("flight (by date)")
    ax.set_title("Effects named per flight (circle: first, square: further)")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    _save(fig, path, dpi=100)


def _plot_parameter(key: str, pts: list[tuple[str | None, dict]], path: Path) -> dict | None:
    import matplotlib.pyplot as plt

    days, ts = _dates([d for d, _ in pts])
    y = np.array([p["value"] if p["value"] is not None else np.nan for _, p in pts], dtype=float)
    lo = np.array([p["lo"] if p.get("lo") is not None else np.nan for _, p in pts], dtype=float)
    hi = np.array([p["hi"] if p.get("hi") is not None else np.nan for _, p in pts], dtype=float)
    have_ci = np.isfinite(lo) & np.isfinite(hi)
    good = np.isfinite(y) & np.isfinite(days)
    if not np.all(np.isfinite(days)):
        x, xlabel = np.arange(len(pts), dtype=float), "flight (no date in the log)"
    else:
        x, xlabel = days, "days since the first flight"
    fig, ax = plt.subplots(figsize=(7, 3.6))
    yerr = np.vstack([np.where(have_ci, y - lo, 0), np.where(have_ci, hi - y, 0)])
    ax.errorbar(x, y, yerr=yerr, fmt="o", capsize=3, label="fitted value, 95% interval")
    trend = None
    if good.sum() >= 3 and np.all(np.isfinite(days)):
        sig = np.where(have_ci, (hi - lo) / (2 * 1.959964), np.nan)[good]
        trend = weighted_trend(days[good], y[good], sig if np.all(np.isfinite(sig)) else None)
    if trend:
        xx = np.linspace(x.min(), x.max(), 50)
        ax.plot(
            xx,
            trend["intercept"] + trend["slope_per_day"] * xx,
            "-",
            color="tab:red",
            label=f"trend {trend['slope_per_day']:+.3g}/day [{trend['slope_ci95'][0]:+.3g}, "
            f"{trend['slope_ci95'][1]:+.3g}]",
        )
    ax.set_xlabel(xlabel)
    ax.set_ylabel(key)
    ax.set_title(f"{key} across flights")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, path, dpi=100)
    return trend


# -- sweep summary -------------------------------------------------------------------------------


def write_sweep_summary(out: Path, spec, table, records: list[dict]) -> dict:
    """summary.md with a metric against each varied quantity (and the success rate against
    the current for a mission); `table` is the pyarrow table of results.parquet."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = {name: table.column(name).to_numpy(zero_copy_only=False) for name in table.column_names}
    n = table.num_rows
    failed = [r for r in records if not r.get("ok")]
    L = [f"# Sweep `{spec.name}`: {n} simulations of `{spec.what}`\n"]
    vmin = float(np.nansum(cols["simulated_s"])) / 60.0 if n else 0.0
    L.append(
        f"{len(records)} tasks, {len(failed)} failed; {vmin:,.1f} vehicle-minutes simulated. "
        f"Draw: {spec.draw}; varied: {', '.join(f'`{v.name}`' for v in spec.vary) or 'nothing'}.\n"
    )
    L.append(
        "Table: `results.parquet`, one row per simulated vehicle: the varied quantities, its seed, and the metrics.\n"
    )
    metrics = [m for m in spec.metrics if m in cols]
    if n:
        L.append("| metric | median | 5% | 95% |\n|---|---|---|---|")
        for m in metrics:
            v = cols[m].astype(float)
            v = v[np.isfinite(v)]
            if len(v):
                L.append(f"| {m} | {np.median(v):.4g} | {np.percentile(v, 5):.4g} | {np.percentile(v, 95):.4g} |")
        L.append("")
        if "success" in cols:
            L.append(f"Success rate ({spec.success_text}): **{100 * np.mean(cols['success']):.1f}%**.\n")
    rng = np.random.default_rng(0)
    shown = rng.choice(n, size=min(n, 4000), replace=False) if n else np.zeros(0, dtype=int)
    for var in spec.vary:
        if not n:
            break
        x = cols[var.name].astype(float)
        fname = f"sweep_{var.name.replace('.', '_')}.png"
        k = len(metrics)
        fig, axes = plt.subplots(1, k, figsize=(3.6 * k, 3.2), squeeze=False)
        for ax, m in zip(axes[0], metrics):
            y = cols[m].astype(float)
            ax.scatter(x[shown], y[shown], s=4, alpha=0.3)
            xs, ys = _binned(x, y)
            ax.plot(xs, ys, "-o", color="tab:red", ms=3, label="median")
            ax.set_xlabel(var.name)
            ax.set_ylabel(m)
            ax.grid(True, alpha=0.3)
        fig.suptitle(f"metrics against {var.name}")
        fig.tight_layout()
        _save(fig, out / fname, dpi=90)
        L.append(f"![metrics against {var.name}]({fname})\n")
    current = [v.name for v in spec.vary if v.name.startswith("current.")]
    if n and "success" in cols and current:
        cn = cols.get("current.north_m_s", np.zeros(n)).astype(float)
        ce = cols.get("current.east_m_s", np.zeros(n)).astype(float)
        speed = np.hypot(cn, ce)
        fig, ax = plt.subplots(figsize=(6, 3.6))
        for name in current:
            xs, rate = _binned(np.abs(cols[name].astype(float)), cols["success"].astype(float), stat=np.mean)
            ax.plot(xs, 100 * rate, "-o", ms=3, label=f"against |{name}|")
        if len(current) > 1:
            xs, rate = _binned(speed, cols["success"].astype(float), stat=np.mean)
            ax.plot(xs, 100 * rate, "-o", ms=3, color="k", label="against the current's speed")
        ax.set_xlabel("current [m/s]")
        ax.set_ylabel("success rate [%]")
        ax.set_ylim(-3, 103)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_title(f"mission success ({spec.success_text})")
        fig.tight_layout()
        _save(fig, out / "success_vs_current.png", dpi=100)
        L.append("![success rate against current](success_vs_current.png)\n")
    if failed:
        L.append("## Failed tasks\n")
        for r in failed:
            L.append(f"- task `{r.get('id')}`: {r.get('error')}")
        L.append("")
    secs = [r["seconds"] for r in records if r.get("ok") and r.get("seconds")]
    if secs:
        kernels = sorted({r.get("kernel") or "compiled" for r in records if r.get("ok")})
        L.append(
            f"Task time: median {np.median(secs):.1f} s over {len(secs)} tasks of up to "
            f"{spec.vehicles_per_task} vehicles (batch kernel: {', '.join(kernels)}).\n"
        )
    write_atomic(out / "summary.md", "\n".join(L))
    return {"rows": n, "vehicle_minutes": vmin, "failed": len(failed)}


def _binned(x: np.ndarray, y: np.ndarray, bins: int = 12, stat=np.median) -> tuple[np.ndarray, np.ndarray]:
    good = np.isfinite(x) & np.isfinite(y)
    x, y = x[good], y[good]
    if len(x) == 0:
        return np.zeros(0), np.zeros(0)
    uniq = np.unique(x)
    if len(uniq) <= bins:
        return uniq, np.array([stat(y[x == u]) for u in uniq])
    edges = np.linspace(x.min(), x.max(), bins + 1)
    idx = np.clip(np.digitize(x, edges) - 1, 0, bins - 1)
    xs, ys = [], []
    for b in range(bins):
        sel = idx == b
        if sel.any():
            xs.append(0.5 * (edges[b] + edges[b + 1]))
            ys.append(stat(y[sel]))
    return np.array(xs), np.array(ys)


__all__ = ["DIAGNOSE_SUMMARY_FILES", "SWEEP_SUMMARY_FILES", "weighted_trend", "write_diagnose_summary", "write_parquet",
           "write_sweep_summary"]
