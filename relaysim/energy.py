"""The solar-powered relay's physics: propulsion power, flight limits, panel power and battery.

Plain equations over floats, compiled with :func:`relaysim.kernel` so the engine's flight step
(``relaysim.engine.kernels.fly``) and strategies use the same code; :class:`EnergyModel` is the
Python view of one scenario's airframe for strategies and planners. Every equation, number and
source is in docs/model.md ("Energy").

Propulsion (the fixed-wing model of Zeng & Zhang, IEEE TWC 2017, with its coefficients derived
for the airframe and the air density at altitude)::

    P_aero = a v^3 + b n^2 / v + m g v_z,   a = rho S CD0 / 2,   b = 2 W^2 / (pi e AR rho S)

with load factor ``n = 1 / cos(bank)`` and ``tan(bank) = omega v / g`` in a coordinated turn.
The motors draw ``P_aero / (eta_prop eta_motor eta_ctrl)`` when ``P_aero > 0`` (nothing when
gliding: no regeneration); avionics and payload draw their constant power on top.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from relaysim.atmosphere import density_kgm3
from relaysim.compiled import kernel
from relaysim.kinematics import STANDARD_GRAVITY_MPS2 as G0
from relaysim.layout import EnergyConst

#: Slots of a run's packed energy constants (see :func:`pack`): the members of
#: ``relaysim.layout.EnergyConst`` under their names here (``energy.KA`` is ``EnergyConst.KA``;
#: tests/test_layout.py checks that each alias is its member).
(
    MASS, WEIGHT, KA, KB, KSTALL, V_MAX, P_MOTOR_MAX, ETA, P_LOADS, E_MAX, ETA_C, ETA_D, TAPER,
    TAPER_K, K_PANEL, Z_MIN, Z_MAX, Z_FLOOR, S0, SIN_LAT, COS_LAT, LON, DT, LAT,
) = EnergyConst  # fmt: skip
N_CONSTANTS = len(EnergyConst)
#: Mean Earth radius (m): the relay's offset from the site in degrees of latitude and longitude.
EARTH_RADIUS_M = 6_371_000.0


@kernel
def drag_power(v: float, n: float, ka: float, kb: float, rho: float) -> float:
    """Power (W) to overcome drag at airspeed ``v`` and load factor ``n``: ``a v^3 + b n^2 / v``
    with ``a = ka rho`` and ``b = kb / rho``."""
    return ka * rho * v * v * v + kb * n * n / (rho * v)


@kernel
def stall_speed(kstall: float, rho: float) -> float:
    """Level-flight stall speed ``sqrt(2 W / (rho S CL_max))`` (``kstall = 2 W / (S CL_max)``)."""
    return math.sqrt(kstall / rho)


@kernel
def min_power_speed(ka: float, kb: float, kstall: float, rho: float) -> float:
    """The airspeed of least level-flight power, ``(b / 3a)^(1/4)``, or the stall speed when
    that is slower (high-aspect-ratio airframes reach their least power near CL_max)."""
    v = ((kb / rho) / (3.0 * ka * rho)) ** 0.25
    return max(v, stall_speed(kstall, rho))


@kernel
def panel_cosine(
    hx: float, hy: float, sin_bank: float, cos_bank: float, sin_pitch: float, cos_pitch: float,
    sun_e: float, sun_n: float, sun_u: float,
) -> float:  # fmt: skip
    """Cosine of the sun's incidence on a flat wing panel (east-north-up frame): the panel
    normal is the body's up axis, pitched by the flight-path angle about the right wing and
    banked about the flight direction (positive bank: right wing down)."""
    # Up after pitch: (-h sin(pitch), cos(pitch)); the right wing: (hy, -hx, 0).
    ux = -hx * sin_pitch * cos_bank + hy * sin_bank
    uy = -hy * sin_pitch * cos_bank - hx * sin_bank
    uz = cos_pitch * cos_bank
    return ux * sun_e + uy * sun_n + uz * sun_u


@kernel
def where(x_m: float, y_m: float, c: np.ndarray) -> tuple[float, float, float]:
    """(sin latitude, cos latitude, longitude in degrees) of a point ``x_m`` east and ``y_m``
    north of the site (``c`` the packed constants): the site's tangent plane, locally."""
    lat = c[LAT] + math.degrees(y_m / EARTH_RADIUS_M)
    lon = c[LON] + math.degrees(x_m / (EARTH_RADIUS_M * max(c[COS_LAT], 1e-9)))
    r = math.radians(lat)
    return math.sin(r), math.cos(r), lon


@kernel
def charge_acceptance(soc: float, taper_soc: float, taper_k: float) -> float:
    """Fraction of the offered charge power the battery takes: 1 up to ``taper_soc``, then
    ``exp(taper_k (soc - taper_soc))``, falling to the end fraction at full."""
    if soc <= taper_soc:
        return 1.0
    return math.exp(taper_k * (soc - taper_soc))


