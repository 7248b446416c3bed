"""Events of highD or exiD recordings as one parameter table: the reader (levelx) feeds a scenario's rule.

    from scenario_risk.data.extraction import extract, extract_highd
    table = extract("highD/data", dataset="highd", scenario="cut-in")     # or "lead-braking", "cut-out"
    table = extract("exiD/data", dataset="exid")                           # the entries' and exits' cut-ins
    table = extract("highD/data", scenario="lead-braking-k8")    # lead braking with 8 profile coefficients

Each rule is one module with `NEEDS` (the optional Tracks fields it reads) and a function Tracks -> table:
scenarios.cut_in.rule, scenarios.lead_braking.rule, scenarios.cut_out.rule (docs/data.md states them); lead-braking-k4, -k8, -k16 are the
lead-braking rule with K coefficients fitted to each event's braking profile (profile_fit).
"""

from __future__ import annotations

import os

import numpy as np
import pandas as pd

from envs.scenarios import DEFAULT_SCENARIO, Scenario
from scenario_risk.data.levelx import DATASETS, FORMATS, read_tracks, recording_ids
from scenario_risk.data.spec import SCENARIO_DATA, Rule, ScenarioData, scenario_data
from scenario_risk.data.tracks import Tracks
from scenario_risk.errors import InputError

__all__ = ["RULES", "Rule", "check_dataset", "check_scenario", "extract", "extract_events", "extract_highd"]

RULES: dict[str, Rule] = {name: d.rule for name, d in SCENARIO_DATA.items() if d.rule is not None}
"""The scenarios with an extraction rule, by name (each rule is its ScenarioData's, scenario_risk/data/spec.py)."""
INT_COLUMNS = ("recording_id", "vehicle_id", "ego_id", "revealed_id", "frame", "frame_t3", "frame_t5", "frame_end",
               "driving_direction", "profile_resolved")  # fmt: skip


def check_scenario(scenario: str | Scenario | ScenarioData) -> ScenarioData:
    """The data side of `scenario` (a name or its spec), or ValueError unless it has an extraction rule."""
    data = scenario_data(scenario)  # an unknown name: the registry's message, naming the known ones
    if data.rule is None:
        raise InputError(f"no extraction rule for the {data.name} scenario (rules: {', '.join(RULES)})")
    return data


def check_dataset(dataset: str) -> None:
    """ValueError unless `dataset` is one the reader knows."""
    if dataset not in DATASETS:
        raise InputError(f"unknown data set {dataset!r}: use one of {', '.join(DATASETS)}")


def check_max_revealed_speed(scenario: str | Scenario | ScenarioData, max_revealed_speed: float | None) -> None:
    """ValueError unless max_revealed_speed is None or a finite number >= 0 given with a rule that takes it (the
    cut-out's)."""
    if max_revealed_speed is None:
        return
    data = scenario_data(scenario)
    if data.rule is None or "max_revealed_speed" not in data.rule.options:
        takers = [n for n, r in RULES.items() if "max_revealed_speed" in r.options]
        raise InputError(f"max_revealed_speed applies to the {' and '.join(takers)} only, not to the {data.name}")
    if not (isinstance(max_revealed_speed, (int, float)) and np.isfinite(max_revealed_speed)
            and max_revealed_speed >= 0):  # fmt: skip
        raise InputError(f"max_revealed_speed must be a finite number >= 0 [m/s], got {max_revealed_speed!r}")


def extract_events(tracks: Tracks, scenario: str | Scenario | ScenarioData = DEFAULT_SCENARIO,
                   max_revealed_speed: float | None = None) -> pd.DataFrame:  # fmt: skip
    """The events of one recording's tracks by the scenario's rule: its param_names, then provenance columns."""
    data = check_scenario(scenario)
    check_max_revealed_speed(data, max_revealed_speed)
    given = {"max_revealed_speed": max_revealed_speed}
    return data.rule.extract(tracks, **{k: given[k] for k in data.rule.options})


def extract(folder: str | os.PathLike, dataset: str = "highd", scenario: str | Scenario | ScenarioData = DEFAULT_SCENARIO,
            max_revealed_speed: float | None = None, progress: bool = False) -> pd.DataFrame:  # fmt: skip
    """Events of every recording in a highD or exiD data folder, as one parameter table: the scenario's
    param_names (envs.scenarios.get_scenario(scenario).param_names, SI units), then ids, frames and other
    provenance.

    dataset: "highd" or "exid" (the folder holds XX_recordingMeta.csv, XX_tracksMeta.csv, XX_tracks.csv, or has
    a data/ subfolder that does). scenario: "cut-in" (the default), "lead-braking", "lead-braking-k4", "-k8",
    "-k16" (the same events, with the braking profile's coefficients) or "cut-out".
    max_revealed_speed [m/s]: cut-out only; keep the cut-outs whose revealed vehicle is at most this fast.
    progress: a bar over the recordings on stderr, shown only when stderr is a terminal (tqdm's disable=None).
    Unknown data set or scenario, or an option that does not fit it: ValueError (InputError) before any file is
    read. Every recording is read and checked before the table is returned.
    """
    from tqdm.auto import tqdm

    check_dataset(dataset)
    data = check_scenario(scenario)
    check_max_revealed_speed(data, max_revealed_speed)
    ids = recording_ids(folder, dataset)
    bar = tqdm(ids, desc=f"{FORMATS[dataset].name} recordings", unit="recording", leave=False,
               disable=None if progress else True)  # fmt: skip
    needs = data.rule.needs
    tables = [extract_events(read_tracks(folder, r, dataset, needs), data, max_revealed_speed) for r in bar]
    out = pd.concat(tables, ignore_index=True)
    return out.astype({c: np.int64 for c in INT_COLUMNS if c in out.columns})


def extract_highd(folder: str | os.PathLike, progress: bool = False, scenario: str = DEFAULT_SCENARIO,
                  max_revealed_speed: float | None = None) -> pd.DataFrame:  # fmt: skip
    """extract(folder, dataset="highd", ...): the events of a highD data folder (the earlier name, kept)."""
    return extract(folder, "highd", scenario, max_revealed_speed, progress)
