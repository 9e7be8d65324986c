"""The ROS 2 check of a sweep (``--verify N``): N random ok points again through the node
graph in lockstep, every ground-truth array of its bag compared with a numeric run of the
same config (the expectation, and what we see, is a difference of exactly 0)."""
from __future__ import annotations

import json
import math
import os
import random
import sys
import time
from typing import TYPE_CHECKING, Any, TextIO

from maglev_bringup.graph_config import RunConfig
from maglev_sim import topics

if TYPE_CHECKING:
    from .execution import SweepOutcome

STATE_FIELDS = ("guideway_displacement", "guideway_velocity", "primary_displacement", "primary_velocity",
                "secondary_displacement", "secondary_velocity", "primary_force_command", "primary_force",
                "secondary_force_command", "secondary_force")


def verify_points(outcome: SweepOutcome, n: int, seed: int = 0, single_process: bool = False,
                  domain_base: int | None = None, stream: TextIO | None = None, tolerance: float = 1e-12
                  ) -> dict[str, Any]:
    """Re-run ``n`` random ok points through the ROS 2 graph in lockstep (run_graph) and
    compare every array of the per-step state topic (``topics.STATE``; and the flexible
    guideway's beam and midspan deflections) with a numeric run of the same config. Writes
    OUT/verify.json.

    Passes when the largest |difference| is at most ``tolerance`` times the field's largest
    |value| (the expectation is 0: the graph carries float64 exactly).
    """
    stream = stream or sys.stderr
    ok = [p for p in outcome.points if p.config is not None and outcome.records.get(p.key, {}).get("status") == "ok"]
    uniq = list({p.key: p for p in ok}.values())
    chosen = sorted(random.Random(seed).sample(uniq, min(n, len(uniq))), key=lambda p: p.index)
    first = 150 + os.getpid() % 40        # default: 150..230, clear of the tests' 20..119
    entries = []
    for i, p in enumerate(chosen):
        domain = domain_base + i if domain_base is not None else 150 + (first - 150 + i) % 81   # one per graph
        e: dict[str, Any] = {"point": p.index, "key": p.key, "values": p.values, "domain_id": domain}
        print(f"[sweep] verify {i + 1}/{len(chosen)}: point {p.index} ({p.values}) through the graph "
              f"(ROS_DOMAIN_ID {domain})", file=stream, flush=True)
        try:
            _verify_point(outcome, p, e, single_process, tolerance)
        except Exception as err:  # noqa: BLE001 - reported in the summary
            e["error"] = f"{type(err).__name__}: {err}"[:2000]
            e["passed"] = False
            e["max_abs_difference"] = math.nan
        entries.append(e)
    result = {"points": entries, "seed": seed, "single_process": single_process, "tolerance_rel": tolerance,
              "max_abs_difference": max((e["max_abs_difference"] for e in entries), default=0.0),
              "passed": all(e["passed"] for e in entries)}
    (outcome.out / "verify.json").write_text(json.dumps(result, indent=1, default=str), encoding="utf-8")
    outcome.verify = result
    return result


def _verify_point(outcome: SweepOutcome, p, e: dict[str, Any], single_process: bool, tolerance: float) -> None:
    """One point through the graph (OUT/verify/<key>/, ROS_DOMAIN_ID ``e['domain_id']``) and
    numerically: its numbers into its entry ``e`` (what was measured stays when a step raises)."""
    import shutil

    from maglev_analysis import read_bag
    from maglev_bringup.graph_runner import run_graph
    from maglev_numeric.simulate import simulate

    cfg = RunConfig.from_mapping(p.config).replace(mode="lockstep", record=True)
    run_dir = outcome.out / "verify" / p.key
    shutil.rmtree(run_dir, ignore_errors=True)
    t0 = time.monotonic()
    graph = run_graph(cfg, run_dir, single_process=single_process, domain_id=e["domain_id"], quiet=True)
    e["graph_wall_time_s"] = time.monotonic() - t0
    numeric = simulate(cfg)
    bag = read_bag(graph.bag_path)
    state = bag.topic(topics.STATE)
    e["steps"] = len(state)
    diffs, worst_rel = _differences(cfg, bag, state, numeric)
    e["differences"] = diffs
    e["max_abs_difference"] = max(diffs.values())
    e["worst_field"] = max(diffs, key=diffs.get)
    e["max_rel_difference"] = worst_rel
    e["passed"] = worst_rel <= tolerance


def _differences(cfg: RunConfig, bag, state, numeric) -> tuple[dict[str, float], float]:
    """({field: max |graph - numeric|}, the largest of them relative to its field's largest |value|)."""
    import numpy as np

    if len(state) != len(numeric.state["step"]) or not np.array_equal(state["step"], numeric.state["step"]):
        raise RuntimeError(f"the graph recorded {len(state)} states, the numeric path "
                           f"{len(numeric.state['step'])}")
    pairs = [(f, state[f], numeric.state[f]) for f in STATE_FIELDS]
    if cfg.guideway != "rigid":
        pairs.append(("beam_deflection", state["beam_deflection"], numeric.state["beam_deflection"]))
        gw = bag.topic(topics.GUIDEWAY)
        if gw is not None and len(gw) == len(state):
            pairs.append(("midspan_deflection_all", gw["midspan_deflection"],
                          numeric.state["midspan_deflection_all"]))
    diffs: dict[str, float] = {}
    worst_rel = 0.0
    for name, a, b in pairs:
        a = np.asarray(a, dtype=float).reshape(len(a), -1)
        b = np.asarray(b, dtype=float).reshape(len(b), -1)
        d = float(np.max(np.abs(a - b))) if a.size else 0.0
        diffs[name] = d
        scale = float(np.max(np.abs(b))) if b.size else 0.0
        worst_rel = max(worst_rel, d / scale if scale > 0 else d)
    return diffs, worst_rel
