"""A prior 3-DOF model of a torpedo-shaped AUV from its geometry, with a covariance.

``derive_three_dof`` turns the physics of a hull (``HullPhysics``: dimensions, mass,
centre of gravity, thrust law, design point, empirical hydrodynamic factors) into the
coefficients of the observer paper's eqs. (6)-(8) (navfusion.model.three_dof), term by term
as docs/currents.md section 1 derives Gavia's:

- masses m_x = m - X_udot, m_y = m - Y_vdot, m_z = m - Z_wdot from the prolate-spheroid
  added mass (Lamb's k-factors, navfusion.model.hull; Fossen 2011 ch. 6);
- rigid-body terms of Fossen's eqs. (3)-(5) about the centre of buoyancy: -m z_g qdot,
  m x_g (q^2 + r^2), m y_g rdot in surge, -m x_g rdot, m y_g r^2, -m z_g q r in sway,
  m x_g qdot, m z_g q^2, -m y_g r q in heave, and the centripetal -m w q, m v r, -m u r,
  m u q; the added-mass Coriolis terms Z_wdot w q, -Y_vdot v r, X_udot u r, -X_udot u q;
- axial drag X_u|u| = -1/2 rho C_d A_f (A_f = pi D^2 / 4) and the thrust T = Xn N|N|;
- cross-flow drag integrated over the hull (strip theory, Prestero 2001 ch. 3):
  Y_v|v| = Z_w|w| = -1/2 rho C_dc int 2R dx, Y_r|r| = -Z_q|q| = -1/2 rho C_dc int 2R x|x| dx;
- body lift Y = -1/2 rho D^2 c_yd u (v + x_cp r) at its centre of pressure (Hoerner, after
  Prestero 2001), fin lift of the fins of each plane -1/2 rho S c_La u (v + x_fin r)
  (Helmbold's slope); Z likewise with (w - x q);
- hydrostatics (B - W) sin(theta) in surge and (W - B) cos(theta) in heave.

``geometry_prior`` builds the ``HullPhysics`` of a vehicle known only by its mission.toml
[vehicle] table (length, diameter, mass; optionally fin area and count, propeller diameter,
nominal rpm and speed, centre of gravity), filling the rest with empirical factors whose
standard uncertainties (``FACTORS``) are propagated to the coefficients to first order
(central differences), plus an independent STRUCTURE_FRACTION of each coefficient for what
the 3-DOF model lumps or leaves out (the cross terms of (v + x r)|v + x r|, stall, the
shape of a real hull against the spheroid): the prior's covariance. Without that term the
propagated covariance is singular (one factor moves several coefficients together, as
X_wq = Z_wdot and X_vr = -Y_vdot) and would hold their relations exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from navfusion.model.hull import (
    RHO_SEA,
    helmbold_lift_slope,
    hull_radius,
    spheroid_added_mass,
)
from navfusion.model.three_dof import ThreeDofParams

GRAVITY = 9.81  # m/s^2, flat-Earth dynamics as in the simulator
STRUCTURE_FRACTION = 0.05  # independent doubt of each coefficient on the model's structure
# profile of an unknown hull, as fractions of length / diameter (Gavia's: 0.25 m nose and
# 0.55 m tail cone on 2.7 m, 0.06 m hub on 0.2 m)
NOSE_FRACTION, TAIL_FRACTION, TAIL_END_RATIO = 0.25 / 2.7, 0.55 / 2.7, 0.3


@dataclass(frozen=True)
class HullPhysics:
    """Everything ``derive_three_dof`` needs, SI units, body origin at the centre of
    buoyancy, FRD. ``fin_lift_slope`` None is Helmbold's slope of the fin's span and chord;
    ``drag_coefficient`` None balances the thrust at the design point (nominal rpm and
    speed); ``added_mass_scale`` and ``fin_lift_scale`` scale the spheroid's added mass and
    the fin lift (1 nominal: the empirical factors of a prior)."""

    length: float
    diameter: float
    mass: float
    thrust_coefficient: float  # Xn [N/rpm^2], T = Xn N|N|
    nominal_rpm: float | None = None
    nominal_speed: float | None = None  # m/s through water at nominal_rpm
    drag_coefficient: float | None = None  # C_d on the frontal area
    rho: float = RHO_SEA
    gravity: float = GRAVITY
    buoyancy_excess: float = 0.0  # N, B - W
    x_g: float = 0.0
    y_g: float = 0.0
    z_g: float = 0.0
    nose_length: float | None = None  # m; None: NOSE_FRACTION of the length
    tail_length: float | None = None
    tail_end_diameter: float | None = None
    cross_flow_cd: float = 1.1
    body_lift_coefficient: float = 1.2
    body_lift_cp: float = 0.65  # fraction of L from the nose
    fin_span: float = 0.1
    fin_chord: float = 0.1
    fin_count: int = 4  # cruciform: fin_count / 2 fins per plane
    fin_x_from_tail: float = 0.2  # m, fin quarter chord ahead of the tail end
    fin_lift_slope: float | None = None  # 1/rad per fin
    added_mass_scale: float = 1.0
    fin_lift_scale: float = 1.0

    def profile(self) -> tuple[float, float, float]:
        """(nose_length, tail_length, tail_end_diameter) [m], defaults filled in."""
        return (
            NOSE_FRACTION * self.length if self.nose_length is None else self.nose_length,
            TAIL_FRACTION * self.length if self.tail_length is None else self.tail_length,
            TAIL_END_RATIO * self.diameter
            if self.tail_end_diameter is None
            else self.tail_end_diameter,
        )

    def axial_drag(self) -> float:
        """X_u|u| [kg/m]: from the drag coefficient, else thrust = drag at the design point."""
        if self.drag_coefficient is not None:
            return -0.5 * self.rho * self.drag_coefficient * np.pi * self.diameter**2 / 4.0
        if self.nominal_rpm is None or self.nominal_speed is None:
            raise ValueError("axial drag needs a drag coefficient or a nominal rpm and speed")
        return -self.thrust_coefficient * self.nominal_rpm**2 / self.nominal_speed**2


def hull_integrals(h: HullPhysics, n: int = 2001) -> dict[str, float]:
    """Centre of buoyancy from the nose and the strip integrals of the hull profile
    (trapezoid rule on ``n`` stations): x_cb [m], int 2R dx [m^2], int 2R x|x| dx [m^4]
    with x = x_cb - s (body x, forward)."""
    nose, tail, end = h.profile()
    s = np.linspace(0.0, h.length, n)
    radius = hull_radius(s, h.length, h.diameter, nose, tail, end)
    area = np.pi * radius**2
    x_cb = float(np.trapezoid(area * s, s) / np.trapezoid(area, s))
    x = x_cb - s
    return {
        "x_cb": x_cb,
        "width": float(np.trapezoid(2 * radius, s)),
        "width_xx": float(np.trapezoid(2 * radius * x * np.abs(x), s)),
    }


def derive_three_dof(h: HullPhysics) -> ThreeDofParams:
    """The linear 3-DOF coefficients of a hull (module docstring; docs/currents.md sec. 1).

    Parameters
    ----------
    h : HullPhysics

    Returns
    -------
    ThreeDofParams
        kind "linear", xn = h.thrust_coefficient, surge_mass = m - X_udot.
    """
    m = h.mass
    added = spheroid_added_mass(h.length, h.diameter, h.rho)
    x_udot = h.added_mass_scale * added["X_udot"]
    y_vdot = h.added_mass_scale * added["Y_vdot"]
    z_wdot = h.added_mass_scale * added["Z_wdot"]
    m_x, m_y, m_z = m - x_udot, m - y_vdot, m - z_wdot
    geo = hull_integrals(h)
    q_dc = 0.5 * h.rho * h.cross_flow_cd
    y_vv = -q_dc * geo["width"]
    y_rr = -q_dc * geo["width_xx"]
    x_cp = geo["x_cb"] - h.body_lift_cp * h.length
    c_body = -0.5 * h.rho * h.diameter**2 * h.body_lift_coefficient
    slope = h.fin_lift_slope
    if slope is None:
        slope = helmbold_lift_slope(h.fin_span, h.fin_chord)
    per_plane = 0.5 * h.fin_count
    c_fin = 0.5 * h.rho * per_plane * h.fin_span * h.fin_chord * slope * h.fin_lift_scale
    x_fin = geo["x_cb"] - (h.length - h.fin_x_from_tail)
    y_uv = c_body - c_fin  # lift against the cross flow
    y_ur = c_body * x_cp - c_fin * x_fin
    b_minus_w = h.buoyancy_excess
    alpha = np.array([
        -m * h.z_g,                 # qdot
        m * h.y_g,                  # rdot
        h.axial_drag(),             # u|u|
        -m + z_wdot,                # w q
        m * h.x_g,                  # q^2
        m - y_vdot,                 # v r
        m * h.x_g,                  # r^2
        b_minus_w,                  # sin(theta)
    ]) / m_x  # fmt: skip
    beta = np.array([
        -m * h.x_g,                 # rdot (Y_rdot = 0 for the spheroid)
        y_vv,                       # v|v|
        y_rr,                       # r|r|
        m * h.y_g,                  # r^2
        -m + x_udot + y_ur,         # u r
        y_uv,                       # u v
        -m * h.z_g,                 # q r
    ]) / m_y  # fmt: skip
    gamma = np.array([
        m * h.x_g,                  # qdot (Z_qdot = 0 for the spheroid)
        y_vv,                       # w|w|
        -y_rr,                      # q|q|
        m - x_udot - y_ur,          # u q
        y_uv,                       # u w
        m * h.z_g,                  # q^2
        -m * h.y_g,                 # r q
        -b_minus_w,                 # cos(theta)
    ]) / m_z  # fmt: skip
    return ThreeDofParams(alpha, beta, gamma, xn=h.thrust_coefficient, surge_mass=m_x)


@dataclass(frozen=True)
class Factor:
    """An empirical factor of the prior: nominal value, standard uncertainty, source."""

    value: float
    sigma: float
    source: str


FACTORS = {
    "drag_coefficient": Factor(
        0.45, 0.2, "axial C_d on the frontal area with appendages: 0.27 for REMUS 100 "
        "(Prestero 2001), 0.695 for Gavia at its design point"),
    "thrust_kt": Factor(
        0.3, 0.2, "propeller thrust coefficient K_T at the working advance ratio, N the "
        "logged rpm: 0.2-0.4 on open-water charts, 0.02 for REMUS 100 at 1500 rpm"),
    "propeller_ratio": Factor(
        0.75, 0.15, "propeller diameter / hull diameter when the propeller is not given"),
    "speed_rel": Factor(0.0, 0.05, "relative error of the stated nominal speed"),
    "cruise_speed": Factor(
        1.7, 0.4, "m/s through water at the cruise rpm when no nominal speed is given: "
        "typical AUV cruise (Gavia 2.04, REMUS 100 1.54, REMUS 600 1.8)"),
    "nose_fraction": Factor(NOSE_FRACTION, 0.04, "nose length / L of an unknown profile"),
    "tail_fraction": Factor(TAIL_FRACTION, 0.1, "tail cone length / L of an unknown profile"),
    "cross_flow_cd": Factor(1.1, 0.2, "cylinder cross-flow drag, subcritical (Hoerner 1965)"),
    "body_lift_coefficient": Factor(1.2, 0.4, "c_yd of body lift (Hoerner; Prestero 2001)"),
    "body_lift_cp": Factor(0.65, 0.1, "centre of pressure of body lift, fraction of L"),
    "added_mass_scale": Factor(1.0, 0.1, "hull against the spheroid of its L and D"),
    "fin_lift_scale": Factor(1.0, 0.2, "Helmbold's slope against fins on a hull"),
    "fin_x_fraction": Factor(0.2 / 2.7, 0.03, "fin quarter chord ahead of the tail, of L"),
    "fin_area_scale": Factor(1.0, 0.5, "fin area when not given: (D/2)^2 per fin"),
    "buoyancy_fraction": Factor(7e-4, 2e-3, "(B - W) / W, trimmed slightly positive"),
    "x_g_fraction": Factor(0.0, 0.005, "x_g / L when the centre of gravity is not given"),
    "z_g_fraction": Factor(0.05, 0.05, "z_g / D when the centre of gravity is not given"),
    "cg_error": Factor(0.0, 0.002, "m, error of a stated centre of gravity per axis"),
}  # fmt: skip


@dataclass(frozen=True)
class GeometryPrior:
    """A geometry prior: the model, its coefficient covariance (layout of
    ``ThreeDofParams.theta``), the standard uncertainty of Xn and the hull it came from."""

    params: ThreeDofParams
    covariance: np.ndarray
    xn_sigma: float
    hull: HullPhysics

    @property
    def sigma(self) -> np.ndarray:
        """Standard errors of the coefficients (layout of ``ThreeDofParams.theta``)."""
        return np.sqrt(np.diag(self.covariance))


def _design_point(v: dict) -> tuple[float | None, str | None]:
    """(rpm, where its speed comes from: "stated", "cruise" or None) of mission keys ``v``:
    the nominal rpm, else the cruise rpm; its speed the nominal speed, else the typical
    cruise speed (factor ``cruise_speed``); None without an rpm."""
    rpm = v.get("nominal_rpm") if v.get("nominal_rpm") is not None else v.get("cruise_rpm")
    if rpm is None:
        return None, None
    return rpm, "stated" if v.get("nominal_speed") is not None else "cruise"


def _prior_hull(v: dict, f: dict, nominal: dict) -> HullPhysics:
    """The HullPhysics of mission keys ``v`` (GEOMETRY_KEYS) with factor values ``f``, the
    factors' nominal values ``nominal``."""
    length, diameter, mass = v["length"], v["diameter"], v["mass"]
    rpm, source = _design_point(v)
    speed = None
    if source == "stated":
        speed = v["nominal_speed"] * (1.0 + f["speed_rel"])
    elif source == "cruise":
        speed = f["cruise_speed"]  # a typical cruise at that rpm
    d_prop = v.get("propeller_diameter")
    drag = None
    if d_prop is not None or rpm is None or speed is None:
        # the propeller law T = K_T rho n^2 D_p^4, n = N / 60 rev/s (Carlton 2012 ch. 6)
        def law(kt, ratio):
            return kt * RHO_SEA * (d_prop or ratio * diameter) ** 4 / 3600.0

        xn = law(f["thrust_kt"], f["propeller_ratio"])
        if rpm is None or speed is None:
            # no design point: the drag of C_d, scaled by how far this Xn lies from the
            # nominal factors' (the a3 that keeps the steady speed of the nominal prior
            # given this Xn, which the model holds fixed): the thrust law's doubt lands
            # on a3, the coefficient identification can correct
            nominal_xn = law(nominal["thrust_kt"], nominal["propeller_ratio"])
            drag = f["drag_coefficient"] * xn / nominal_xn
    else:  # thrust balances the drag at the design point
        xn = 0.5 * RHO_SEA * f["drag_coefficient"] * np.pi * diameter**2 / 4 * speed**2 / rpm**2
    cg = v.get("cg")
    if cg is None:
        x_g, y_g, z_g = f["x_g_fraction"] * length, 0.0, f["z_g_fraction"] * diameter
    else:
        x_g, y_g, z_g = (float(c) + f["cg_error"] for c in cg)
    fin_area = v.get("fin_area")
    if fin_area is None:
        fin_area = (0.5 * diameter) ** 2 * f["fin_area_scale"]
    side = np.sqrt(fin_area)  # a square fin: span = chord
    return HullPhysics(
        length=length, diameter=diameter, mass=mass, thrust_coefficient=xn,
        nose_length=f["nose_fraction"] * length, tail_length=f["tail_fraction"] * length,
        nominal_rpm=rpm, nominal_speed=speed, drag_coefficient=drag,
        buoyancy_excess=f["buoyancy_fraction"] * mass * GRAVITY, x_g=x_g, y_g=y_g, z_g=z_g,
        cross_flow_cd=f["cross_flow_cd"], body_lift_coefficient=f["body_lift_coefficient"],
        body_lift_cp=f["body_lift_cp"], fin_span=side, fin_chord=side,
        fin_count=int(v.get("fin_count") or 4), fin_x_from_tail=f["fin_x_fraction"] * length,
        added_mass_scale=f["added_mass_scale"], fin_lift_scale=f["fin_lift_scale"],
    )  # fmt: skip


