"""``vehicle: section25`` (Section 2.5's 2-DOF of Figs. 3-5, built from the beam) and
``vehicle_parameters`` overrides that say how they are read (``values_per``).

The seven ratios are recomputed here from what the run resolves (params.yaml's plant
``vehicle`` and ``guideway`` sections, the values the plant is built with), with the
formulas written out here: omega_1 = (pi/L)^2 sqrt(EI/m), omega = sqrt(k/m_i),
zeta = c / (2 sqrt(k m_i)). The preset follows the run's beam (a 30 m span with another EI
gives other masses and springs but the same ratios) and records every value it resolved
(summary.json ``physics``, run_config ``resolved``: no None).
"""
from __future__ import annotations

import json
import math
import re

import pytest

from maglev_bringup.graph_config import NODE_NAMES, RunConfig, node_parameters, run_config_document
from maglev_sim.parameters import ParameterError

RATIOS = {"mass": 0.5, "mp_ms": 0.1, "w1_wp": 0.3, "ws_wp": 0.25, "zeta_n": 0.02, "zeta_p": 0.10, "zeta_s": 0.25}


def _plant(cfg: RunConfig) -> dict:
    return node_parameters(cfg, expect_recorder=False)[NODE_NAMES["plant"]]["ros__parameters"]


def _ratios(vehicle: dict, beam: dict) -> dict[str, float]:
    mp, ms = vehicle["primary_mass"], vehicle["secondary_mass"]
    kp, ks = vehicle["primary_stiffness"], vehicle["secondary_stiffness"]
    w1 = (math.pi / beam["span_length"]) ** 2 * math.sqrt(beam["bending_stiffness"] / beam["mass_per_length"])
    wp, ws = math.sqrt(kp / mp), math.sqrt(ks / ms)
    return {"mass": (mp + ms) / (beam["mass_per_length"] * beam["span_length"]), "mp_ms": mp / ms,
            "w1_wp": w1 / wp, "ws_wp": ws / wp, "zeta_n": beam["modal_damping"],
            "zeta_p": vehicle["primary_damping"] / (2.0 * math.sqrt(kp * mp)),
            "zeta_s": vehicle["secondary_damping"] / (2.0 * math.sqrt(ks * ms))}


@pytest.mark.parametrize("beam", [{}, {"span_length": 30.0, "bending_stiffness": 1.2e10, "mass_per_length": 2500.0}])
def test_section25_reproduces_the_seven_ratios_on_the_runs_beam(beam: dict) -> None:
    cfg = RunConfig(vehicle="section25", design="tr06_passive", scenario="crossing", guideway="single_span",
                    spans=2, speed=60.0, **beam)
    plant = _plant(cfg)
    got = _ratios(plant["vehicle"], plant["guideway"])
    for name, want in RATIOS.items():
        assert got[name] == pytest.approx(want, rel=1e-12, abs=0), name
    if beam:   # built from this beam, not Table 1's
        assert plant["guideway"]["span_length"] == 30.0
        assert plant["vehicle"]["primary_mass"] + plant["vehicle"]["secondary_mass"] == pytest.approx(
            0.5 * 2500.0 * 30.0, rel=1e-12)


def test_section25_on_a_rigid_guideway_is_that_vehicle() -> None:
    """Rigid: the same 2-DOF (Table 1's beam defines it), the closed loop of the passive design."""
    rigid, flexible = _plant(RunConfig(vehicle="section25", design="tr06_passive")), _plant(
        RunConfig(vehicle="section25", design="tr06_passive", scenario="crossing", guideway="single_span"))
    assert rigid["vehicle"] == flexible["vehicle"]
    assert rigid["vehicle"]["primary_mass"] + rigid["vehicle"]["secondary_mass"] == pytest.approx(
        0.5 * 1820.0 * 25.0, rel=1e-12)


def test_section25_modal_damping_given_wins() -> None:
    plant = _plant(RunConfig(vehicle="section25", design="tr06_passive", scenario="crossing",
                             guideway="single_span", modal_damping=0.05))
    assert plant["guideway"]["modal_damping"] == 0.05


