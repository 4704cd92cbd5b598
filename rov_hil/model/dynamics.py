"""Fossen's 6-DOF equations for AMC ROV-IV as pure functions (docs/MODEL.md).

State x (13): position in NED [m] (north, east, down), attitude quaternion body->NED
(qw, qx, qy, qz), body velocity nu = (u, v, w, p, q, r) over ground [m/s, rad/s].
Input: generalised thruster force tau (6) in body axes, held over a step.

The rate function is written on components with nothing but arithmetic, so one body of
code evaluates a single vehicle on Python floats (fast for real time: no per-op numpy
overhead on 13-vectors) and a batch on numpy rows of shape (N,) (vehicles, parameter sets
or log segments side by side). Attitude is a unit quaternion: no trigonometry, no gimbal lock.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace

import numpy as np

from rov_hil.core.jit import straight_jitable
from rov_hil.model.force_terms import STATE_TERMS, state_term_values
from rov_hil.model.vehicle import Vehicle

STATE_SIZE = 13
# The state's entries by name, as python-control names them: x[IDX["u"]] reads as physics.
STATE_NAMES = ("north", "east", "down", "qw", "qx", "qy", "qz", "u", "v", "w", "p", "q", "r")
IDX = {name: i for i, name in enumerate(STATE_NAMES)}
IDX_POS = slice(0, 3)
IDX_QUAT = slice(3, 7)
IDX_NU = slice(7, 13)


@dataclass(frozen=True)
class PlantParams:
    """Constants of the rate function, precombined once (floats, or (N,) arrays for a batch)."""

    m1: float  # m + a1 ... total surge/sway/heave inertia
    m2: float
    m3: float
    j4: float  # Ix + a4 ...
    j5: float
    j6: float
    a1: float
    a2: float
    a3: float
    lin: tuple  # 6 linear damping magnitudes
    quad: tuple  # 6 quadratic damping magnitudes
    w_minus_b_N: float
    hx: float  # h = W r_g - B r_b: restoring moment is h x g_body
    hy: float
    hz: float
    current_n: float
    current_e: float
    current_d: float
    tether_c: float
    anchor_n: float
    anchor_e: float
    # [effects.extra_force]: (6, number of terms) coefficients (rov_hil.model.force_terms);
    # (N, 6, number of terms) in a batch.
    extra_coef: np.ndarray
    # Branches taken in Python, once per call: zero effects cost nothing.
    has_current: bool
    has_tether: bool
    has_extra: bool

    @property
    def inverse_inertia(self) -> tuple:
        return (1.0 / self.m1, 1.0 / self.m2, 1.0 / self.m3, 1.0 / self.j4, 1.0 / self.j5, 1.0 / self.j6)


def _nonzero(value) -> bool:
    return bool(np.any(np.asarray(value) != 0))


def plant_params(vehicle: Vehicle) -> PlantParams:
    """Combine a vehicle's coefficients (and its effects) into rate-function constants."""
    fx = vehicle.effects
    dofs = ("surge", "sway", "heave", "roll", "pitch", "yaw")
    am = [a * fx.get("added_mass_scale", d) for a, d in zip(vehicle.added_mass, dofs)]
    lin = tuple(c * fx.get("damping_scale", f"{d}_linear") for c, d in zip(vehicle.damping_linear, dofs))
    quad = tuple(
        c * fx.get("damping_scale", f"{d}_quadratic") for c, d in zip(vehicle.damping_quadratic, dofs)
    )
    m = vehicle.mass_kg
    ix, iy, iz = vehicle.inertia_kg_m2
    weight = vehicle.weight_N
    buoyancy = vehicle.buoyancy_N + fx.get("buoyancy_offset", "net_buoyancy_N")
    xb = vehicle.cb_m[0] + fx.get("cb_offset", "x_m")
    yb = vehicle.cb_m[1] + fx.get("cb_offset", "y_m")
    zb = vehicle.cb_m[2]
    xg, yg, zg = vehicle.cg_m
    cur = (fx.get("current", "north_m_s"), fx.get("current", "east_m_s"), fx.get("current", "down_m_s"))
    tether = fx.get("tether_drag", "coefficient_N_s2_m3")
    extra = fx.extra_force_matrix()
    return PlantParams(
        m1=m + am[0], m2=m + am[1], m3=m + am[2],
        j4=ix + am[3], j5=iy + am[4], j6=iz + am[5],
        a1=am[0], a2=am[1], a3=am[2],
        lin=lin, quad=quad,
        w_minus_b_N=weight - buoyancy,
        hx=weight * xg - buoyancy * xb,
        hy=weight * yg - buoyancy * yb,
        hz=weight * zg - buoyancy * zb,
        current_n=cur[0], current_e=cur[1], current_d=cur[2],
        tether_c=tether,
        anchor_n=fx.get("tether_drag", "anchor_north_m"),
        anchor_e=fx.get("tether_drag", "anchor_east_m"),
        extra_coef=extra,
        has_current=any(c != 0 for c in cur),
        has_tether=tether != 0,
        has_extra=bool(np.any(extra)),
    )


