"""Sliding-mode position control with the valve area as input (Ch. III sec. 4, Ch. IV sec. 3.b).

Both chapters use the third-order sliding surface (Ch. III eqs. 19-20, Ch. IV
eqs. 13-14), with e = x - x_d::

    s = (x'' - x_d'') + 2 lam (x' - x_d') + lam^2 (x - x_d)

and the load M x'' + B x' = P_a A_a - P_b A_b - P_atm A_r (eq. 1 / eq. 8,
Coulomb friction neglected by the controller), so::

    M s' = P_a' A_a - P_b' A_b - B x'' - M (x_d''' - 2 lam (x'' - x_d'') - lam^2 (x' - x_d'))

Derivation of the equivalent control (what the code does; where it departs
from the printed equations it says why).

Pneumatic (Ch. III eq. 2, adiabatic, T = supply temperature): with the
4-way constraint A_v = A_va = -A_vb (eq. 23) the mass flows are linear in the
area, mdot_a = A_v f_a(sigma), mdot_b = -A_v f_b(-sigma), where sigma =
sign(A_v) and f(+) = C_e p_s Psi(P/p_s)/sqrt(R T) (charging from the supply),
f(-) = C_e P Psi(p_atm/P)/sqrt(R T) (discharging to the atmosphere), Psi the
orifice flow function of :mod:`pipeline.physics.orifice` (choked or not).
Then M s' = D(sigma) A_v - N with::

    N = gamma x' (P_a A_a^2/V_a + P_b A_b^2/V_b) + B x'' + M (x_d''' - 2 lam e'' - lam^2 e')
    D(sigma) = gamma R T (A_a f_a(sigma)/V_a + A_b f_b(-sigma)/V_b)

and s' = 0 gives A_eq = N / D(sigma): eq. (24).  Eq. (24)'s psi is the
orifice law (its unchoked form P_u r^(1/gamma) sqrt(1 - r^((gamma-1)/gamma))
sqrt(2 gamma/(R(gamma-1))) equals P_u sqrt(2 gamma/((gamma-1)R)(r^(2/gamma) -
r^((gamma+1)/gamma))), and its choked form is the correct one, unlike eq. 3's
printed choked branch).  The printed denominator
"R T gamma (C_f/sqrt T)(P_ua psi_a A_a/V_a + ...)" counts the upstream
pressure twice (its psi already contains P_u); here the flow per unit area
is the orifice law itself.

Choosing sigma (the text glosses over it): for A_v > 0 chamber A charges
from the supply and B vents, for A_v < 0 the reverse, so D depends on the
sign of the answer.  Both candidates N/D(+) and N/D(-) are computed and the
consistent one kept; with D(+), D(-) > 0 (supply above both chambers, both
above the atmosphere) exactly one is consistent and it has the sign of N
(the map A_v -> s' is continuous and increasing, so A_eq is unique).  If the
consistent side has no flow authority (D <= 0, e.g. a chamber at the supply
pressure) the command saturates towards the sign of N.

Robust term (eq. 25): A_v = A_eq - k sat(s/phi), then clipped to +/- the
valve's maximum area.  Sign check: M s' = D (A_v - A_eq) = -D k sat(s/phi)
with D > 0, so the term drives s to zero as it must (eq. 25's minus sign is
right).  If the robust term flips the sign of A_v, the actual flow uses the
other side's D, which is still positive: s' keeps the sign of -s (the
correction is merely weighted by a different gain).  Units: k [m^2], phi
[m/s^2] (s is an acceleration), lam [1/s].

Chemofluidic (Ch. IV eqs. 6, 7, 15-21): the chamber law is the first-law
form P' = [(gamma-1)(H_in - H_out - Q) - gamma P V'] / V with H = mdot phi
(eq. 17, phi of eq. 20: the specific enthalpy of the products, x_O2 c_pO2
T_ex + x_H2O (h_f + x h_fg)).  The same steps give::

    N = gamma x' (P_a A_a^2/V_a + P_b A_b^2/V_b) + (gamma-1)(A_a Q_a/V_a - A_b Q_b/V_b)
        + B x'' + M (x_d''' - 2 lam e'' - lam^2 e')
    D(sigma) = (gamma-1)(A_a f_a(sigma) phi_a(sigma)/V_a + A_b f_b(-sigma) phi_b(-sigma)/V_b)

with f computed with the product gas R_m, gamma and valve gas temperature.
Eq. (18) as printed lost the '+' before B x'' and the piston areas A_a, A_b
on the heat-loss terms (Q/V alone is not a force rate; dimensional check),
and again counts P_u twice in the denominator.  phi(+) is the enthalpy of
the gas entering from the reservoir and phi(-) that of the exhaust; the
text uses eq. (17) for both (the default here), and the two may be given
separately.  The heat loss of each chamber is eq. (44) with its constant
T_high: Q = (k_ch A/l)(T_high - T_atm) from the rig's product-gas table.

Speed: the njit functions below take the rig NamedTuples and are meant for
njit callers (the emulator).  From Python, unboxing a rig that holds a string
costs ~40 us per call, so per-sample Python callers should use
:class:`PneumaticSlidingModeController` / :class:`ChemofluidicSlidingModeController`,
which pack the rig once into a flat float tuple (~2 us per call).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from pipeline.errors import ParameterError
from pipeline.physics.orifice import valve_chamber_mass_flow
from pipeline.physics.params import ChemofluidicRig, PneumaticRig
from pipeline.physics.thermochem import product_enthalpy, product_mass_fractions, saturated_water_enthalpies

__all__ = [
    "SlidingModeGains",
    "pneumatic_smc_area",
    "chemofluidic_smc_area",
    "sliding_surface",
    "PneumaticSlidingModeController",
    "ChemofluidicSlidingModeController",
    "product_specific_enthalpy",
    "chamber_heat_loss",
    "sine_reference",
    "square_reference",
    "sweep_reference",
]


class SlidingModeGains(NamedTuple):
    """Gains of the sliding-mode position controller (Ch. III eqs. 19-26)."""

    lambda_: float  # surface bandwidth lam [1/s]
    k: float  # robustness gain [m^2] (valve area)
    phi: float  # boundary-layer thickness [m/s^2]


@njit(cache=True)
def sliding_surface(x, v, a, xd, vd, ad, lambda_):
    """s = (x'' - x_d'') + 2 lam (x' - x_d') + lam^2 (x - x_d) [m/s^2], Ch. III eq. (20)."""
    return (a - ad) + 2.0 * lambda_ * (v - vd) + lambda_ * lambda_ * (x - xd)


@njit(cache=True)
def _sat(y):
    if y > 1.0:
        return 1.0
    if y < -1.0:
        return -1.0
    return y


@njit(cache=True)
def _select_equivalent_area(numerator, d_plus, d_minus, max_area):
    """Consistent-sign solution of D(sign A) A = N (see module docstring)."""
    if numerator > 0.0:
        if d_plus > 0.0:
            return numerator / d_plus
        return max_area
    if numerator < 0.0:
        if d_minus > 0.0:
            return numerator / d_minus
        return -max_area
    return 0.0


@njit(cache=True)
def _pneumatic_smc_kernel(x, v, a, pa, pb, ps, xd, vd, ad, jd, p, lam, k, phi):
    """Flat-parameter kernel; p = (A_a, A_b, A_r, L, V0a, V0b, M, B, C_e, A_max, R, gamma, T, p_atm).

    Returns (area, s, A_eq).
    """
    area_a, area_b, stroke, dead_a, dead_b = p[0], p[1], p[3], p[4], p[5]
    mass, visc, cd, max_area, gas_r, gamma, temp, patm = p[6], p[7], p[8], p[9], p[10], p[11], p[12], p[13]
    va = max(dead_a + area_a * x, 1e-12)
    vb = max(dead_b + area_b * (stroke - x), 1e-12)
    e, ev, ea = x - xd, v - vd, a - ad
    s = ea + 2.0 * lam * ev + lam * lam * e
    numerator = (gamma * v * (pa * area_a * area_a / va + pb * area_b * area_b / vb) + visc * a
                 + mass * (jd - 2.0 * lam * ea - lam * lam * ev))
    # flow per unit signed area (the orifice law is linear in the area)
    fa_p = valve_chamber_mass_flow(1.0, cd, pa, ps, patm, temp, gas_r, gamma)
    fa_m = -valve_chamber_mass_flow(-1.0, cd, pa, ps, patm, temp, gas_r, gamma)
    fb_p = valve_chamber_mass_flow(1.0, cd, pb, ps, patm, temp, gas_r, gamma)
    fb_m = -valve_chamber_mass_flow(-1.0, cd, pb, ps, patm, temp, gas_r, gamma)
    grt = gamma * gas_r * temp
    d_plus = grt * (area_a * fa_p / va + area_b * fb_m / vb)  # A charges, B vents
    d_minus = grt * (area_a * fa_m / va + area_b * fb_p / vb)  # B charges, A vents
    a_eq = _select_equivalent_area(numerator, d_plus, d_minus, max_area)
    area = a_eq - k * _sat(s / phi)
    if area > max_area:
        area = max_area
    elif area < -max_area:
        area = -max_area
    return area, s, a_eq


@njit(cache=True)
def _chemofluidic_smc_kernel(x, v, a, pa, pb, pr, xd, vd, ad, jd, p, lam, k, phi):
    """Flat-parameter kernel; p = (A_a, A_b, A_r, L, V0a, V0b, M, B, C_e, A_max, R_m, gamma, T_gas,
    p_atm, Q_a, Q_b, h_in, h_out).  Returns (area, s, A_eq)."""
    area_a, area_b, stroke, dead_a, dead_b = p[0], p[1], p[3], p[4], p[5]
    mass, visc, cd, max_area, gas_r, gamma, temp, patm = p[6], p[7], p[8], p[9], p[10], p[11], p[12], p[13]
    q_a, q_b, h_in, h_out = p[14], p[15], p[16], p[17]
    va = max(dead_a + area_a * x, 1e-12)
    vb = max(dead_b + area_b * (stroke - x), 1e-12)
    e, ev, ea = x - xd, v - vd, a - ad
    s = ea + 2.0 * lam * ev + lam * lam * e
    g1 = gamma - 1.0
    numerator = (gamma * v * (pa * area_a * area_a / va + pb * area_b * area_b / vb)
                 + g1 * (area_a * q_a / va - area_b * q_b / vb) + visc * a
                 + mass * (jd - 2.0 * lam * ea - lam * lam * ev))
    fa_p = valve_chamber_mass_flow(1.0, cd, pa, pr, patm, temp, gas_r, gamma)
    fa_m = -valve_chamber_mass_flow(-1.0, cd, pa, pr, patm, temp, gas_r, gamma)
    fb_p = valve_chamber_mass_flow(1.0, cd, pb, pr, patm, temp, gas_r, gamma)
    fb_m = -valve_chamber_mass_flow(-1.0, cd, pb, pr, patm, temp, gas_r, gamma)
    d_plus = g1 * (area_a * fa_p * h_in / va + area_b * fb_m * h_out / vb)
    d_minus = g1 * (area_a * fa_m * h_out / va + area_b * fb_p * h_in / vb)
    a_eq = _select_equivalent_area(numerator, d_plus, d_minus, max_area)
    area = a_eq - k * _sat(s / phi)
    if area > max_area:
        area = max_area
    elif area < -max_area:
        area = -max_area
    return area, s, a_eq


@njit(cache=True)
def _pneumatic_params(rig):
    c, ld, vl, g = rig.cylinder, rig.load, rig.valve, rig.gas
    return (c.area_a, c.area_b, c.rod_area, c.stroke, c.dead_volume_a, c.dead_volume_b,
            ld.mass, ld.viscous_friction, vl.discharge_coefficient, vl.max_area,
            g.gas_constant, g.gamma, g.temperature, rig.atmospheric_pressure)


@njit(cache=True)
def pneumatic_smc_area(x, v, a, pa, pb, ps, xd, vd, ad, jd, rig, gains):
    """Signed geometric valve area [m^2] of the pneumatic sliding-mode controller.

    Ch. III eqs. (19)-(26) (derivation and corrections in the module
    docstring).  Inputs: position x [m], velocity v [m/s], acceleration a
    [m/s^2], chamber pressures pa, pb and supply pressure ps [Pa abs], the
    reference and its first three derivatives xd, vd, ad, jd, a
    :class:`~pipeline.physics.params.PneumaticRig` and
    :class:`SlidingModeGains`.  Positive area: chamber A to the supply, B to
    the exhaust.  Saturated to +/- rig.valve.max_area.
    """
    p = _pneumatic_params(rig)
    return _pneumatic_smc_kernel(x, v, a, pa, pb, ps, xd, vd, ad, jd, p,
                                 gains.lambda_, gains.k, gains.phi)[0]


# ---------------------------------------------------------------- chemofluidic

@njit(cache=True)
def _rig_product_enthalpy(rig):
    """phi of eq. (20) from the rig's derived steam-table values (NaN if the rig lacks them)."""
    prod = rig.products
    x_h2o, x_o2 = product_mass_fractions(rig.propellant.mass_fraction_h2o2)
    return product_enthalpy(x_o2, prod.oxygen_specific_heat, prod.exhaust_temperature, x_h2o,
                            prod.saturated_liquid_enthalpy, prod.vaporisation_enthalpy, prod.dryness_fraction)