@kernel
def battery_step(
    e_j: float, e_max_j: float, p_net_w: float, dt_s: float, eta_c: float, eta_d: float,
    taper_soc: float, taper_k: float,
) -> tuple[float, float, float]:  # fmt: skip
    """One period of the battery with ``p_net_w`` = solar - loads on the bus. Returns (energy
    stored after the period, power curtailed (offered but not taken), power not served (loads
    the empty battery could not cover)), all clipped so the state of charge stays in [0, 1]."""
    if p_net_w >= 0.0:
        if e_j >= e_max_j:
            return e_max_j, p_net_w, 0.0  # full: the panels back off
        taken = p_net_w * charge_acceptance(e_j / e_max_j, taper_soc, taper_k)
        e_new = e_j + taken * eta_c * dt_s
        if e_new > e_max_j:
            taken = (e_max_j - e_j) / (eta_c * dt_s)
            e_new = e_max_j
        return e_new, p_net_w - taken, 0.0
    e_new = e_j + p_net_w / eta_d * dt_s
    if e_new < 0.0:
        unserved = -e_new * eta_d / dt_s
        return 0.0, 0.0, unserved
    return e_new, 0.0, 0.0


def pack(scenario, s0: float) -> np.ndarray:
    """The energy constants of a run (slots above) from its scenario (``energy`` not null) and
    ``s0``, the seconds since 1 January 00:00 UTC of its start year at t = 0."""
    en = scenario.energy
    a, b, p = en.airframe, en.battery, en.panel
    site = scenario.site
    c = np.zeros(N_CONSTANTS)
    weight = a.mass_kg * G0
    c[MASS], c[WEIGHT] = a.mass_kg, weight
    c[KA] = 0.5 * a.wing_area_m2 * a.cd0
    c[KB] = 2.0 * weight * weight / (math.pi * a.oswald_e * a.aspect_ratio * a.wing_area_m2)
    c[KSTALL] = 2.0 * weight / (a.wing_area_m2 * a.cl_max)
    c[V_MAX], c[P_MOTOR_MAX] = a.max_speed_mps, a.motor_max_w
    c[ETA] = a.efficiency
    c[P_LOADS] = a.avionics_w + a.payload_w
    c[E_MAX] = b.capacity_wh * 3600.0
    c[ETA_C], c[ETA_D] = b.charge_efficiency, b.discharge_efficiency
    c[TAPER] = b.taper_soc
    c[TAPER_K] = math.log(b.taper_end_fraction) / (1.0 - b.taper_soc)
    c[K_PANEL] = p.area_m2 * p.cell_efficiency * p.mppt_efficiency * p.camber_factor
    c[Z_MIN], c[Z_MAX], c[Z_FLOOR] = a.min_altitude_m, a.max_altitude_m, a.floor_m
    c[S0] = s0
    c[SIN_LAT] = math.sin(math.radians(site.latitude_deg))
    c[COS_LAT] = math.cos(math.radians(site.latitude_deg))
    c[LON] = site.longitude_deg
    c[LAT] = site.latitude_deg
    c[DT] = round(scenario.control_period_s * 1e6) / 1e6
    return c


@dataclass(frozen=True, slots=True)
class EnergyModel:
    """What a strategy may know about the relay's airframe, battery and panels (``ctx.energy``):
    the scenario's numbers, the packed constants the engine uses, and the model's equations."""

    constants: np.ndarray  # the packed constants (slots above); read-only by convention
    airframe: object  # relaysim.scenario.Airframe
    battery: object  # relaysim.scenario.Battery
    panel: object  # relaysim.scenario.Panel

    @property
    def capacity_wh(self) -> float:
        return float(self.constants[E_MAX] / 3600.0)

    def density(self, altitude_m: float) -> float:
        """Air density (kg/m^3) at an altitude (US Standard Atmosphere 1976)."""
        return float(density_kgm3(altitude_m))

    def stall_speed(self, altitude_m: float) -> float:
        return float(stall_speed(self.constants[KSTALL], self.density(altitude_m)))

    def min_power_speed(self, altitude_m: float) -> float:
        c = self.constants
        return float(min_power_speed(c[KA], c[KB], c[KSTALL], self.density(altitude_m)))

    def electrical_power(self, speed_mps: float, altitude_m: float, climb_mps: float = 0.0,
                         bank_deg: float = 0.0) -> float:  # fmt: skip
        """Electrical power (W) drawn flying at ``speed_mps`` and ``altitude_m``, climbing at
        ``climb_mps`` in a turn banked ``bank_deg``: motors, avionics and payload."""
        c = self.constants
        n = 1.0 / math.cos(math.radians(bank_deg))
        rho = self.density(altitude_m)
        shaft = max(0.0, drag_power(speed_mps, n, c[KA], c[KB], rho) + c[WEIGHT] * climb_mps)
        return float(shaft / c[ETA] + c[P_LOADS])
