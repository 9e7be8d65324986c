"""A control law as a plug-in (maglev_control.plugins, docs/control-laws.md): examples/pd_law.py
in the project's controller node, the numeric path and a sweep on Dask; bad plug-ins refused
at the input check (exit 2) or, when ``update`` fails during the run, a counted event and a
counted fallback; the plug-in's identity in the sweep key; its linear model in the report.

Graph and numeric path run the same law on the same samples, so their states are identical
bit for bit, as for the project's own laws (tests/test_parity.py); the recorded response is
also held against the sampled closed loop computed independently (tests/helpers/sampled_loop.py).
"""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from maglev_analysis import analyze_run, read_bag
from maglev_bringup.graph_config import RunConfig
from maglev_bringup.graph_runner import run_graph
from maglev_numeric.simulate import simulate, simulate_run
from maglev_sim import topics
from maglev_sim.parameters import ParameterError, load_study_parameters
from sampled_loop import sampled_step_response
from state_compare import assert_state_identical

ROOT = Path(__file__).resolve().parent.parent
PD_FILE = f"{ROOT / 'examples' / 'pd_law.py'}:PDLaw"
KP, KD = 2.0e8, 2.0e6      # examples/pd_law.py's PARAMETERS defaults
AMPLITUDE, START = 1.0e-3, 0.1


def _pd_plugin_law(kp: float, kd: float, period: float):
    """examples/pd_law.py's formula, written out: f = -(kp gap + kd v_p), v_p the integrated accelerometer."""
    def law(k: int, y: dict[str, float]) -> float:
        return -(kp * y["gap"] + kd * y["v_p"])
    return law


def _law_file(tmp_path: Path, name: str, body: str) -> str:
    """A plug-in module written for a test; returns its path:Class spec."""
    path = tmp_path / f"{name}.py"
    path.write_text(textwrap.dedent(body))
    return f"{path}:Law"


BASE_LAW = """
import numpy as np

class Law:
    PARAMETERS = {"k": (1.0e8, "gain [N/m]")}

    def __init__(self, context, params):
        self.g0, self.k, self.n = context.nominal_air_gap, params["k"], context.n_magnets

    def reset(self):
        pass

    def update(self, sample):
        return -self.k * (sample.air_gap - self.g0)
"""


# ------------------------------------------------------------------ the three places
@pytest.mark.parametrize("single_process, spec", [(False, "examples.pd_law:PDLaw"), (True, PD_FILE)],
                         ids=["processes-module", "single_process-file"])
