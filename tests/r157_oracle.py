"""Plain-Python transcription of the lead-braking and cut-out scenarios and the four drivers (README, "The R157
scenarios and drivers"; docs/r157.md), written apart from `envs`: the tests' oracle. One run at a time, no
compiled code, no helpers shared with the package.
"""

from __future__ import annotations

import math

DT, STEPS, L, W, LANE, WANDER = 0.1, 350, 4.3, 1.9, 3.5, 0.375
JERK, CAP = 12.65, 0.774 * 9.81


def interval(d, v, half):
    if v == 0:
        return (-math.inf, math.inf) if abs(d) < half else None
    a, b = (-half - d) / v, (half - d) / v
    return min(a, b), max(a, b)


def ttc(dx, dy, vx, vy):
    ix, iy = interval(dx, vx, L), interval(dy, vy, W)
    if ix is None or iy is None:
        return math.inf
    lo, hi = max(0.0, ix[0], iy[0]), min(ix[1], iy[1])
    return lo if lo < hi else math.inf


def overlap(dx, dy):
    return abs(dy) - W < 0 and abs(dx) - L < 0


class Driver:
    """decide(obs) -> acceleration; obs = dict of the perceived vehicle (None: nothing perceived)."""

    def __init__(self, name, cut_in=False):
        self.name, self.cut_in = name, cut_in
        self.r = {"fsm": 0.75, "rss": 0.75, "cc_human": 0.75, "reg157": 0.35}[name]
        self.dec, self.follow_margin = 0.0, None

    def unsafe(self, o):
        if o is None:
            return False
        gap, lat, rel, v, u, vy, a, ua = (o[k] for k in ("gap", "lat", "rel", "v", "u", "vy", "a", "ua"))
        if self.name == "fsm":
            import spec_oracle as so

            if rel < 0:
                return False
            if lat > 0:
                if vy <= 0:
                    return False
                passing = math.inf if v == u else (abs(rel) + L) / (v - u)
                if lat / vy > passing + 0.1:
                    return False
            self.p, self.c = so.pfs(gap, v, u), so.cfs(gap, v, u, a)
            return self.p + self.c > 0
        if self.name == "rss":
            if rel < 0:
                return False
            d_lon = v * 0.75 + 3 * 0.75**2 / 2 + (v + 0.75 * 3) ** 2 / 12 - u**2 / 12
            d_lat = 0.3 + abs((2 * abs(vy) + 0.75) * 0.75 / 2) + (abs(vy) + 0.75) ** 2 / 2
            return gap < d_lon and lat < d_lat
        if not self.cut_in:  # CC and Reg157 outside the cut-in: the event is perceived
            return ua < 0 or v > u
        ttc_lane = math.inf if v == u else abs(gap / (v - u))
        if self.name == "cc_human":
            return rel >= 0 and lat <= 0 and ttc_lane <= 2.0
        return rel >= 0 and lat <= 0.5 and ttc_lane <= (v - u) / 12 + 0.35 + 0.1

    def decide(self, o):
        if self.name == "cc_human" and self.cut_in and o is not None:
            if self.follow_margin is None and o["rel"] >= 0 and o["lat"] <= 0:
                t = math.inf if o["v"] == o["u"] else abs(o["gap"] / (o["v"] - o["u"]))
                if t > 2.0:
                    self.follow_margin = 0.25 * o["gap"]
            if self.follow_margin is not None:
                closing = o["v"] - o["u"]
                if o["rel"] > 0 and closing > 0 and o["gap"] > self.follow_margin:
                    return -closing**2 / (2 * (o["gap"] - self.follow_margin))
                return 0.0
        if not self.unsafe(o):
            return 0.0
        if self.r > 0:
            self.r -= DT
            if self.name == "cc_human":  # foot off the accelerator; the braking builds up from there
                self.dec = 0.4
                return -0.4
            return 0.0
        if self.name == "fsm":
            target = 4 + self.c * 2 if self.c > 0 else self.p * 4
            self.dec = min(self.dec + JERK * DT, CAP, target)
        elif self.name == "reg157":
            self.dec = 6.0
        else:
            self.dec = min(self.dec + JERK * DT, CAP)
        return -self.dec


def seen(x_e, v_e, a_e, x_o, y_o, u, vy, ua):
    return {"gap": abs(x_o - x_e) - L, "lat": abs(y_o) - W, "rel": x_o - x_e, "v": v_e, "u": u, "vy": vy,
            "a": a_e, "ua": ua}


def lead_braking(params, driver):
    v0, gap, d, drop = params
    x_e, v_e, a_e, x_l, v_l, target = 0.0, v0, 0.0, gap + L, v0, max(v0 - drop, 0.0)
    min_ttc = ttc(x_l - x_e, 0, v_l - v_e, 0)
    for _ in range(STEPS):
        acc = driver.decide(seen(x_e, v_e, a_e, x_l, 0.0, v_l, 0.0, -d if v_l > target else 0.0))
        v_new = max(v_e + acc * DT, 0.0)
        a_e, v_e, x_e = (v_new - v_e) / DT, v_new, x_e + v_new * DT
        if v_l > target:
            v_l = max(v_l - d * DT, target)
        x_l += v_l * DT
        if overlap(x_l - x_e, 0):
            return {"collision": True, "min_ttc": 0.0, "impact_speed": v_e - v_l}
        min_ttc = min(min_ttc, ttc(x_l - x_e, 0, v_l - v_e, 0))
    return {"collision": False, "min_ttc": min_ttc, "impact_speed": 0.0}


def cut_out(params, driver):
    v0, gap, vy, dist = params
    x_e, v_e, a_e = 0.0, v0, 0.0
    x_c, y_c, v_c, stopped = gap + L, 0.0, v0, False
    x_s = x_c + dist + L

    def lat_now():
        return 0.0 if stopped or y_c >= LANE else vy

    def ttc_now():
        return min(ttc(x_c - x_e, y_c, v_c - v_e, lat_now()), ttc(x_s - x_e, 0, -v_e, 0))

    min_ttc = ttc_now()
    for _ in range(STEPS):
        if stopped:
            o = seen(x_e, v_e, a_e, x_c, y_c, 0.0, 0.0, 0.0)
        elif y_c > WANDER:
            o = seen(x_e, v_e, a_e, x_s, 0.0, 0.0, 0.0, 0.0)
        else:
            o = None
        acc = driver.decide(o)
        v_new = max(v_e + acc * DT, 0.0)
        a_e, v_e, x_e = (v_new - v_e) / DT, v_new, x_e + v_new * DT
        if not stopped:
            x_c += v_c * DT
            y_c = min(y_c + lat_now() * DT, LANE)
            if overlap(x_s - x_c, y_c):
                stopped, v_c = True, 0.0
        hit_lead, hit_obstacle = overlap(x_c - x_e, y_c), overlap(x_s - x_e, 0)
        if hit_lead or hit_obstacle:
            return {"collision": True, "min_ttc": 0.0, "impact_speed": v_e - v_c if hit_lead else v_e}
        min_ttc = min(min_ttc, ttc_now())
    return {"collision": False, "min_ttc": min_ttc, "impact_speed": 0.0}