GEOMETRY_KEYS = (
    "length", "diameter", "mass", "fin_area", "fin_count", "propeller_diameter",
    "nominal_rpm", "nominal_speed", "cg",
)  # fmt: skip
PRIOR_KEYS = (*GEOMETRY_KEYS, "cruise_rpm")


def _used_factors(v: dict) -> list[str]:
    """The factors a vehicle's keys leave to the prior (the others do not enter)."""
    _, source = _design_point(v)
    has_point = source is not None
    has_prop = v.get("propeller_diameter") is not None
    used = ["nose_fraction", "tail_fraction", "cross_flow_cd", "body_lift_coefficient",
            "body_lift_cp", "added_mass_scale", "fin_lift_scale", "fin_x_fraction",
            "buoyancy_fraction"]  # fmt: skip
    if has_point:
        used.append("speed_rel" if source == "stated" else "cruise_speed")
    if has_prop or not has_point:
        used.append("thrust_kt")
        if not has_prop:
            used.append("propeller_ratio")
    if not has_point or not has_prop:
        used.append("drag_coefficient")
    used += ["cg_error"] if v.get("cg") is not None else ["x_g_fraction", "z_g_fraction"]
    if v.get("fin_area") is None:
        used.append("fin_area_scale")
    return used


def geometry_prior(vehicle: dict, factors: dict[str, Factor] | None = None) -> GeometryPrior:
    """The prior 3-DOF model of a vehicle from its geometry, with its covariance.

    Parameters
    ----------
    vehicle : dict
        mission.toml [vehicle] keys: length, diameter [m], mass [kg] (required);
        fin_area [m^2, one fin], fin_count, propeller_diameter [m], nominal_rpm,
        nominal_speed [m/s through water at nominal_rpm], cg [x, y, z] [m, body FRD from
        the centre of buoyancy] (optional; None or absent means unknown); cruise_rpm, the
        rpm the vehicle usually runs at (e.g. the median of its log), which without a
        nominal speed takes the typical cruise speed (factor ``cruise_speed``) as the
        design point.
    factors : dict, optional
        Empirical factors overriding ``FACTORS`` entries.

    Returns
    -------
    GeometryPrior
        Nominal model (``derive_three_dof`` at the nominal factors) and the first-order
        covariance J S J^T + diag((STRUCTURE_FRACTION theta)^2), S the diagonal of the
        factors' variances, J by central differences of the coefficients.
    """
    v = {k: vehicle.get(k) for k in PRIOR_KEYS}
    for key in ("length", "diameter", "mass"):
        if not (v[key] is not None and float(v[key]) > 0.0):
            raise ValueError(f"a geometry prior needs a positive {key}")
    table = {**FACTORS, **(factors or {})}
    nominal = {k: f.value for k, f in table.items()}
    hull = _prior_hull(v, nominal, nominal)
    params = derive_three_dof(hull)
    used = _used_factors(v)
    jac = np.empty((params.theta.size, len(used)))
    d_xn = np.empty(len(used))
    for j, key in enumerate(used):
        step = 1e-4 * max(abs(nominal[key]), table[key].sigma)
        ends = []
        for sign in (1.0, -1.0):
            f = {**nominal, key: nominal[key] + sign * step}
            p = derive_three_dof(_prior_hull(v, f, nominal))
            ends.append((p.theta, p.xn))
        jac[:, j] = (ends[0][0] - ends[1][0]) / (2 * step)
        d_xn[j] = (ends[0][1] - ends[1][1]) / (2 * step)
    s2 = np.array([table[k].sigma ** 2 for k in used])
    cov = (jac * s2) @ jac.T + np.diag((STRUCTURE_FRACTION * params.theta) ** 2)
    return GeometryPrior(params.with_covariance(cov), cov, float(np.sqrt(d_xn**2 @ s2)), hull)
