"""The sweep spec: a TOML file naming what to fly, what to vary, and how (docs/CAMPAIGNS.md).

Validated whole before anything runs: an unknown table or key, a quantity the batch cannot
vary, a range that is empty or outside what the model accepts, is one line naming the file
and the key.
"""

from __future__ import annotations

import dataclasses
import difflib
import itertools
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rov_hil.control.autopilot import PARAMETERS as CONTROLLER_PARAMETERS
from rov_hil.control.mission import LAWNMOWER_BOUNDS
from rov_hil.core.numbers import finite_float, shown
from rov_hil.errors import UserError
from rov_hil.model.effects import EFFECT_BOUNDS, EFFECT_PARAMETERS
from rov_hil.model.programmes import PROGRAMME_NAMES
from rov_hil.model.vehicle import DOF_NAMES, VehicleFileError, load_vehicle


class SpecError(UserError, ValueError):
    """A sweep spec that cannot run; the message is one line naming the file and the key."""


MANOEUVRES = ("survey",)  # closed-loop manoeuvres the batch flies; programmes are open loop
TOP_KEYS = {"sweep", "vary", "mission", "success"}
SWEEP_KEYS = {"name", "manoeuvre", "programme", "duration_s", "draw", "samples", "repeats", "seed",
              "vehicles_per_task", "vehicle", "dt_s", "kernel"}
# the onboard law and the batch plant run compiled (numba, a dependency) or, where numba is
# missing, as plain Python ("auto", slowly); "compiled" insists on numba
KERNELS = ("auto", "compiled")
VARY_KEYS = {"min", "max", "steps", "values"}
MISSION_KEYS = LAWNMOWER_BOUNDS
# [sweep]'s numbers and their ranges (lo, hi), the whole-number ones in INTEGER_KEYS.
SWEEP_NUMBERS = {"duration_s": (0.01, 3600.0), "dt_s": (0.001, 0.01), "seed": (0, 2**32 - 1),
                 "vehicles_per_task": (1, 100_000), "samples": (1, 10_000_000), "repeats": (1, 10_000_000)}
INTEGER_KEYS = {"seed", "vehicles_per_task", "samples", "repeats", "steps", "lanes"}
MAX_STEPS = 100_000  # of one varied quantity's grid (or its list of values)
MAX_SAMPLES = SWEEP_NUMBERS["samples"][1]
MISSION_DEFAULTS = {"lanes": 4, "lane_length_m": 10.0, "lane_spacing_m": 2.0, "depth_m": 1.5, "speed_m_s": 0.45,
                    "heading_deg": 0.0, "acceptance_radius_m": 0.5}
SUCCESS_KEYS = {"max_cross_track_m": (0.0, 100.0), "max_time_s": (0.0, 1e6), "max_depth_rmse_m": (0.0, 100.0)}
# Vehicle coefficients a sweep may vary: scalar fields and per-DOF tuples (name.DOF). Relay
# timing is one per batch (the relay bank's clock), so it is not among them.
VEHICLE_SCALARS = {"mass_kg": (0.1, 1e4), "buoyancy_N": (0.0, 1e5), "supply_V": (0.0, 100.0),
                   "k_N_per_V": (0.0, 100.0), "deadband_V": (0.0, 100.0), "reverse_ratio": (0.0, 2.0)}
VEHICLE_PER_DOF = {"added_mass": (0.0, 1e4), "damping_linear": (0.0, 1e4), "damping_quadratic": (0.0, 1e4)}
SENSOR_ONLY_EFFECTS = {"gyro_bias"}  # acts on the sensors; the batch flies on ideal navigation


@dataclass(frozen=True)
class Quantity:
    """One varied quantity: its name and either a range or a list of values."""

    name: str
    lo: float | None = None
    hi: float | None = None
    steps: int | None = None
    values: tuple[float, ...] | None = None

    @property
    def size(self) -> int:
        """Points of its grid (or its values); 0 for a uniform range."""
        return len(self.values) if self.values is not None else (self.steps or 0)

    def grid(self) -> np.ndarray:
        if self.values is not None:
            return np.array(self.values, dtype=float)
        return np.linspace(self.lo, self.hi, self.steps)

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        if self.values is not None or self.steps is not None:
            return rng.choice(self.grid(), size=n)
        return rng.uniform(self.lo, self.hi, size=n)