def stack_params(params: Sequence[PlantParams]) -> PlantParams:
    """Stack N parameter sets into one PlantParams of (N,) arrays for a batch run."""
    out = {}
    for f in fields(PlantParams):
        vals = [getattr(p, f.name) for p in params]
        if f.name in ("lin", "quad"):
            out[f.name] = tuple(np.array([v[i] for v in vals]) for i in range(6))
        elif f.name.startswith("has_"):
            out[f.name] = any(vals)
        else:
            out[f.name] = np.array(vals, dtype=float)
    return PlantParams(**out)


@straight_jitable
def rotation_elements(qw, qx, qy, qz):
    """Rotation matrix body->NED from a unit quaternion, row-major 9-tuple."""
    xx, yy, zz = qx * qx, qy * qy, qz * qz
    xy, xz, yz = qx * qy, qx * qz, qy * qz
    wx, wy, wz = qw * qx, qw * qy, qw * qz
    return (
        1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy),
        2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx),
        2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy),
    )


def rates(x, tau, p: PlantParams, tau_disturbance=None):
    """State derivative on components: x is 13 floats or 13 (N,) rows; returns a 13-tuple.

    Compiled (rov_hil.model._compiled.rates, this function as written), p is a ScalarParams
    of one vehicle and the extra force's state terms are _compiled.extra_state_force
    (numba's overload of this module's _extra_state_force, whose plan cache is Python)."""
    n, e, d, qw, qx, qy, qz, u, v, w, pr, qr, rr = x
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation_elements(qw, qx, qy, qz)

    if p.has_current:
        # Constant irrotational current in NED, seen in body axes.
        cn, ce, cd = p.current_n, p.current_e, p.current_d
        ucb = r00 * cn + r10 * ce + r20 * cd
        vcb = r01 * cn + r11 * ce + r21 * cd
        wcb = r02 * cn + r12 * ce + r22 * cd
        ur, vr, wr = u - ucb, v - vcb, w - wcb
    else:
        ur, vr, wr = u, v, w

    lin, quad = p.lin, p.quad
    # Generalised force: tau - C(nu_r) nu_r - D(nu_r) nu_r - g(eta). C combines rigid body
    # and added mass (Kirchhoff form, with the Munk moments).
    f1 = tau[0] - (p.m3 * qr * wr - p.m2 * rr * vr) - (lin[0] + quad[0] * abs(ur)) * ur + p.w_minus_b_N * r20
    f2 = tau[1] - (p.m1 * rr * ur - p.m3 * pr * wr) - (lin[1] + quad[1] * abs(vr)) * vr + p.w_minus_b_N * r21
    f3 = tau[2] - (p.m2 * pr * vr - p.m1 * qr * ur) - (lin[2] + quad[2] * abs(wr)) * wr + p.w_minus_b_N * r22
    f4 = (
        tau[3]
        - ((p.j6 - p.j5) * qr * rr + (p.a3 - p.a2) * vr * wr)
        - (lin[3] + quad[3] * abs(pr)) * pr
        + (p.hy * r22 - p.hz * r21)
    )
    f5 = (
        tau[4]
        - ((p.j4 - p.j6) * rr * pr + (p.a1 - p.a3) * wr * ur)
        - (lin[4] + quad[4] * abs(qr)) * qr
        + (p.hz * r20 - p.hx * r22)
    )
    f6 = (
        tau[5]
        - ((p.j5 - p.j4) * pr * qr + (p.a2 - p.a1) * ur * vr)
        - (lin[5] + quad[5] * abs(rr)) * rr
        + (p.hx * r21 - p.hy * r20)
    )
    if p.has_tether:
        vn = r00 * ur + r01 * vr + r02 * wr
        ve = r10 * ur + r11 * vr + r12 * wr
        dn, de = n - p.anchor_n, e - p.anchor_e
        # np.sqrt, not ** 0.5: C's pow(s, 0.5) is not always the square root, and compiled
        # code and numpy take the square root.
        length = np.sqrt(dn * dn + de * de + d * d)
        k = p.tether_c * length * np.sqrt(vn * vn + ve * ve)
        fn, fe = -k * vn, -k * ve
        f1 = f1 + r00 * fn + r10 * fe
        f2 = f2 + r01 * fn + r11 * fe
        f3 = f3 + r02 * fn + r12 * fe
    if p.has_extra:
        f1, f2, f3, f4, f5, f6 = _extra_state_force(x, p.extra_coef, (f1, f2, f3, f4, f5, f6))
    if tau_disturbance is not None:
        f1, f2, f3 = f1 + tau_disturbance[0], f2 + tau_disturbance[1], f3 + tau_disturbance[2]
        f4, f5, f6 = f4 + tau_disturbance[3], f5 + tau_disturbance[4], f6 + tau_disturbance[5]

    du, dv, dw = f1 / p.m1, f2 / p.m2, f3 / p.m3
    if p.has_current:
        # nu = nu_r + nu_c and d/dt (R^T v_c) = -omega x v_c in body axes.
        du = du - (qr * wcb - rr * vcb)
        dv = dv - (rr * ucb - pr * wcb)
        dw = dw - (pr * vcb - qr * ucb)
    return (
        r00 * u + r01 * v + r02 * w,
        r10 * u + r11 * v + r12 * w,
        r20 * u + r21 * v + r22 * w,
        0.5 * (-qx * pr - qy * qr - qz * rr),
        0.5 * (qw * pr + qy * rr - qz * qr),
        0.5 * (qw * qr + qz * pr - qx * rr),
        0.5 * (qw * rr + qx * qr - qy * pr),
        du,
        dv,
        dw,
        f4 / p.j4,
        f5 / p.j5,
        f6 / p.j6,
    )


