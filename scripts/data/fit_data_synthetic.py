"""Recipe: maximum-likelihood fit of the synthetic world's car class to the TNO cut-ins (three parameters).

The lateral speed is not in the TNO data (it comes from the literature), so the fit uses the (z, w, s) chain only,
with the truck class and its weight held fixed. Prints the fitted values that synthetic.py carries, rounded.
    python scripts/data/fit_data_synthetic.py [TABLE.csv]   (default: the shipped scenario_risk/data/bundled/tno_cutins.csv)
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy.optimize import minimize
from scipy.special import logsumexp

from scenario_risk.data.scenarios.cut_in.world import TRUCK, TRUCK_WEIGHT, Z_REF
from scenario_risk.data.two_piece import TwoPiece

DF = {"z": (3.0, math.inf), "w": (4.0, 8.0), "s": (5.0, math.inf)}


def chain_log_prob(theta: np.ndarray, z, w, s) -> np.ndarray:
    m_z, lzl, lzr, m_w, b_wz, lwl, lwr, m_s, b_sz, b_sw, lsl, lsr = theta
    e = np.exp
    return (
        TwoPiece(e(lzl), e(lzr), *DF["z"]).log_prob(z, m_z)
        + TwoPiece(e(lwl), e(lwr), *DF["w"]).log_prob(w, m_w + b_wz * (z - Z_REF))
        + TwoPiece(e(lsl), e(lsr), *DF["s"]).log_prob(s, m_s + b_sz * (z - Z_REF) + b_sw * w)
    )


def main(path: str) -> None:
    df = pd.read_csv(path)
    df = df[(df[["ego_speed", "cutin_speed", "distance"]] > 0).all(axis=1)]
    z = np.log(df.ego_speed.to_numpy())
    w = np.log(df.cutin_speed.to_numpy()) - z
    s = np.log(df.distance.to_numpy()) - z
    t = TRUCK
    truck = (
        t.z.log_prob(z, t.m_z)
        + t.w.log_prob(w, t.m_w + t.b_wz * (z - Z_REF))
        + t.s.log_prob(s, t.m_s + t.b_sz * (z - Z_REF) + t.b_sw * w)
    )

    def nll(theta):
        car = chain_log_prob(theta, z, w, s)
        return -logsumexp([math.log(1 - TRUCK_WEIGHT) + car, math.log(TRUCK_WEIGHT) + truck], axis=0).sum()

    x0 = np.array([3.3, math.log(0.14), math.log(0.1), 0.08, -0.4, math.log(0.1), math.log(0.08),
                   0.05, -0.3, 0.0, math.log(0.5), math.log(0.35)])  # fmt: skip
    res = minimize(nll, x0, method="Nelder-Mead", options={"maxiter": 20000, "maxfev": 20000, "xatol": 1e-5})
    names = ["m_z", "log s_zl", "log s_zr", "m_w", "b_wz", "log s_wl", "log s_wr", "m_s", "b_sz", "b_sw",
             "log s_sl", "log s_sr"]  # fmt: skip
    print(f"mean log-likelihood {-res.fun / len(z):.4f} (n = {len(z)}), converged {res.success}")
    for name, v in zip(names, res.x):
        print(f"  {name:10s} {v:8.4f}" + (f"   -> {math.exp(v):.4f}" if name.startswith("log") else ""))


if __name__ == "__main__":
    import argparse

    from scenario_risk.data.bundled_set import TNO_CSV

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("table", nargs="?", default=str(TNO_CSV), help="cut-in table (default: the shipped TNO cut-ins)")
    main(ap.parse_args().table)
