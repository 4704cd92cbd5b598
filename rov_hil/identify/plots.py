"""PNG figures of the fits: thrust against voltage (paper Fig. 16), drag against speed (Figs. 9-13).

Figures are built on matplotlib's object API with the Agg canvas, never pyplot, so plotting
touches no global state and works without a display. Each function returns the Figure, so
callers (and tests) can look at exactly what was drawn before it is saved.
"""

from __future__ import annotations

import io

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from rov_hil.identify.drag import DragAxisFit, axis_units, drag_coefficient
from rov_hil.identify.thrust import ThrustFit
from rov_hil.model.vehicle import Vehicle

SOURCE_STYLE = {
    "experiment": dict(marker="o", color="tab:blue", label="experiment"),
    "cfd": dict(marker="s", facecolors="none", edgecolors="tab:orange", label="CFD"),
}


def thrust_figure(data: dict[str, tuple[np.ndarray, np.ndarray]], fits: dict[str, ThrustFit], title: str) -> Figure:
    """Thrust [N] against supply voltage [V]: the points and each thruster's fitted law."""
    fig = Figure(figsize=(7.0, 4.8))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    for i, (name, (volts, thrust)) in enumerate(data.items()):
        color = f"C{i}"
        label = name or "bench"
        ax.scatter(volts, thrust, s=16, color=color, label=f"{label} data", zorder=3)
        fit = fits[name]
        grid = np.linspace(min(0.0, float(np.min(volts))), float(np.max(volts)), 400)
        text = f"{label} fit: k={fit.k_N_per_V.value:.4g} N/V, V0={fit.deadband_V.value:.3g} V"
        if fit.reverse_ratio is not None:
            text += f", reverse {fit.reverse_ratio.value:.3g}"
        ax.plot(grid, fit.thrust_N(grid), color=color, label=text)
    ax.axhline(0.0, color="0.7", lw=0.8, zorder=0)
    ax.set_xlabel("supply voltage [V]")
    ax.set_ylabel("thrust [N]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def drag_figure(
    vehicle: Vehicle,
    data: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]],
    fits: dict[str, DragAxisFit],
    title: str,
) -> Figure:
    """Per axis: force against speed (experiment, CFD, fit) over its drag coefficient (same three)."""
    axes_names = list(fits)
    fig = Figure(figsize=(4.2 * len(axes_names), 7.2))
    FigureCanvasAgg(fig)
    for col, axis in enumerate(axes_names):
        fit = fits[axis]
        speed_unit, force_unit, _ = axis_units(axis)
        top = fig.add_subplot(2, len(axes_names), col + 1)
        bottom = fig.add_subplot(2, len(axes_names), len(axes_names) + col + 1)
        all_speeds = np.concatenate([s for s, _ in data[axis].values()])
        lo, hi = float(min(0.0, all_speeds.min())), float(max(0.0, all_speeds.max()))
        grid = np.linspace(lo, hi, 300)
        for source, (speed, force) in data[axis].items():
            style = SOURCE_STYLE[source]
            top.scatter(speed, force, s=18, zorder=3, **style)
            bottom.scatter(speed, drag_coefficient(vehicle, axis, speed, force), s=18, zorder=3, **style)
        top.plot(
            grid, fit.force(grid), color="k", label=f"fit: {fit.linear.value:.3g} s + {fit.quadratic.value:.3g} s|s|"
        )
        # Cd of the fit only over the measured speeds: its linear term sends it to infinity at
        # zero speed, which would flatten the data on the plot.
        slowest = float(np.min(np.abs(all_speeds[all_speeds != 0]))) if np.any(all_speeds != 0) else hi
        measured = grid[np.abs(grid) >= slowest]
        bottom.plot(measured, drag_coefficient(vehicle, axis, measured, fit.force(measured)), color="k", label="fit")
        top.set_title(axis)
        top.set_xlabel(f"speed [{speed_unit}]")
        top.set_ylabel(f"drag [{force_unit}]")
        bottom.set_xlabel(f"speed [{speed_unit}]")
        bottom.set_ylabel("drag coefficient Cm" if axis in ("roll", "pitch", "yaw") else "drag coefficient Cd")
        for ax in (top, bottom):
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def png_bytes(fig: Figure) -> bytes:
    """The figure as PNG bytes (written to disk by the caller only when everything succeeded)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return buf.getvalue()