def test_the_record_holds_every_resolved_value() -> None:
    cfg = RunConfig(vehicle="section25", design="tr06_passive", scenario="crossing", guideway="single_span")
    assert cfg.modal_damping is None and cfg.beam_modes is None    # as given
    resolved = run_config_document(cfg)["resolved"]
    assert resolved["beam"]["modal_damping"] == 0.02 and resolved["beam"]["n_modes"] == 5
    assert resolved["built_from_beam"]["mass_ratio"] == 0.5
    assert resolved["values_per"] == "car"

    def no_none(x, where=""):
        if isinstance(x, dict):
            for k, v in x.items():
                no_none(v, f"{where}.{k}")
        elif isinstance(x, list):
            for i, v in enumerate(x):
                no_none(v, f"{where}[{i}]")
        else:
            assert x is not None, where
    no_none(resolved)
    text = _plant(cfg)["run_config"]
    assert json.loads(text)["resolved"] == json.loads(json.dumps(resolved))


def test_summary_json_records_the_physics(tmp_path) -> None:
    from maglev_numeric.simulate import simulate_run

    cfg = RunConfig(vehicle="section25", design="tr06_passive", duration=0.02, record=False)
    simulate_run(cfg, tmp_path / "run")
    physics = json.loads((tmp_path / "run" / "summary.json").read_text())["physics"]
    plant = _plant(cfg)
    assert physics["vehicle_per_magnet"] == plant["vehicle"]
    assert physics["beam"]["modal_damping"] == 0.02 and physics["vehicle_set"] == "section25"


# ------------------------------------------------------------------ values_per of an override
def test_override_read_as_car_totals_or_per_magnet() -> None:
    """table1 (per magnet of an N = 8 car): at N = 4, car totals are shared over 4 magnets,
    per-magnet values are used as given; m_s stays per car either way."""
    base = dict(vehicle="table1", magnets_per_car=4, design="tr06_passive")
    car = _plant(RunConfig(**base, vehicle_parameters={"values_per": "car", "primary_mass": 8000.0,
                                                       "secondary_stiffness": 4.0e6, "secondary_mass": 40000.0}))
    assert car["vehicle"]["primary_mass"] == pytest.approx(2000.0, rel=1e-12)
    assert car["vehicle"]["secondary_stiffness"] == pytest.approx(1.0e6, rel=1e-12)
    assert car["vehicle"]["secondary_mass"] == 40000.0
    per = _plant(RunConfig(**base, vehicle_parameters={"values_per": "magnet", "primary_mass": 1500.0}))
    assert per["vehicle"]["primary_mass"] == pytest.approx(1500.0, rel=1e-12)
    # the other values keep the set's car totals (Table 1's per-magnet values x 8 / 4)
    assert per["vehicle"]["primary_stiffness"] == pytest.approx(1.45e7 * 8 / 4, rel=1e-12)
    table2 = _plant(RunConfig(vehicle="table2", magnets_per_car=2, design="tr06_passive",
                              vehicle_parameters={"values_per": "magnet", "primary_mass": 1.0e4}))
    assert table2["vehicle"]["primary_mass"] == pytest.approx(1.0e4, rel=1e-12)


@pytest.mark.parametrize("vehicle, magnets", [("table1", 8), ("table1", 1), ("table2", 2), ("section25", 2)])
def test_an_override_without_values_per_where_readings_differ_is_refused(vehicle: str, magnets: int) -> None:
    with pytest.raises(ParameterError, match=re.escape("expected values_per: car")):
        RunConfig(vehicle=vehicle, magnets_per_car=magnets, design="tr06_passive",
                  vehicle_parameters={"primary_mass": 1000.0})


def test_an_override_without_values_per_at_one_magnet_of_a_per_car_set_is_the_car() -> None:
    plant = _plant(RunConfig(vehicle="table2", design="tr06_passive", vehicle_parameters={"primary_mass": 2.0e4}))
    assert plant["vehicle"]["primary_mass"] == 2.0e4


def test_a_bad_values_per_is_named() -> None:
    with pytest.raises(ParameterError, match=re.escape("vehicle_parameters.values_per = 'cars': expected one of "
                                                       "['car', 'magnet'] (did you mean 'car'?)")):
        RunConfig(vehicle="table2", design="tr06_passive", vehicle_parameters={"values_per": "cars",
                                                                                "primary_mass": 2.0e4})