def product_specific_enthalpy(rig: ChemofluidicRig) -> float:
    """Specific enthalpy phi(T) of the products [J/kg], Ch. IV eq. (20) (= Ch. II eq. 43).

    phi = x_O2 (c_p)_O2 (T_ex - 273.15 K) + x_H2O (h_f + x h_fg) by
    :func:`pipeline.physics.thermochem.product_enthalpy` (steam-table
    reference, see that module), at the rig's exhaust temperature and dryness
    fraction.  h_f and h_fg come from the rig (derived by the loader) or, for a
    hand-built rig without them, from CoolProp.
    """
    prod = rig.products
    h_f, h_fg = prod.saturated_liquid_enthalpy, prod.vaporisation_enthalpy
    if not (math.isfinite(h_f) and math.isfinite(h_fg)):
        h_f, h_fg = saturated_water_enthalpies(prod.exhaust_temperature)
    x_h2o, x_o2 = product_mass_fractions(rig.propellant.mass_fraction_h2o2)
    return float(product_enthalpy(x_o2, prod.oxygen_specific_heat, prod.exhaust_temperature, x_h2o,
                                  h_f, h_fg, prod.dryness_fraction))


@njit(cache=True)
def chamber_heat_loss(rig):
    """Heat lost by each chamber [W], Ch. II eq. (44): (k_ch A / l)(T_high - T_atm), held constant."""
    return rig.products.chamber_heat_loss * rig.products.wall_temperature_difference