def test_the_plugin_in_the_graph_equals_the_numeric_path_bit_for_bit(single_process: bool, spec: str, ros_domain: int,
                                                                     tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(ROOT)    # examples.pd_law: a module importable from the current directory
    cfg = RunConfig(scenario="step", duration=1.0, amplitude=AMPLITUDE, start_time=START, primary_law=spec)
    graph = run_graph(cfg, tmp_path / "graph", single_process=single_process, domain_id=ros_domain, quiet=True)
    numeric = simulate(cfg)
    assert_state_identical(graph.bag_path, numeric)
    n = graph.summary["steps"]
    assert graph.summary["commands"]["primary"]["accepted"] == n == 1000
    assert graph.summary["commands"]["primary"]["fallback_steps"] == 0
    state = read_bag(graph.bag_path).topic("/maglev/state")
    study = load_study_parameters()
    model = sampled_step_response(study.vehicle, _pd_plugin_law(KP, KD, cfg.control_period),
                                  study.secondary_control.skyhook_damping, cfg.control_period, n, AMPLITUDE, START)
    err = np.max(np.abs(state["primary_displacement"][:, 0] - model["y_p"])) / AMPLITUDE
    assert err <= 1e-6 and np.max(state["primary_displacement"]) > 0.9 * AMPLITUDE, err
    # the node ran the plug-in with its parameters declared as ROS parameters
    params = (tmp_path / "graph" / "params.yaml").read_text()
    assert "law_params:" in params and "kp: 200000000.0" in params


def test_a_small_sweep_runs_the_plugin_on_dask_and_an_edited_law_is_run_again(tmp_path: Path) -> None:
    """A LocalCluster, then an existing scheduler; the sweep's numbers are the numeric path's;
    editing the law's file changes every key (nothing of the old law is reused)."""
    from distributed import LocalCluster

    import maglev_sweeps as sw

    law = tmp_path / "laws" / "my_pd.py"
    law.parent.mkdir()
    law.write_text((ROOT / "examples" / "pd_law.py").read_text())
    base = {"scenario": "step", "duration": 0.5, "primary_law": f"{law}:PDLaw"}
    axes = [sw.Axis("primary_law_params.kp", (1.0e8, 2.0e8))]
    first = sw.run_sweep(sw.build_points(base, axes), tmp_path / "out", workers=1, progress=False, axes=axes,
                         base=base, figures="none")
    assert first.ran == 2 and not first.failed, first.rows
    cfg = RunConfig.from_mapping(base)
    study = load_study_parameters()
    for kp in (1.0e8, 2.0e8):   # each point ran the plug-in with its kp: the largest force of its sampled loop
        model = sampled_step_response(study.vehicle, _pd_plugin_law(kp, KD, cfg.control_period),
                                      study.secondary_control.skyhook_damping, cfg.control_period, 500,
                                      cfg.amplitude, cfg.start_time)
        row = next(r for r in first.rows if r["primary_law_params.kp"] == kp)
        assert row["primary_force_max_abs_n"] == pytest.approx(np.max(np.abs(model["f_p"])), rel=1e-6)
    law.write_text(law.read_text().replace('"kd": (2.0e6,', '"kd": (1.0e6,'))    # the law is edited
    edited = sw.build_points(base, axes)
    assert not {p.key for p in edited} & {p.key for p in first.points}
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        again = sw.run_sweep(edited, tmp_path / "out", scheduler=cluster.scheduler_address, progress=False,
                             axes=axes, base=base, figures="none")
    assert again.ran == 2 and again.skipped == 0 and not again.failed, again.rows
    row2 = next(r for r in again.rows if r["primary_law_params.kp"] == 2.0e8)
    assert row2["primary_force_max_abs_n"] != pytest.approx(row["primary_force_max_abs_n"], rel=1e-3)


def test_a_worker_without_the_file_runs_the_point_from_the_shipped_source(tmp_path: Path) -> None:
    from maglev_control.plugins import law_sources
    from maglev_sweeps.points import config_point

    law = tmp_path / "gone" / "shipped_pd.py"
    law.parent.mkdir()
    law.write_text((ROOT / "examples" / "pd_law.py").read_text())
    cfg = RunConfig(scenario="step", duration=0.2, primary_law=f"{law}:PDLaw")
    point = config_point(0, cfg)
    options = {"plugins": law_sources([point.config])}
    law.unlink()                                          # this worker has no file
    code = ("import json, sys\nfrom maglev_sweeps.worker import run_point\n"
            "config, key, options = json.loads(sys.stdin.read())\n"
            "print(json.dumps(run_point(config, key, options), default=str))\n")
    env = dict(os.environ, PYTHONPATH=os.environ.get("PYTHONPATH", ""))
    r = subprocess.run([sys.executable, "-c", code], input=json.dumps([point.config, point.key, options]),
                       capture_output=True, text=True, cwd="/", env=env, timeout=300)
    rec = json.loads(r.stdout.strip().splitlines()[-1])
    assert rec["status"] == "ok", rec
    study = load_study_parameters()
    model = sampled_step_response(study.vehicle, _pd_plugin_law(KP, KD, cfg.control_period),
                                  study.secondary_control.skyhook_damping, cfg.control_period, 200, cfg.amplitude,
                                  cfg.start_time)
    assert rec["metrics"]["primary_force_max_abs_n"] == pytest.approx(np.max(np.abs(model["f_p"])), rel=1e-6)


# ------------------------------------------------------------------ the report
def test_the_report_shows_the_plugins_linear_model_beside_the_recording(tmp_path: Path) -> None:
    cfg = RunConfig(scenario="step", duration=2.0, primary_law=PD_FILE)
    simulate_run(cfg, tmp_path / "run")
    a = analyze_run(tmp_path / "run")
    y_p = a.step.channels["y_p"]
    assert y_p.predicted is not None                      # a model where one exists
    assert abs(y_p.deviation["overshoot"]) < 1.0          # the continuous model of the 1 kHz sampled law [pp]
    assert y_p.deviation["settling_time"] == pytest.approx(0.0, abs=0.03 * y_p.predicted.settling_time)
    assert a.bag.run_config["controllers"]["primary"]["linear_model"]["inputs"] == ["gap", "v_p"]
    assert not any("no model is known" in n for n in a.notes)


def test_a_plugin_without_a_linear_model_gets_no_model_in_the_report(tmp_path: Path) -> None:
    spec = _law_file(tmp_path, "no_model", BASE_LAW)
    simulate_run(RunConfig(scenario="step", duration=0.3, primary_law=spec), tmp_path / "run")
    a = analyze_run(tmp_path / "run")
    assert a.step.channels["y_p"].predicted is None
    assert any("no model is known" in n and "supplies no linear model" in n for n in a.notes), a.notes


def test_the_closed_loop_with_the_projects_laws_as_linear_laws_is_the_designs_closed_loop() -> None:
    import control

    from maglev_control.designs import closed_loop, get_design
    from maglev_control.law_models import closed_loop_with, lag_lead_law, skyhook_law

    d = get_design("active_primary_semiactive_secondary")
    ours = closed_loop(d.vehicle, d.primary, d.secondary)
    general = closed_loop_with(d.vehicle, lag_lead_law(d.primary), skyhook_law(d.secondary))
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(general.A)), np.sort_complex(np.linalg.eigvals(ours.A)),
                               rtol=1e-9)
    t = np.linspace(0.0, 2.0, 2001)
    np.testing.assert_allclose(control.step_response(general, T=t).outputs, control.step_response(ours, T=t).outputs,
                               rtol=1e-7, atol=1e-9)