@dataclass(frozen=True)
class SweepSpec:
    name: str
    source: str
    what: str  # "survey" or "programme:NAME"
    duration_s: float
    draw: str
    samples: int
    seed: int
    vehicles_per_task: int
    vehicle: str | None
    dt_s: float
    vary: tuple[Quantity, ...]
    mission: dict = field(default_factory=dict)
    success: dict = field(default_factory=dict)
    kernel: str = "auto"

    def task_kernel(self, vehicles: int) -> str:
        """What a task of `vehicles` flies on: "compiled" (numba) or "python" (numba missing)."""
        from rov_hil.core.jit import HAVE_NUMBA

        return "compiled" if HAVE_NUMBA else "python"

    @property
    def is_survey(self) -> bool:
        return self.what == "survey"

    @property
    def programme(self) -> str | None:
        return self.what.split(":", 1)[1] if self.what.startswith("programme:") else None

    @property
    def metrics(self) -> list[str]:
        if self.is_survey:
            return ["cross_track_rmse_m", "max_cross_track_m", "depth_rmse_m", "survey_time_s",
                    "relay_switches_per_min"]
        return ["distance_m", "mean_speed_m_s", "max_depth_m", "final_yaw_deg", "final_depth_m"]

    @property
    def success_text(self) -> str:
        parts = ["finished"]
        if "max_time_s" in self.success:
            parts.append(f"within {self.success['max_time_s']:g} s")
        if "max_cross_track_m" in self.success:
            parts.append(f"cross-track within {self.success['max_cross_track_m']:g} m")
        if "max_depth_rmse_m" in self.success:
            parts.append(f"depth RMSE within {self.success['max_depth_rmse_m']:g} m")
        return ", ".join(parts)

    def samples_table(self) -> np.ndarray:
        """(samples, quantities) values of every simulation, in order (deterministic)."""
        k = len(self.vary)
        if self.draw == "grid":
            combos = list(itertools.product(*(q.grid() for q in self.vary))) if k else [()]
            reps = self.samples // max(len(combos), 1)
            return np.array(combos * reps, dtype=float).reshape(len(combos) * reps, k)
        rng = np.random.default_rng(self.seed)
        return np.column_stack([q.draw(rng, self.samples) for q in self.vary]) if k else np.zeros((self.samples, 0))

    def describe(self) -> str:
        n = len(self.samples_table())
        tasks = math.ceil(n / self.vehicles_per_task)
        lines = [f"{self.source}: sweep '{self.name}': {self.what} for {self.duration_s:g} s at dt {self.dt_s:g} s, "
                 f"{n} simulations ({self.draw}) in {tasks} tasks of up to {self.vehicles_per_task} vehicles "
                 f"(kernel: {self.task_kernel(self.vehicles_per_task)})"]
        for q in self.vary:
            rng_txt = (f"values {list(q.values)}" if q.values is not None
                       else f"[{q.lo:g}, {q.hi:g}]" + (f" in {q.steps} steps" if q.steps else " uniform"))
            lines.append(f"  {q.name}: {rng_txt}")
        return "\n".join(lines)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def _close(word: str, choices) -> str:
    near = difflib.get_close_matches(word, list(choices), n=1)
    return f" (did you mean '{near[0]}'?)" if near else ""


def _unknown(src: str, table: str, keys, known) -> None:
    for k in keys:
        if k not in known:
            raise SpecError(f"{src}: unknown key '{k}' in [{table}]{_close(k, known)}; "
                            f"known: {', '.join(sorted(known))}")


def _number(src: str, where: str, v, *, integer: bool = False, bounds: tuple[float, float] | None = None) -> float:
    number = finite_float(v)
    if number is None:
        raise SpecError(f"{src}: {where} must be a finite number, got {shown(v)}")
    if integer and int(v) != v:
        raise SpecError(f"{src}: {where} must be a whole number, got {shown(v)}")
    if bounds is not None and not bounds[0] <= v <= bounds[1]:
        lo, hi = (f"{b:,}" if isinstance(b, int) else f"{b:g}" for b in bounds)
        raise SpecError(f"{src}: {where} must be in [{lo}, {hi}], got {shown(v)}")
    return int(v) if integer else number