@njit(cache=True)
def _chemofluidic_params(rig, h_in, h_out):
    c, ld, vl, g = rig.cylinder, rig.load, rig.valve, rig.products.gas
    q = chamber_heat_loss(rig)
    return (c.area_a, c.area_b, c.rod_area, c.stroke, c.dead_volume_a, c.dead_volume_b,
            ld.mass, ld.viscous_friction, vl.discharge_coefficient, vl.max_area,
            g.gas_constant, g.gamma, g.temperature, rig.atmospheric_pressure, q, q, h_in, h_out)


@njit(cache=True)
def chemofluidic_smc_area(x, v, a, pa, pb, p_reservoir, xd, vd, ad, jd, rig, gains,
                          specific_enthalpy_in=-1.0, specific_enthalpy_out=-1.0):
    """Signed geometric valve area [m^2] of the chemofluidic sliding-mode controller.

    Ch. IV eqs. (13)-(21) with the enthalpy flows of eq. (17) and the heat
    loss of eq. (44) (derivation and corrections of eq. 18 in the module
    docstring).  ``p_reservoir`` is the hot-gas reservoir (supply) pressure
    [Pa abs]; ``rig`` a :class:`~pipeline.physics.params.ChemofluidicRig`.
    ``specific_enthalpy_in`` / ``_out`` [J/kg] are phi of the charging and
    exhaust flows; a negative value (default) means eq. (20) from the rig's
    steam-table fields (as :func:`product_specific_enthalpy`; NaN, hence a NaN
    area, for a hand-built rig without them).
    """
    h = _rig_product_enthalpy(rig)
    h_in = specific_enthalpy_in if specific_enthalpy_in >= 0.0 else h
    h_out = specific_enthalpy_out if specific_enthalpy_out >= 0.0 else h
    p = _chemofluidic_params(rig, h_in, h_out)
    return _chemofluidic_smc_kernel(x, v, a, pa, pb, p_reservoir, xd, vd, ad, jd, p,
                                    gains.lambda_, gains.k, gains.phi)[0]