# ------------------------------------------------------------------ bad plug-ins
BAD_PLUGINS = [
    ("missing module", {"primary_law": "no_such_module_xyz:Law"}, ["primary_law", "no module 'no_such_module_xyz'",
                                                                     "expected module:Class"]),
    ("no colon", {"primary_law": "examples.pd_law"}, ["primary_law", "expected module:Class"]),
    ("missing file", {"primary_law": "/nonexistent/law.py:Law"}, ["primary_law", "no file", "expected"]),
    ("missing class", {"primary_law": f"{ROOT / 'examples' / 'pd_law.py'}:PdLaw"},
     ["has no class 'PdLaw'", "did you mean 'PDLaw'"]),
    ("params without a law", {"primary_law_params": {"kp": 1.0}}, ["primary_law_params", "without primary_law",
                                                                   "expected primary_law: module:Class"]),
    ("unknown parameter", {"primary_law": PD_FILE, "primary_law_params": {"kpp": 1.0}},
     ["primary_law_params: unknown key 'kpp'", "did you mean 'kp'"]),
    ("parameter of the wrong type", {"primary_law": PD_FILE, "primary_law_params": {"kp": "stiff"}},
     ["primary_law_params.kp = 'stiff': expected a finite number"]),
    ("a primary law for the secondary", {"secondary_law": PD_FILE}, ["PDLaw(context", "raised ValueError",
                                                                      "not a secondary one"]),
]
BAD_SOURCES = [
    ("no update", BASE_LAW.replace("def update(self, sample)", "def step(self, sample)"),
     ["has no update() method", "expected the interface of docs/control-laws.md"]),
    ("update without the sample", BASE_LAW.replace("def update(self, sample)", "def update(self)"),
     ["Law.update does not take (self, sample)"]),
    ("constructor of another shape", BASE_LAW.replace("def __init__(self, context, params)", "def __init__(self)"),
     ["Law(context, params) cannot be called with two arguments"]),
    ("import error", "import no_such_dependency_xyz\n" + BASE_LAW,
     ["raised ModuleNotFoundError", "no_such_dependency_xyz", "expected a module that imports"]),
    ("bad PARAMETERS", BASE_LAW.replace('{"k": (1.0e8, "gain [N/m]")}', '{"k": 1.0e8}'),
     ["PARAMETERS['k'] = 100000000.0: expected (default, description)"]),
    ("a linear model of unknown inputs", BASE_LAW + "\n    def linear_model(self):\n        return ([], [], [], "
                                                  "[[1.0]], ['air_gap'])\n",
     ["linear_model()", "inputs ['air_gap']: expected distinct names from ['gap', 'y_i'"]),
    ("a linear model that raises", BASE_LAW + "\n    def linear_model(self):\n        raise RuntimeError('todo')\n",
     ["linear_model() raised RuntimeError: todo"]),
]


@pytest.mark.parametrize("values, words", [pytest.param(v, w, id=i) for i, v, w in BAD_PLUGINS])
def test_bad_plugins_are_refused_naming_what_is_wrong(values: dict, words: list[str]) -> None:
    with pytest.raises(ParameterError) as err:
        RunConfig.from_mapping(values)
    assert all(w in str(err.value) for w in words), str(err.value)