def _sweep_number(src: str, sw: dict, key: str, default, *, bounded: bool = True):
    return _number(src, f"[sweep] {key}", sw.get(key, default), integer=key in INTEGER_KEYS,
                   bounds=SWEEP_NUMBERS[key] if bounded else None)


def quantity_bounds(name: str, survey: bool) -> tuple[float, float]:
    """What the model accepts for a varied quantity; SpecError-free names only (see check)."""
    parts = name.split(".")
    if parts[0] == "current":
        return EFFECT_BOUNDS["current"][parts[1]]
    if parts[0] == "effects":
        return EFFECT_BOUNDS[parts[1]][parts[2]]
    if parts[0] == "vehicle":
        return VEHICLE_SCALARS[parts[1]] if len(parts) == 2 else VEHICLE_PER_DOF[parts[1]]
    if parts[0] == "controller":
        _, lo, hi = CONTROLLER_PARAMETERS[parts[1]]
        return lo, hi
    raise KeyError(name)


def check_name(src: str, name: str, survey: bool) -> None:
    """A varied quantity's name must say what the batch can vary; else one line why not."""
    parts = name.split(".")
    head = parts[0]
    kinds = ("current.<north_m_s|east_m_s|down_m_s>", "effects.<effect>.<parameter>",
             "vehicle.<coefficient>[.<dof>]", "controller.<parameter>")
    if head == "current":
        if len(parts) != 2 or parts[1] not in EFFECT_PARAMETERS["current"]:
            raise SpecError(f"{src}: [vary] '{name}': the current has {', '.join(EFFECT_PARAMETERS['current'])}")
    elif head == "effects":
        if len(parts) != 3 or parts[1] not in EFFECT_PARAMETERS:
            raise SpecError(f"{src}: [vary] '{name}': not an effect parameter"
                            f"{_close(parts[1] if len(parts) > 1 else '', EFFECT_PARAMETERS)}; effects: "
                            f"{', '.join(EFFECT_PARAMETERS)}")
        if parts[1] in SENSOR_ONLY_EFFECTS:
            raise SpecError(f"{src}: [vary] '{name}': {parts[1]} acts on the sensors, and the batch flies on "
                            "ideal navigation; it cannot change a sweep")
        if parts[2] not in EFFECT_PARAMETERS[parts[1]]:
            raise SpecError(f"{src}: [vary] '{name}': {parts[1]} has {', '.join(EFFECT_PARAMETERS[parts[1]])}")
    elif head == "vehicle":
        if len(parts) == 2 and parts[1] in VEHICLE_SCALARS:
            return
        if len(parts) == 3 and parts[1] in VEHICLE_PER_DOF and parts[2] in DOF_NAMES:
            return
        known = [*VEHICLE_SCALARS, *(f"{k}.<{'|'.join(DOF_NAMES)}>" for k in VEHICLE_PER_DOF)]
        raise SpecError(f"{src}: [vary] '{name}': a sweep varies vehicle.{', vehicle.'.join(known)}")
    elif head == "controller":
        if not survey:
            raise SpecError(f"{src}: [vary] '{name}': an open-loop programme has no controller to tune")
        if len(parts) != 2 or parts[1] not in CONTROLLER_PARAMETERS:
            raise SpecError(f"{src}: [vary] '{name}': not an autopilot parameter"
                            f"{_close(parts[-1], CONTROLLER_PARAMETERS)}")
        if "steer" in parts[1]:
            raise SpecError(f"{src}: [vary] '{name}': the batch survey flies the PD steering path "
                            "(steer_timed = auto_steer_timed = 0); the timed steering's parameters do not apply")
    else:
        raise SpecError(f"{src}: [vary] '{name}': a varied quantity is one of {', '.join(kinds)}")