_EXTRA_PLANS: dict[int, tuple] = {}


def _extra_plan(coef: np.ndarray) -> tuple:
    """(state term indices, [(term, [(dof, coefficients)])]) of a coefficient array, cached
    per array: a batch calls the rate function four times a step with the same one."""
    hit = _EXTRA_PLANS.get(id(coef))
    if hit is not None and hit[0] is coef:
        return hit[1]
    used = coef.reshape(-1, coef.shape[-1]).any(axis=0)
    index = [j for j in STATE_TERMS if used[j]]
    per = []
    for j in index:
        c = coef[..., :, j]
        per.append([(i, c[..., i]) for i in range(6) if np.any(c[..., i])])
    if len(_EXTRA_PLANS) > 256:
        _EXTRA_PLANS.clear()
    _EXTRA_PLANS[id(coef)] = (coef, (index, per))
    return index, per


def _extra_state_force(x, coef: np.ndarray, f: tuple) -> tuple:
    """f plus the state terms of [effects.extra_force] (the input terms are in tau)."""
    index, per = _extra_plan(coef)
    if not index:
        return f
    out = list(f)
    for val, dofs in zip(state_term_values(index, x), per):
        for i, ci in dofs:
            out[i] = out[i] + ci * val
    return tuple(out)


def state_derivative(t: float, x: np.ndarray, u: np.ndarray, params: PlantParams) -> np.ndarray:
    """x_dot = f(t, x, u, params) with u = tau (6) [N, N m]; x of shape (13,) or (13, N)."""
    del t  # time-invariant plant
    return np.array(rates(tuple(x), tuple(u), params))


def energy_J(x: np.ndarray, params: PlantParams) -> np.ndarray:
    """Kinetic (with added mass) plus potential energy; conserved without damping or input."""
    n, e, d, qw, qx, qy, qz, u, v, w, pr, qr, rr = x
    _, _, _, _, _, _, r20, r21, r22 = rotation_elements(qw, qx, qy, qz)
    kinetic = 0.5 * (p_sq(u) * params.m1 + p_sq(v) * params.m2 + p_sq(w) * params.m3)
    kinetic = kinetic + 0.5 * (p_sq(pr) * params.j4 + p_sq(qr) * params.j5 + p_sq(rr) * params.j6)
    # U = -(W - B) z_down - h . g_body (h = W r_g - B r_b): gradient gives the restoring terms.
    potential = -params.w_minus_b_N * d - (params.hx * r20 + params.hy * r21 + params.hz * r22)
    return kinetic + potential


def p_sq(a):
    return a * a


def normalise_quaternion(x):
    """Scale the quaternion part of a component list/array to unit norm (in place for lists).

    A square root, not ** 0.5: C's pow(s, 0.5) is not always sqrt(s), and the compiled RK4
    (rov_hil.model._compiled.rk4_into) takes the square root."""
    s = x[3] * x[3] + x[4] * x[4] + x[5] * x[5] + x[6] * x[6]
    norm = math.sqrt(s) if isinstance(s, float) else np.sqrt(s)
    x[3], x[4], x[5], x[6] = x[3] / norm, x[4] / norm, x[5] / norm, x[6] / norm
    return x


def with_current(params: PlantParams, north_m_s: float, east_m_s: float, down_m_s: float = 0.0) -> PlantParams:
    """A copy of params with a different constant NED current."""
    return replace(
        params,
        current_n=north_m_s,
        current_e=east_m_s,
        current_d=down_m_s,
        has_current=any(c != 0 for c in (north_m_s, east_m_s, down_m_s)),
    )