def _check_gains(gains: SlidingModeGains) -> None:
    if not (gains.lambda_ > 0.0 and gains.k >= 0.0 and gains.phi > 0.0):
        raise ParameterError(f"sliding-mode gains need lambda_ > 0, k >= 0, phi > 0: {gains}")


class PneumaticSlidingModeController:
    """Per-sample pneumatic SMC (Ch. III) with the rig packed once (cheap calls from Python).

    ``area(x, v, a, pa, pb, ps, xd, vd, ad, jd)`` returns the same value as
    :func:`pneumatic_smc_area`; ``last_surface`` and ``last_equivalent_area``
    keep s and A_eq of the last call.
    """

    def __init__(self, rig: PneumaticRig, gains: SlidingModeGains) -> None:
        _check_gains(gains)
        self.rig, self.gains = rig, gains
        self._p = tuple(float(q) for q in _pneumatic_params(rig))
        self.last_surface = 0.0
        self.last_equivalent_area = 0.0

    def area(self, x: float, v: float, a: float, pa: float, pb: float, ps: float,
             xd: float, vd: float, ad: float, jd: float) -> float:
        """Signed valve area [m^2]."""
        g = self.gains
        area, self.last_surface, self.last_equivalent_area = _pneumatic_smc_kernel(
            float(x), float(v), float(a), float(pa), float(pb), float(ps), float(xd), float(vd), float(ad),
            float(jd), self._p, g.lambda_, g.k, g.phi)
        return area

    __call__ = area