def _quantity(src: str, name: str, table, draw: str, survey: bool) -> Quantity:
    check_name(src, name, survey)
    if name.startswith("effects.current."):
        raise SpecError(f"{src}: [vary] '{name}': write it as 'current.{name.split('.')[2]}'")
    if not isinstance(table, dict):
        raise SpecError(f"{src}: [vary] '{name}' must be a table like {{ min = 0, max = 1 }} or {{ values = [...] }}")
    _unknown(src, f"vary.\"{name}\"", table, VARY_KEYS)
    lo_ok, hi_ok = quantity_bounds(name, survey)
    where = f"[vary] '{name}'"
    if "values" in table:
        if set(table) - {"values"}:
            raise SpecError(f"{src}: {where}: give either values or min/max(/steps), not both")
        vals = table["values"]
        if not isinstance(vals, list) or not 1 <= len(vals) <= MAX_STEPS:
            raise SpecError(f"{src}: {where}: values must be a list of 1 to {MAX_STEPS} numbers")
        vals = tuple(_number(src, f"{where} values", v) for v in vals)
        for v in vals:
            if not lo_ok <= v <= hi_ok:
                raise SpecError(f"{src}: {where} values: {v:g} is outside what the model accepts "
                                f"[{lo_ok:g}, {hi_ok:g}]")
        return Quantity(name, values=vals)
    if "min" not in table or "max" not in table:
        raise SpecError(f"{src}: {where}: needs min and max (or values)")
    lo, hi = _number(src, f"{where} min", table["min"]), _number(src, f"{where} max", table["max"])
    for key, v in (("min", lo), ("max", hi)):
        if not lo_ok <= v <= hi_ok:
            raise SpecError(f"{src}: {where} {key} {v:g} is outside what the model accepts [{lo_ok:g}, {hi_ok:g}]")
    if not lo < hi:
        raise SpecError(f"{src}: {where}: min ({lo:g}) must be below max ({hi:g})")
    steps = None
    if "steps" in table:
        steps = _number(src, f"{where} steps", table["steps"], integer=True, bounds=(2, MAX_STEPS))
    elif draw == "grid":
        raise SpecError(f"{src}: {where}: a grid needs steps (or values)")
    return Quantity(name, lo, hi, steps)


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec; SpecError (one line) on anything wrong."""
    path = Path(path)
    src = str(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SpecError(f"{src}: no such sweep spec") from None
    except IsADirectoryError:
        raise SpecError(f"{src}: a folder, not a sweep spec") from None
    except UnicodeDecodeError:
        raise SpecError(f"{src}: not a sweep spec (not UTF-8 text)") from None
    except OSError as exc:
        raise SpecError(f"{src}: cannot read the sweep spec ({exc.strerror})") from None
    except ValueError as exc:  # TOMLDecodeError, or an integer too long to read
        raise SpecError(f"{src}: not valid TOML ({exc})") from None
    return parse_spec(data, src, base=path.parent)


def parse_spec(data: dict, src: str = "<spec>", base: Path | None = None) -> SweepSpec:
    for k in data:
        if k not in TOP_KEYS:
            raise SpecError(f"{src}: unknown table [{k}]{_close(k, TOP_KEYS)}; known: {', '.join(sorted(TOP_KEYS))}")
    sw = data.get("sweep")
    if not isinstance(sw, dict):
        raise SpecError(f"{src}: a sweep spec needs a [sweep] table")
    _unknown(src, "sweep", sw, SWEEP_KEYS)
    if ("manoeuvre" in sw) == ("programme" in sw):
        raise SpecError(f"{src}: [sweep] names exactly one of manoeuvre = \"survey\" or programme = \"NAME\"")
    if "manoeuvre" in sw:
        if sw["manoeuvre"] not in MANOEUVRES:
            raise SpecError(f"{src}: [sweep] manoeuvre '{sw['manoeuvre']}': the batch flies {', '.join(MANOEUVRES)} "
                            f"(open-loop programmes: {', '.join(PROGRAMME_NAMES)})")
        what = "survey"
    else:
        if sw["programme"] not in PROGRAMME_NAMES:
            raise SpecError(f"{src}: [sweep] programme '{sw['programme']}': one of {', '.join(PROGRAMME_NAMES)}")
        what = f"programme:{sw['programme']}"
    survey = what == "survey"
    draw = sw.get("draw", "random")
    if draw not in ("grid", "random"):
        raise SpecError(f"{src}: [sweep] draw must be \"grid\" or \"random\", got {draw!r}")
    default_duration = 240.0 if survey else _programme_period(sw["programme"])
    duration = _sweep_number(src, sw, "duration_s", default_duration)
    dt_s = _sweep_number(src, sw, "dt_s", 0.005)  # the relays' 10 ms delay needs at least two steps
    if survey and abs(round(0.02 / dt_s) * dt_s - 0.02) > 1e-12:
        raise SpecError(f"{src}: [sweep] dt_s must divide the autopilot's 20 ms tick (0.005, 0.004, 0.002 ...), "
                        f"got {dt_s:g}")
    seed = _sweep_number(src, sw, "seed", 1)
    per_task = _sweep_number(src, sw, "vehicles_per_task", 1000)
    vary_t = data.get("vary", {})
    if not isinstance(vary_t, dict):
        raise SpecError(f"{src}: [vary] must be a table")
    vary = tuple(_quantity(src, name, t, draw, survey) for name, t in vary_t.items())
    if draw == "grid":
        if "samples" in sw:
            raise SpecError(f"{src}: [sweep] samples is for random draws; a grid takes repeats")
        repeats = _sweep_number(src, sw, "repeats", 1)
        samples = math.prod(q.size for q in vary) * repeats
    else:
        if "repeats" in sw:
            raise SpecError(f"{src}: [sweep] repeats is for a grid; random draws take samples")
        samples = _sweep_number(src, sw, "samples", 1000, bounded=False)
    if not 1 <= samples <= MAX_SAMPLES:
        key = "[vary] grid times [sweep] repeats" if draw == "grid" else "[sweep] samples"
        raise SpecError(f"{src}: {key}: the sweep has {shown(samples)} simulations; between 1 and {MAX_SAMPLES:,} "
                        "please")
    vehicle = sw.get("vehicle")
    if vehicle is not None:
        if not isinstance(vehicle, str):
            raise SpecError(f"{src}: [sweep] vehicle must be a path")
        vp = Path(vehicle)
        if not vp.is_absolute() and base is not None:
            vp = base / vp
        if not vp.exists():
            raise SpecError(f"{src}: [sweep] vehicle '{vehicle}': no such vehicle file")
        try:
            load_vehicle(vp)  # the file every task flies: refused here, not once per task
        except VehicleFileError as exc:
            raise SpecError(f"{src}: [sweep] vehicle '{vehicle}': {exc}") from None
        vehicle = str(vp.resolve())
    mission, success = {}, {}
    for table, keys, target in (("mission", MISSION_KEYS, mission), ("success", SUCCESS_KEYS, success)):
        t = data.get(table, {})
        if t and not survey:
            raise SpecError(f"{src}: [{table}] is for the survey manoeuvre, not a programme")
        if not isinstance(t, dict):
            raise SpecError(f"{src}: [{table}] must be a table")
        _unknown(src, table, t, keys)
        for k, v in t.items():
            target[k] = _number(src, f"[{table}] {k}", v, integer=k in INTEGER_KEYS, bounds=keys[k])
    if survey:
        mission = {**MISSION_DEFAULTS, **mission}
    kernel = sw.get("kernel", "auto")
    if kernel not in KERNELS:
        raise SpecError(f"{src}: [sweep] kernel must be one of {', '.join(KERNELS)}, got {kernel!r}")
    if kernel == "compiled":
        from rov_hil.model.batch_kernel import available

        if not available():
            raise SpecError(
                f'{src}: [sweep] kernel = "compiled" needs numba, which is not installed: pip install numba'
            )
    name = sw.get("name", Path(src).stem)
    if not isinstance(name, str):
        raise SpecError(f"{src}: [sweep] name must be a string")
    return SweepSpec(
        name, src, what, duration, draw, samples, seed, per_task, vehicle, dt_s, vary, mission, success, kernel
    )


def _programme_period(name: str) -> float:
    from rov_hil.model.programmes import programme

    return programme(name).period_s


__all__ = ["Quantity", "SpecError", "SweepSpec", "check_name", "load_spec", "parse_spec"]
