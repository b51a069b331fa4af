"""Relay fixed-wing kinematics: constant cruise speed and a turn-rate limit.

Each control period the relay turns its heading towards the desired direction ``f_cal,k`` by at
most ``max_turn_rate * Tc`` (at once when there is no limit, the paper's idealisation) and then
advances ``speed * Tc`` along the new heading. The default limit is the coordinated-turn rate at
a 5 degree bank, ``omega = g * tan(bank) / v`` (about 1.96 deg/s at 25 m/s).
"""

from __future__ import annotations

import math

from relaysim.compiled import kernel

STANDARD_GRAVITY_MPS2 = 9.80665


def turn_rate_from_bank(bank_angle_deg: float, speed_mps: float) -> float:
    """Coordinated-turn rate in rad/s at a bank angle and true airspeed."""
    return STANDARD_GRAVITY_MPS2 * math.tan(math.radians(bank_angle_deg)) / speed_mps


@kernel
def steer(hx: float, hy: float, dx: float, dy: float, max_turn_rad: float) -> tuple[float, float]:
    """New unit heading after turning from ``(hx, hy)`` towards ``(dx, dy)`` by at most
    ``max_turn_rad`` (``inf`` for no limit). ``(dx, dy)`` must be finite and non-zero."""
    nx, ny, _ = turn(hx, hy, dx, dy, max_turn_rad)
    return nx, ny


@kernel
def turn(hx: float, hy: float, dx: float, dy: float, max_turn_rad: float) -> tuple[float, float, float]:
    """:func:`steer`, and the signed angle turned (radians, positive counter-clockwise)."""
    norm = math.sqrt(dx * dx + dy * dy)
    if not (1e-150 < norm < 1e150):
        # NOTE: squaring overflows (1e308) or underflows (5e-324) here: scale first. Only on
        # this rare path, so ordinary headings keep their exact arithmetic.
        m = max(abs(dx), abs(dy))
        dx, dy = dx / m, dy / m
        norm = math.sqrt(dx * dx + dy * dy)
    ux, uy = dx / norm, dy / norm
    delta = math.atan2(hx * uy - hy * ux, hx * ux + hy * uy)
    if abs(delta) <= max_turn_rad:
        return ux, uy, delta
    angle = max_turn_rad if delta > 0.0 else -max_turn_rad
    c, s = math.cos(angle), math.sin(angle)
    nx, ny = hx * c - hy * s, hx * s + hy * c
    n = math.sqrt(nx * nx + ny * ny)
    return nx / n, ny / n, angle


@kernel
def air_heading(dx: float, dy: float, we: float, wn: float, v: float) -> tuple[float, float, bool]:
    """The wind triangle: the air velocity ``(ax, ay)`` (magnitude ``v``, the airspeed) whose ground
    velocity ``(ax + we, ay + wn)`` points along ``(dx, dy)``, and ``ok``.

    With ``u`` the unit vector of ``(dx, dy)`` and ``p = w - (w.u) u`` the crosswind, the relay
    cancels the crosswind and flies the rest of its airspeed along ``u``: ``a = sqrt(v^2 - |p|^2)``,
    air velocity ``a u - p``, ground velocity ``(a + w.u) u`` (ground speed ``a + w.u``).
    ``ok`` is False when the track cannot be flown: the crosswind is at least the airspeed
    (``|p| >= v``; then it heads straight into the crosswind, ``-v p / |p|``), or a headwind
    leaves no forward ground speed (``a + w.u <= 0``; the heading is still ``a u - p``).
    ``(dx, dy)`` must be finite and non-zero (as for :func:`steer`); ``v > 0``.

    Computed on ``d = (dx, dy)`` itself, not on ``u``: ``p = w - (w.d / |d|^2) d`` and
    ``a u = sqrt((v^2 - |p|^2) / |d|^2) d``, one square root where normalising first takes two
    (every decision in wind)."""
    n2 = dx * dx + dy * dy
    if not (1e-300 < n2 < 1e300):
        # NOTE: squaring overflows or underflows here: scale first (only on this rare path).
        m = max(abs(dx), abs(dy))
        dx, dy = dx / m, dy / m
        n2 = dx * dx + dy * dy
    wd = we * dx + wn * dy
    k = wd / n2
    px, py = we - k * dx, wn - k * dy
    cross2 = px * px + py * py
    if cross2 >= v * v:
        c = math.sqrt(cross2)
        return -v * px / c, -v * py / c, False
    s = math.sqrt((v * v - cross2) / n2)
    return s * dx - px, s * dy - py, s * n2 + wd > 0.0