class ChemofluidicSlidingModeController:
    """Per-sample chemofluidic SMC (Ch. IV) with the rig packed once.

    The product enthalpy phi (eq. 20) defaults to
    :func:`product_specific_enthalpy` (CoolProp water properties) for both
    the charging and the exhaust flows, as the text does.
    """

    def __init__(self, rig: ChemofluidicRig, gains: SlidingModeGains, *,
                 specific_enthalpy_in: float | None = None, specific_enthalpy_out: float | None = None) -> None:
        _check_gains(gains)
        self.rig, self.gains = rig, gains
        h = product_specific_enthalpy(rig) if specific_enthalpy_in is None or specific_enthalpy_out is None else 0.0
        if not math.isfinite(h):
            raise ParameterError(f"product enthalpy of rig {rig.name!r} is not finite")
        self.specific_enthalpy_in = h if specific_enthalpy_in is None else float(specific_enthalpy_in)
        self.specific_enthalpy_out = h if specific_enthalpy_out is None else float(specific_enthalpy_out)
        self._p = tuple(float(q) for q in _chemofluidic_params(rig, self.specific_enthalpy_in,
                                                                 self.specific_enthalpy_out))
        self.last_surface = 0.0
        self.last_equivalent_area = 0.0

    def area(self, x: float, v: float, a: float, pa: float, pb: float, p_reservoir: float,
             xd: float, vd: float, ad: float, jd: float) -> float:
        """Signed valve area [m^2]."""
        g = self.gains
        area, self.last_surface, self.last_equivalent_area = _chemofluidic_smc_kernel(
            float(x), float(v), float(a), float(pa), float(pb), float(p_reservoir), float(xd), float(vd),
            float(ad), float(jd), self._p, g.lambda_, g.k, g.phi)
        return area

    __call__ = area


