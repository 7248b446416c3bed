"""A plain-Python transcription of docs/scenario.md and docs/driver.md, written apart from `envs`: the tests' oracle.

Slow and simple on purpose: one scenario at a time, no compiled code, no shared helpers with the package.
"""

from __future__ import annotations

import math

DT, STEPS, L, W, LANE = 0.1, 350, 4.3, 1.9, 3.5
TAU, B_COMF, B_MAX, B_L, M_D, M_S, JERK, CAP = 0.75, 4.0, 6.0, 7.0, 2.0, 2.0, 12.65, 0.774 * 9.81


def ramp(d, safe, unsafe):
    if d > safe:
        return 0.0
    if d < unsafe:
        return 1.0
    return (d - safe) / (unsafe - safe)


def pfs(d, u_r, u_l):
    dp = d - M_D
    safe = u_r * TAU + u_r**2 / (2 * B_COMF) - u_l**2 / (2 * B_L) + M_S
    unsafe = u_r * TAU + u_r**2 / (2 * B_MAX) - u_l**2 / (2 * B_L)
    return ramp(dp, safe, unsafe)


def cfs(d, u_r, u_l, a_r):
    if u_r <= u_l:
        return 0.0
    a_f = max(a_r, -B_COMF)
    if u_r + TAU * a_f < u_l:
        return 1.0 if d < (u_r - u_l) ** 2 / abs(2 * a_r) else 0.0
    base = (u_r + a_f * TAU / 2 - u_l) * TAU
    safe = base + (u_r + a_f * TAU - u_l) ** 2 / (2 * B_COMF)
    unsafe = base + (u_r + a_f * TAU - u_l) ** 2 / (2 * B_MAX)
    return ramp(d, safe, unsafe)


def overlap(x_e, x_c, y_c):
    return abs(y_c) - W < 0 and abs(x_c - x_e) - L < 0


def ttc(x_e, v_e, x_c, y_c, u_c, vy):
    """2-D TTC: start of the intersection of the longitudinal and lateral open time sets with t >= 0."""
    dx, vr = x_c - x_e, v_e - u_c
    if vr == 0:
        lon = (-math.inf, math.inf) if abs(dx) < L else None
    else:
        a, b = (dx - L) / vr, (dx + L) / vr
        lon = (min(a, b), max(a, b))
    if lon is None:
        return math.inf
    if abs(y_c) < W:
        lat = -math.inf
    elif vy > 0:
        lat = (abs(y_c) - W) / vy
    else:
        return math.inf
    start = max(0.0, lon[0], lat)
    return start if start < lon[1] else math.inf


class OracleFSM:
    def __init__(self):
        self.r, self.dec = TAU, 0.0

    def speed(self, x_e, v_e, v_prev, x_c, y_c, u_c, vy, k):
        a_r = 0.0 if k == 0 else (v_e - v_prev) / DT
        d = abs(x_e - x_c) - L
        g = abs(y_c) - W
        relevant = not (x_e > x_c)
        if relevant and g > 0:
            if vy <= 0:
                relevant = False
            else:
                rhs = math.inf if v_e == u_c else (abs(x_e - x_c) + L) / (v_e - u_c)
                if g / vy > rhs + 0.1:
                    relevant = False
        if not relevant:
            return v_e
        p, c = pfs(d, v_e, u_c), cfs(d, v_e, u_c, a_r)
        if p + c <= 0:
            return v_e
        if self.r > 0:
            self.r -= DT
            return v_e
        target = B_COMF + c * (B_MAX - B_COMF) if c > 0 else p * B_COMF
        self.dec = min(self.dec + JERK * DT, CAP, target)
        return max(v_e - self.dec * DT, 0.0)


def simulate(params, speed_rule=None, steps=STEPS):
    """All `steps` steps (no early termination). speed_rule(state..., k) -> v[k+1]; default the FSM.

    Returns dict(collision, min_ttc, impact_speed, states) with states a list of (x_e, v_e, x_c, y_c).
    """
    v0, u_c, vy0, dist = (float(p) for p in params)
    rule = (speed_rule or OracleFSM()).speed
    x_e, v_e, v_prev, x_c, y_c = 0.0, v0, v0, dist + L, LANE
    states = [(x_e, v_e, x_c, y_c)]
    min_ttc = ttc(x_e, v_e, x_c, y_c, u_c, vy0 if y_c > 0 else 0.0)
    for k in range(steps):
        vy = vy0 if y_c > 0 else 0.0
        v_next = max(rule(x_e, v_e, v_prev, x_c, y_c, u_c, vy, k), 0.0)
        v_prev, v_e = v_e, v_next
        x_e += v_e * DT
        x_c += u_c * DT
        y_c = max(y_c - vy * DT, 0.0)
        states.append((x_e, v_e, x_c, y_c))
        if overlap(x_e, x_c, y_c):
            return {"collision": True, "min_ttc": 0.0, "impact_speed": v_e - u_c, "states": states}
        min_ttc = min(min_ttc, ttc(x_e, v_e, x_c, y_c, u_c, vy0 if y_c > 0 else 0.0))
    return {"collision": False, "min_ttc": min_ttc, "impact_speed": 0.0, "states": states}