@pytest.mark.parametrize("source, words", [pytest.param(s, w, id=i) for i, s, w in BAD_SOURCES])
def test_bad_plugin_classes_are_refused_naming_what_is_wrong(source: str, words: list[str], tmp_path: Path) -> None:
    spec = _law_file(tmp_path, f"bad_{abs(hash(source)) % 10**8}", source)
    with pytest.raises(ParameterError) as err:
        RunConfig.from_mapping({"primary_law": spec})
    assert all(w in str(err.value) for w in words), str(err.value)


def test_a_bad_plugin_exits_2_before_anything_is_written(tmp_path: Path) -> None:
    for argv, words in ((["--primary-law", "no_such_module_xyz:Law"], "no module 'no_such_module_xyz'"),
                        (["--primary-law", PD_FILE, "--primary-law-param", "kq=3"], "unknown key 'kq'"),
                        (["--primary-law-param", "kp"], "expected NAME=VALUE")):
        r = subprocess.run([sys.executable, str(ROOT / "scripts" / "simulate.py"), *argv, "--scenario", "step",
                            "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=120)
        assert r.returncode == 2 and words in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "out").exists()


def test_a_bad_law_parameter_stops_the_controller_node_with_exit_2(ros_domain: int) -> None:
    r = subprocess.run([sys.executable, "-m", "maglev_control.primary_controller_node", "--ros-args",
                        "-p", f"law:={PD_FILE}", "-p", "law_params.kq:=1.0"],
                       capture_output=True, text=True, timeout=60, env=dict(os.environ, ROS_DOMAIN_ID=str(ros_domain)))
    assert r.returncode == 2, r.stderr
    assert "parameter(s) 'law_params.kq' (did you mean 'law_params.k" in r.stderr, r.stderr


FAILING_LAW = BASE_LAW.replace("""        return -self.k * (sample.air_gap - self.g0)""", """        if 100 <= sample.step < 104:
            raise ZeroDivisionError("the law divided by zero")
        if 200 <= sample.step < 202:
            return [float("nan")] * self.n
        return -self.k * (sample.air_gap - self.g0)""")


def test_a_law_that_fails_in_update_is_a_counted_event_and_a_counted_fallback(ros_domain: int, tmp_path: Path) -> None:
    """An exception (steps 100-103) and NaN forces (200-201): no command for those steps, an
    event law_failed each, passive steps counted; the controller is declared dead after 3
    and recovers; the run completes, and graph and numeric path agree."""
    spec = _law_file(tmp_path, "failing", FAILING_LAW)
    cfg = RunConfig(scenario="step", duration=0.4, primary_law=spec)
    numeric = simulate(cfg)
    graph = run_graph(cfg, tmp_path / "graph", single_process=True, domain_id=ros_domain, quiet=True)
    events = read_bag(graph.bag_path).topic(topics.EVENTS)   # the node's events, in the bag
    graph_events = [{"step": int(events["step"][k]), "code": str(events["code"][k]),
                     "detail": str(events["detail"][k])} for k in range(len(events))]
    for s, every in ((numeric.summary, numeric.summary["events"]), (graph.summary, graph_events)):
        assert s["steps"] == 400 and s["exit_code"] == 0
        c = s["commands"]["primary"]
        assert c["accepted"] == 394 and c["fallback_steps"] == 6 and c["rejected"] == 0, c
        assert c["deaths"] == 1 and c["recoveries"] == 1, c
        assert s["controller_reports"]["primary"] == {"law_failed": 6}
        failed = [e for e in every if e["code"] == "law_failed"]
        assert [e["step"] for e in failed] == [100, 101, 102, 103, 200, 201], failed
        assert "raised ZeroDivisionError: the law divided by zero" in failed[0]["detail"]
        assert "returned NaN/Inf [nan]" in failed[-1]["detail"]
    assert_state_identical(graph.bag_path, numeric)
    state = numeric.state
    assert np.all(state["primary_force_command"][[100, 101, 102, 103, 200, 201], 0] == 0.0)   # passive
    assert np.all(state["primary_force_command"][[104, 150, 199, 202], 0] != 0.0)


def test_the_control_laws_doc_names_the_interface_as_the_code_has_it() -> None:
    from dataclasses import fields

    from maglev_control.law_models import MODEL_INPUTS
    from maglev_control.plugins import LawContext, LawSample

    doc = (ROOT / "docs" / "control-laws.md").read_text()
    rows = dict(re.findall(r"^\| `(\w+)` \| [^|]*\| ([^|]*) \|", doc, re.M))
    for name in [f.name for f in fields(LawContext)] + ["n_magnets"] + list(LawSample._fields) + list(MODEL_INPUTS):
        assert name in rows, f"docs/control-laws.md has no row for {name!r}"
    assert "law_failed" in doc and "sensor_sample_rejected" in doc


def test_replay_reruns_the_plugin_on_the_recorded_sensors(ros_domain: int, tmp_path: Path) -> None:
    """replay_bag.py --rerun primary of a plug-in run: the same law on the same samples, zero
    difference; with another gain (its own parameter name) a difference."""
    from maglev_bringup.replay import rerun_controller

    simulate_run(RunConfig(scenario="step", duration=0.3, primary_law=PD_FILE), tmp_path / "run")
    same = rerun_controller(tmp_path / "run" / "bag", "primary")
    assert same.answered == same.steps == 300 and same.max_abs_difference == [0.0]
    other = rerun_controller(tmp_path / "run" / "bag", "primary", {"kp": "1e8"})
    assert other.max_abs_difference[0] > 1.0


SKYHOOK_LAW = """
import numpy as np

class Skyhook:
    PARAMETERS = {"c_sky": (8.8e4, "skyhook damping per car [N s/m]")}

    def __init__(self, context, params):
        self.period, self.c = context.control_period, params["c_sky"]
        self.n_cars, self.per_car = context.n_cars, context.magnets_per_car
        self.reset()

    def reset(self):
        self.v = np.zeros(self.n_cars)

    def update(self, sample):
        self.v = self.v + self.period * sample.body_acceleration     # the integrated body accelerometer
        return np.repeat(-self.c * self.v / self.per_car, self.per_car)   # each link 1/N of its car's force

    def linear_model(self):
        return (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[-self.c / self.per_car]], ["v_s"])
"""


@pytest.mark.parametrize("consist", [dict(), dict(cars=2, magnets_per_car=2)], ids=["1x1", "2x2"])
def test_a_secondary_plugin_that_is_the_skyhook_rides_as_the_projects_skyhook(consist: dict, tmp_path: Path) -> None:
    """The skyhook written as a plug-in (per link, the car's force shared out) gives the state
    of the project's skyhook bit for bit, and its linear model the design's closed loop."""
    spec = _law_file(tmp_path, "skyhook_plugin", SKYHOOK_LAW).replace(":Law", ":Skyhook")
    run = dict(scenario="roughness", duration=0.5, fade_in=0.1, start_time=0.0, **consist)
    ours = simulate(RunConfig(**run))
    plugin = simulate(RunConfig(**run, secondary_law=spec), bag=tmp_path / "bag")
    for name in ("primary_displacement", "secondary_displacement", "secondary_force_command"):
        np.testing.assert_array_equal(plugin.state[name], ours.state[name], err_msg=name)
    assert np.max(np.abs(ours.state["secondary_force_command"])) > 1.0
    from maglev_analysis.model import loop_model
    from maglev_control.designs import closed_loop, get_design

    simulate(RunConfig(**run), bag=tmp_path / "ours")
    poles = np.sort_complex(loop_model(read_bag(tmp_path / "bag").run_config).poles())
    # the report's model of the same run with the project's skyhook (no plug-in model in it)
    np.testing.assert_allclose(poles, np.sort_complex(loop_model(read_bag(tmp_path / "ours").run_config).poles()),
                               rtol=1e-9)
    if not consist:   # one car on one magnet (ideal actuator): the design's 2-DOF loop, built by maglev_control
        d = get_design("active_primary_semiactive_secondary")
        want = np.linalg.eigvals(closed_loop(d.vehicle, d.primary, d.secondary).A)
        np.testing.assert_allclose(poles, np.sort_complex(want), rtol=1e-9)


def test_a_linear_model_may_be_a_state_space_or_a_tuple() -> None:
    """Both forms of linear_model() give the same model; a discrete-time one is refused."""
    import control

    from maglev_control.law_models import model_document

    a, b, c, d = [[-120.0]], [[1.0]], [[3.105e10]], [[-2.7e8]]
    ss = control.ss(a, b, c, d, inputs=["y_p"])
    assert model_document(ss, "here") == model_document((a, b, c, d, ["y_p"]), "here")
    with pytest.raises(ParameterError, match="expected continuous time"):
        model_document(control.c2d(ss, 1e-3), "here")
