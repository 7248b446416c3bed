"""Plain-Python transcription of the `cut-in-jrc` scenario (envs/scenarios/cut_in_jrc/kernel.py's docstring, read as a
spec), written apart from `envs`: the tests' oracle. One run at a time, no compiled code; the drivers are
tests/r157_oracle.py's (with the cut-in rules).
"""

from __future__ import annotations

import math

from r157_oracle import DT, L, LANE, STEPS, W, overlap, seen

RAMP = 0.15  # lateral speed gained per step [m/s] (1.5 m/s^2 over 0.1 s)


def cut_in_ttc(dx, v_e, u_c, y_c, vy_now):
    """The cut-in's 2-D TTC [s] (scenario.md): lateral overlap, once reached, lasts."""
    if v_e == u_c:
        if abs(dx) >= L:
            return math.inf
        lon = (-math.inf, math.inf)
    else:
        a, b = (dx - L) / (v_e - u_c), (dx + L) / (v_e - u_c)
        lon = (min(a, b), max(a, b))
    if abs(y_c) - W < 0:
        lat_lo = -math.inf
    elif vy_now > 0:
        lat_lo = (abs(y_c) - W) / vy_now
    else:
        return math.inf
    start = max(0.0, lon[0], lat_lo)
    return start if start < lon[1] else math.inf


def cut_in_jrc(params, driver, early_termination=True, ramped=True):
    """One run: {"collision", "min_ttc", "impact_speed", "steps", "ramp"}. ramped=False: no ramp, the run starts at
    the nominal start with the full lateral speed, which is the plain cut-in of docs/scenario.md."""
    v0, u, vy_full, dist = (float(p) for p in params)
    ramp = 0
    while ramped and ramp * RAMP < vy_full:
        ramp += 1
    x_e, v_e, a_e = 0.0, v0, 0.0
    x_c = dist + L + (v0 - u) * ramp * DT
    y_c = LANE + sum(k * RAMP * DT for k in range(ramp))

    def vy(k, y):
        return 0.0 if y <= 0 else (min(k * RAMP, vy_full) if ramped else vy_full)

    min_ttc = cut_in_ttc(x_c - x_e, v_e, u, y_c, vy(0, y_c))
    for k in range(ramp + STEPS):
        acc = driver.decide(seen(x_e, v_e, a_e, x_c, y_c, u, vy(k, y_c), 0.0))
        v_new = max(v_e + acc * DT, 0.0)
        a_e, v_e, x_e = (v_new - v_e) / DT, v_new, x_e + v_new * DT
        x_c, y_c = x_c + u * DT, max(y_c - vy(k, y_c) * DT, 0.0)
        dx = x_c - x_e
        if overlap(dx, y_c):
            return {"collision": True, "min_ttc": 0.0, "impact_speed": v_e - u, "steps": k + 1, "ramp": ramp}
        min_ttc = min(min_ttc, cut_in_ttc(dx, v_e, u, y_c, vy(k + 1, y_c)))
        settled = (dx >= L and v_e <= u) or (dx <= -L and v_e >= u)
        if early_termination and settled:
            break
    return {"collision": False, "min_ttc": min_ttc, "impact_speed": 0.0, "steps": k + 1, "ramp": ramp}
