"""The bundled default data set: 2916 draws of the synthetic world from a fixed seed, plus its metadata.

Files in scenario_risk/data/bundled/: `cutins.csv` (regenerate: `scenario-risk data synthetic --n 2916 --seed 2916
--out cutins.csv`), `cutins.json` (entropy and true FSM collision probability; recompute: `scenario-risk data
true-risk`), and a copy of the 297 real TNO cut-ins (`tno_cutins.csv`, MIT licence in `tno_cutins.LICENSE`).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import pandas as pd

from envs.params import PARAM_NAMES, PARAM_UNITS
from scenario_risk.data.loading import load
from scenario_risk.data.synthetic import SyntheticWorld
from scenario_risk.data.true_risk import WorldRisk

BUNDLED_DIR = Path(__file__).with_name("bundled")
BUNDLED_CSV = BUNDLED_DIR / "cutins.csv"
BUNDLED_META = BUNDLED_DIR / "cutins.json"
TNO_CSV = BUNDLED_DIR / "tno_cutins.csv"

BUNDLED_N = 2916
"""As many cut-ins as the study took from highD."""
BUNDLED_SEED = 2916


def bundled() -> pd.DataFrame:
    """The bundled default data set: 2916 synthetic cut-ins (n, 4 columns PARAM_NAMES), validated."""
    return load(BUNDLED_CSV)


def tno() -> pd.DataFrame:
    """The 297 real TNO cut-ins (E. de Gelder, MIT licence): ego_speed, cutin_speed, distance; as recorded.

    One row has cutin_speed -0.38 m/s (a stopped car, measurement noise): kept, since this table serves
    density estimation only (no lateral speed, so it cannot be simulated).
    """
    return load(TNO_CSV, valid_set=False)


def synthetic_table(n: int, seed: int, world: SyntheticWorld | None = None) -> pd.DataFrame:
    """n draws of the synthetic world from `seed` as a parameter table (columns PARAM_NAMES, SI units)."""
    world = SyntheticWorld() if world is None else world
    return pd.DataFrame(world.sample(n, seed), columns=list(PARAM_NAMES))


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def metadata(risk: WorldRisk, seed: int, command: str, csv: Path = BUNDLED_CSV) -> dict:
    """The metadata JSON object of the bundled set: data file, model, entropy and true collision probability."""
    return {
        "data": {
            "file": csv.name,
            "sha256": sha256(csv),
            "rows": BUNDLED_N,
            "seed": BUNDLED_SEED,
            "columns": {p: PARAM_UNITS[p] for p in PARAM_NAMES},
            "regenerate": f"scenario-risk data synthetic --n {BUNDLED_N} --seed {BUNDLED_SEED} --out {csv.name}",
        },
        "model": "scenario_risk.data.SyntheticWorld() (scenario_risk/data/synthetic.py): cars + trucks, chains of "
        "two-piece Student-t laws on log ego speed, log speed ratio, log lateral speed, log time headway",
        "entropy": {
            "value": risk.entropy,
            "std_error": risk.entropy_std_error,
            "unit": "nats",
            "method": f"Monte Carlo -mean(log p(X)) over the same {risk.n_runs} exact draws",
        },
        "true_risk": {
            "probability": risk.probability,
            "std_error": risk.std_error,
            "relative_std_error": risk.relative_std_error,
            "ci95": list(risk.ci),
            "collisions": risk.collisions,
            "n_runs": risk.n_runs,
            "seed": seed,
            "seconds": round(risk.seconds, 1),
            "method": "crude Monte Carlo: exact draws of SyntheticWorld().sample, simulated with "
            "envs.rollout(X, controller='fsm'); std_error = sqrt(p (1 - p) / n)",
            "command": command,
        },
    }