# ---------------------------------------------------------------- references
# njit functions on scalars or numpy arrays (each type compiles once).


@njit(cache=True)
def sine_reference(t, amplitude, frequency, offset):
    """x_d = offset + A sin(w t) and its derivatives (x_d, x_d', x_d'', x_d''') [m, m/s, m/s^2, m/s^3]."""
    w = 2.0 * math.pi * frequency
    sn = np.sin(w * t)
    cs = np.cos(w * t)
    return (offset + amplitude * sn, amplitude * w * cs, -amplitude * w * w * sn, -amplitude * w ** 3 * cs)


@njit(cache=True)
def _septic_smoothstep(u):
    """S(u) = 35u^4 - 84u^5 + 70u^6 - 20u^7 on [0, 1] and S', S'', S''' (in u).

    S(0) = 0, S(1) = 1, and the first three derivatives vanish at both ends,
    so evaluating at u clipped to [0, 1] is exact outside the transition too
    (the jerk of the reference is continuous and bounded).
    """
    u2 = u * u
    u3 = u2 * u
    s = u3 * u * (35.0 - 84.0 * u + 70.0 * u2 - 20.0 * u3)
    s1 = 140.0 * u3 * (1.0 - u) ** 3
    s2 = 420.0 * u2 * (1.0 - u) ** 2 * (1.0 - 2.0 * u)
    s3 = 840.0 * u * (1.0 - u) * (1.0 - 5.0 * u + 5.0 * u2)
    return s, s1, s2, s3


@njit(cache=True)
def square_reference(t, amplitude, frequency, offset, smoothing):
    """Square wave +/-A about ``offset`` with smooth edges, and its derivatives up to the jerk.

    The wave is +A for the first half period and -A for the second (like
    sign(sin w t)); each edge is replaced by a 7th-order smoothstep of
    duration ``smoothing`` [s] centred on the ideal edge, so x_d is C^3 with
    peak |x_d'| = 2A*2.1875/smoothing, |x_d''| = 2A*7.51/smoothing^2 and
    |x_d'''| = 2A*52.5/smoothing^3.  ``smoothing`` must lie in (0, half a
    period].
    """
    period = 1.0 / frequency
    if not (smoothing > 0.0 and smoothing <= 0.5 * period):
        raise ParameterError("square_reference: smoothing must be in (0, half a period]")
    phase = (t + 0.5 * smoothing) % period
    u1 = np.minimum(np.maximum(phase / smoothing, 0.0), 1.0)
    u2 = np.minimum(np.maximum((phase - 0.5 * period) / smoothing, 0.0), 1.0)
    a0, a1, a2, a3 = _septic_smoothstep(u1)
    b0, b1, b2, b3 = _septic_smoothstep(u2)
    h = 2.0 * amplitude
    return (offset - amplitude + h * (a0 - b0), h * (a1 - b1) / smoothing,
            h * (a2 - b2) / smoothing ** 2, h * (a3 - b3) / smoothing ** 3)


@njit(cache=True)
def sweep_reference(t, amplitude, f0, f1, duration, offset=0.0):
    """Linear chirp x_d = offset + A sin(theta), f from f0 to f1 over ``duration``; derivatives analytic.

    theta = 2 pi (f0 t + (f1 - f0) t^2 / (2 T)) for t <= T, continued at f1
    with continuous phase afterwards.  With w = theta', alpha = theta''::

        x_d' = A w cos, x_d'' = A(alpha cos - w^2 sin), x_d''' = -A(w^3 cos + 3 w alpha sin)
    """
    tc = np.minimum(t, duration)
    rate = (f1 - f0) / duration
    theta = 2.0 * math.pi * (f0 * tc + 0.5 * rate * tc * tc + f1 * (t - tc))
    w = 2.0 * math.pi * (f0 + rate * tc)
    alpha = 2.0 * math.pi * rate * (t < duration)
    sn = np.sin(theta)
    cs = np.cos(theta)
    return (offset + amplitude * sn, amplitude * w * cs, amplitude * (alpha * cs - w * w * sn),
            -amplitude * (w ** 3 * cs + 3.0 * w * alpha * sn))
