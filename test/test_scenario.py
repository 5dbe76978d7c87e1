"""Scenario files (gpi_ros.core.scenario): every bad input is a ConfigError naming its field."""

import copy
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from gpi_ros.core.errors import ConfigError
from gpi_ros.core.gpi import GpiLearner
from gpi_ros.core.scenario import build_controller, load_scenario, parse_scenario
from plant_sim.models import LinearPlant, MassSpringChain

CONFIG = Path(__file__).resolve().parents[1] / "config"

MINIMAL = {
    "duration": 2.0,
    "rate_hz": 100.0,
    "plant": {"type": "mass_spring", "masses": [1.0, 1.0], "springs": [1.0, 1.0, 30.0]},
    "x0": [0.1, 0.0, 0.0, 0.0],
    "controllers": {"lqr": {"type": "lqr"}},
}


@pytest.fixture
def paper_dict():
    with open(CONFIG / "paper.yaml") as fh:
        return yaml.safe_load(fh)


def test_minimal_scenario_parses():
    scenario = parse_scenario(copy.deepcopy(MINIMAL))
    assert isinstance(scenario.plant, MassSpringChain)
    assert scenario.plant.actuated == (2,)                   # default: the last mass
    np.testing.assert_array_equal(scenario.Q, np.eye(4))     # default cost: Q = I, R = I
    np.testing.assert_array_equal(scenario.R, np.eye(1))
    assert scenario.dt == pytest.approx(0.01) and scenario.steps == 200
    assert scenario.events == () and scenario.names() == ["lqr"]
    assert scenario.name == "scenario"


def test_paper_yaml_parses_to_the_papers_setup():
    scenario = load_scenario(CONFIG / "paper.yaml")
    assert (scenario.duration, scenario.rate_hz) == (60.0, 1000.0)
    np.testing.assert_array_equal(scenario.x0, [0.1, 0.0, 0.0, 0.0])          # eq. (29)
    np.testing.assert_array_equal(scenario.Q, np.eye(4))                       # eq. (31)
    np.testing.assert_array_equal(scenario.R, np.eye(1))
    (event,) = scenario.events
    assert (event.t, event.set, event.reset_state) == (30.0, {"k3": 0.3}, True)
    (_, nominal), (t1, damaged) = scenario.phase_plants()
    assert t1 == 30.0 and nominal.parameters["k3"] == 30.0 and damaged.parameters["k3"] == 0.3
    assert scenario.names()[:4] == ["gpi", "gpi_paper", "lqr", "damping"]
    gpi = build_controller(scenario.controller("gpi"), scenario)
    np.testing.assert_allclose(gpi.gain, [[0, 0, 0, 4]])                       # eq. (36)
    with pytest.raises(ConfigError) as err:
        scenario.controller("nope")
    assert err.value.field == "controllers"


def test_cost_forms():
    data = copy.deepcopy(MINIMAL)
    data["cost"] = {"Q": 2.0, "R": [[3.0]]}
    s = parse_scenario(data)
    np.testing.assert_array_equal(s.Q, 2.0 * np.eye(4))
    np.testing.assert_array_equal(s.R, [[3.0]])
    data["cost"] = {"Q": [1, 2, 3, 4]}
    np.testing.assert_array_equal(parse_scenario(data).Q, np.diag([1, 2, 3, 4]))


def test_linear_plant_scenario_and_its_events():
    data = {
        "duration": 1.0, "rate_hz": 10.0, "x0": [1.0, 0.0],
        "plant": {"type": "linear", "A": [[0, 1], [-1, 0]], "B": [[0], [1]]},
        "events": [{"t": 0.5, "set": {"A[2,1]": -4.0}, "reset_state": True, "x0": [0.0, 1.0]}],
        "controllers": {"k": {"type": "linear", "K": [[0, 1]]}},
    }
    s = parse_scenario(data)
    assert isinstance(s.plant, LinearPlant)
    np.testing.assert_array_equal(s.phase_plants()[1][1].A, [[0, 1], [-4, 0]])
    np.testing.assert_array_equal(s.events[0].x0, [0.0, 1.0])


def _set(data, path, value):
    *parents, last = path
    for key in parents:
        data = data[key]
    if value is _DELETE:
        del data[last]
    else:
        data[last] = value


_DELETE = object()

BAD = [
    # (path in paper.yaml, new value, expected field prefix)
    (("x0",), _DELETE, "x0"),
    (("plant",), _DELETE, "plant"),
    (("duration",), _DELETE, "duration"),
    (("controllers",), _DELETE, "controllers"),
    (("plant", "masses"), _DELETE, "plant.masses"),
    (("events", 0, "t"), _DELETE, "events[0].t"),
    (("controllers", "damping", "K"), _DELETE, "controllers.damping.K"),
    (("colour",), "blue", "colour"),
    (("plant", "colour"), "blue", "plant.colour"),
    (("cost", "S"), 1.0, "cost.S"),
    (("controllers", "gpi", "alpha"), 0.1, "controllers.gpi.alpha"),
    (("controllers", "lqr", "K"), [[0, 0, 0, 1]], "controllers.lqr.K"),
    (("events", 0, "when"), 30.0, "events[0].when"),
    (("plant", "masses"), [0.0, 1.0], "plant.masses[0]"),
    (("plant", "masses"), [1.0, -2.0], "plant.masses[1]"),
    (("plant", "springs"), [1.0, -1.0, 30.0], "plant.springs[1]"),
    (("plant", "springs"), [1.0, 1.0], "plant.springs"),
    (("plant", "actuated"), [3], "plant.actuated"),
    (("cost", "Q"), [[1, 0.5, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], "cost.Q"),   # not symmetric
    (("cost", "Q"), [1.0, -1.0, 1.0, 1.0], "cost.Q"),                                      # not PSD
    (("cost", "Q"), [[1, 2, 0, 0], [2, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], "cost.Q"),   # symmetric, eig -1
    (("cost", "Q"), -1.0, "cost.Q"),
    (("cost", "Q"), [[1, 0], [0, 1]], "cost.Q"),
    (("cost", "R"), 0.0, "cost.R"),
    (("cost", "R"), -1.0, "cost.R"),
    (("controllers", "gpi", "T"), "long", "controllers.gpi.T"),  # (0 or omitted: the default rule)
    (("controllers", "gpi", "T"), -6.6, "controllers.gpi.T"),
    (("controllers", "gpi", "n"), 9, "controllers.gpi.n"),                                 # L = 10
    (("controllers", "gpi", "delta2"), 1e-12, "controllers.gpi.delta2"),                   # < delta1
    (("controllers", "gpi", "mode"), "literal", "controllers.gpi.mode"),
    (("controllers", "gpi", "sweeps"), 0, "controllers.gpi.sweeps"),
    (("x0",), [0.1, 0.0, 0.0], "x0"),
    (("x0",), [0.1, 0.0, 0.0, float("nan")], "x0"),
    (("events", 0, "set"), {"k9": 1.0}, "events[0].set.k9"),
    (("events", 0, "set"), {"k3": -0.3}, "events[0].set"),
    (("events", 0, "t"), 0.0, "events[0].t"),
    (("events", 0, "t"), -1.0, "events[0].t"),
    (("events", 0, "t"), 60.0, "events[0].t"),
    (("events", 0, "t"), 75.0, "events[0].t"),
    (("events", 0, "reset_state"), "yes", "events[0].reset_state"),
    (("events", 0, "t"), 30.0004, "events[0].t"),  # off the 1 kHz grid (was rounded up to 30.001 silently)
    (("events",), {"t": 30.0}, "events"),
    (("controllers", "gpi", "initial_gain"), [[0, 0, 0, 4]], "controllers.gpi.W0"),        # both given
    (("plant", "type"), "beam", "plant.type"),
    (("controllers", "gpi", "type"), "mpc", "controllers.gpi.type"),
    (("controllers",), {}, "controllers"),
    (("duration",), 0.0, "duration"),
    (("rate_hz",), -1000.0, "rate_hz"),
    (("controllers", "gpi", "probing"), {"kind": "sines", "amplitud": 0.1}, "controllers.gpi.probing.amplitud"),
    (("controllers", "gpi", "probing"), 5, "controllers.gpi.probing"),
    (("controllers", "offpolicy", "probing"), {"amplitud": 0.1}, "controllers.offpolicy.probing.amplitud"),
    (("controllers", "offpolicy", "probing"), "sines", "controllers.offpolicy.probing"),
    # 10 Hz: one period (0.1 s) is longer than the off-policy entry's sub-intervals (T/n = 2/40 s; gpi's
    # 6.6/30 s hold): every sample would be a data break
    (("rate_hz",), 10.0, "controllers.offpolicy.T"),
]


@pytest.mark.parametrize("path,value,field", BAD, ids=[f"{'.'.join(map(str, p))}={v!r:.30}" for p, v, _ in BAD])
def test_bad_field_raises_config_error_naming_it(paper_dict, path, value, field):
    _set(paper_dict, path, value)
    with pytest.raises(ConfigError) as err:
        parse_scenario(paper_dict)
    assert err.value.field.startswith(field), err.value.field
    assert str(err.value).startswith(err.value.field)


def test_a_rate_whose_periods_break_every_window_is_refused_with_the_rule(paper_dict):
    paper_dict["controllers"] = {"gpi": {"type": "gpi", "initial_gain": [[0, 0, 0, 4]]}}  # T, n by the default rule
    paper_dict["rate_hz"] = 10.0
    with pytest.raises(ConfigError) as err:
        parse_scenario(paper_dict)
    assert err.value.field == "controllers.gpi.T" and "T >= n / rate_hz" in str(err.value)
    T, n = (float(v) for v in re.search(r"T/n = ([\d.]+)/(\d+)", str(err.value)).groups())
    paper_dict["controllers"]["gpi"].update(T=n / 10.0)  # the rule it states: then it loads and learns
    scenario = parse_scenario(paper_dict)
    assert build_controller(scenario.controller("gpi"), scenario).max_gap == pytest.approx(0.1)
    paper_dict["controllers"]["gpi"].update(T=n / 10.0, max_gap=0.05)  # a max_gap given is named itself
    with pytest.raises(ConfigError) as err:
        parse_scenario(paper_dict)
    assert err.value.field == "controllers.gpi.max_gap"


def test_a_misspelt_required_field_is_named_with_the_likely_one(paper_dict):
    paper_dict["rate_hzz"] = paper_dict.pop("rate_hz")  # before: "rate_hz: required field is missing"
    with pytest.raises(ConfigError) as err:
        parse_scenario(paper_dict)
    assert err.value.field == "rate_hzz" and "did you mean rate_hz?" in str(err.value)
    paper_dict["controllers"]["gpi"]["sweepz"] = 2  # and inside an entry
    paper_dict["rate_hz"] = paper_dict.pop("rate_hzz")
    with pytest.raises(ConfigError) as err:
        parse_scenario(paper_dict)
    assert err.value.field == "controllers.gpi.sweepz" and "did you mean sweeps?" in str(err.value)


def _three_masses(actuated: int, events: list) -> dict:
    return {"duration": 10.0, "rate_hz": 100.0, "x0": [0.1, 0, 0, 0, 0, 0], "events": events,
            "plant": {"type": "mass_spring", "masses": [1, 1, 1], "springs": [1, 1, 1, 1], "actuated": [actuated]},
            "controllers": {"lqr": {"type": "lqr"}}}


def test_a_plant_no_input_can_stabilize_is_refused_naming_the_mode():
    # before: accepted; LQR "0 % gain error, stable NO", GPI "cannot learn ... raise probing.amplitude"
    with pytest.raises(ConfigError) as err:
        parse_scenario(_three_masses(2, []))  # the antisymmetric mode (1, 0, -1) leaves mass 2 at rest
    assert err.value.field == "plant.actuated" and "±1.414j" in str(err.value)
    parse_scenario(_three_masses(3, []))
    with pytest.raises(ConfigError) as err:  # k3 = 0 (between masses 2 and 3) cuts masses 1-2 off the force
        parse_scenario(_three_masses(3, [{"t": 5.0, "set": {"k3": 0.0}}]))
    assert err.value.field == "events[0].set" and "not stabilizable" in str(err.value)


@pytest.mark.parametrize("kind", ["gpi", "offpolicy", "adaptive_lqr"])
def test_a_learner_starting_from_a_destabilizing_gain_is_refused(paper_dict, kind):
    # u = +4 x2' pumps energy into the paper's oscillator: A - B K0 has eigenvalues with Re > 0
    A, B = load_scenario(CONFIG / "paper.yaml").plant.linearization()
    K0 = np.array([[0.0, 0.0, 0.0, -4.0]])
    growth = np.max(np.linalg.eigvals(A - B @ K0).real)
    assert growth > 0
    paper_dict["controllers"] = {"c": {"type": kind, "initial_gain": K0.tolist()}}
    with pytest.raises(ConfigError) as err:
        parse_scenario(paper_dict)
    assert err.value.field == "controllers.c.initial_gain" and f"{growth:+.3g}" in str(err.value)
    paper_dict["controllers"] = {"c": {"type": "linear", "K": K0.tolist()}}  # a fixed law may be anything
    parse_scenario(paper_dict)


def test_neither_w0_nor_initial_gain(paper_dict):
    del paper_dict["controllers"]["gpi"]["W0"]
    with pytest.raises(ConfigError) as err:
        parse_scenario(paper_dict)
    assert err.value.field == "controllers.gpi.W0"


def test_events_must_increase(paper_dict):
    paper_dict["events"].append({"t": 20.0, "set": {"k3": 1.0}})
    with pytest.raises(ConfigError) as err:
        parse_scenario(paper_dict)
    assert err.value.field == "events[1].t"


def test_scenario_must_be_a_mapping():
    with pytest.raises(ConfigError) as err:
        parse_scenario([1, 2, 3])
    assert err.value.field == "scenario"


def test_load_scenario_file_errors(tmp_path):
    with pytest.raises(ConfigError) as err:
        load_scenario(tmp_path / "missing.yaml")
    assert err.value.field == "scenario"
    bad = tmp_path / "bad.yaml"
    bad.write_text("plant: [unclosed\n")
    with pytest.raises(ConfigError) as err:
        load_scenario(bad)
    assert err.value.field == "scenario"
    good = tmp_path / "good.yaml"
    good.write_text(yaml.safe_dump(MINIMAL))
    assert load_scenario(good).names() == ["lqr"]


def test_initial_gain_gives_a_learner_with_that_gain(paper_dict):
    del paper_dict["controllers"]["gpi"]["W0"]
    K0 = [[0.1, 0.2, -0.3, 2.0]]
    paper_dict["controllers"]["gpi"]["initial_gain"] = K0
    scenario = parse_scenario(paper_dict)
    learner = build_controller(scenario.controller("gpi"), scenario)
    assert isinstance(learner, GpiLearner)
    # the greedy policy of W0 is u = -K0 x: K = R⁻¹B'P(W0)
    np.testing.assert_allclose(learner.gain, K0, atol=1e-12)
    x = np.array([1.0, -1.0, 0.5, 2.0])
    np.testing.assert_allclose(learner.act(0.0, x), -np.array(K0) @ x, atol=1e-12)


def test_initial_gain_without_symmetric_p_is_rejected():
    # two inputs on x1' and x2' (B = [e2, e4]): B'P B = R K0 B must be symmetric; K0 B = [[0, 1], [0, 0]] is not
    data = copy.deepcopy(MINIMAL)
    data["plant"]["actuated"] = [1, 2]
    data["controllers"] = {"gpi": {"type": "gpi", "initial_gain": [[0, 0, 0, 1], [0, 0, 0, 0]]}}
    with pytest.raises(ConfigError) as err:
        parse_scenario(data)  # every controller is built (validated) at parse time
    assert err.value.field == "controllers.gpi.initial_gain"


DEFERRED = [
    (("controllers", "damping", "K"), [[0.0, 0.0, 4.0]], "controllers.damping.K"),
    (("controllers", "gpi", "W0"), [0.0, 4.0], "controllers.gpi.W0"),
    (("controllers", "lqr", "Q"), [1.0, -1.0, 1.0, 1.0], "controllers.lqr.Q"),
    (("controllers", "gpi", "B"), [[1.0]], "controllers.gpi.B"),
]


@pytest.mark.parametrize("path,value,field", DEFERRED, ids=[f for _, _, f in DEFERRED])
def test_bad_controller_matrix_is_rejected_at_parse_time(paper_dict, path, value, field):
    _set(paper_dict, path, value)
    with pytest.raises(ConfigError) as err:
        parse_scenario(paper_dict)
    assert err.value.field == field


def test_lqr_without_stabilizing_solution_is_a_config_error():
    # x2' = x2 is unstable and not reachable from u: no stabilizing gain exists
    data = {"duration": 1.0, "rate_hz": 10.0, "x0": [1.0, 1.0],
            "plant": {"type": "linear", "A": [[1.0, 0.0], [0.0, 1.0]], "B": [[1.0], [0.0]]},
            "controllers": {"lqr": {"type": "lqr"}}}
    with pytest.raises(ConfigError) as err:
        parse_scenario(data)
    # the plant itself is refused (for every controller), naming the mode (before: controllers.lqr)
    assert err.value.field == "plant.B" and "mode(s) at 1 cannot" in str(err.value)


@pytest.mark.parametrize("path", [("rate_hz",), ("controllers", "gpi", "T")])
def test_boolean_is_not_a_number(paper_dict, path):
    _set(paper_dict, path, True)
    with pytest.raises(ConfigError) as err:
        parse_scenario(paper_dict)
    assert err.value.field == ".".join(path)


def test_one_entry_runs_on_its_own_as_in_the_whole_scenario(paper_dict):
    # simulate_entry (a suite file's entries one at a time) gives the trajectory the whole scenario's run
    # gives that entry, runs an entry given in place of the file's, and names a missing or refused one
    from gpi_ros.core.runner import run_scenario, simulate_entry

    data = dict(paper_dict, duration=2.0, events=[])
    whole = run_scenario(parse_scenario(data), ["lqr"])["lqr"]
    one, traj = simulate_entry(data, "lqr")
    assert one.names() == ["lqr"]
    np.testing.assert_array_equal(traj.x, whole.x)
    _, safe = simulate_entry(data, "lqr", {"type": "linear", "K": [[0, 0, 0, 4.0]]})
    assert not np.array_equal(safe.x, whole.x)
    with pytest.raises(ConfigError, match=r"controllers\.nope"):
        simulate_entry(data, "nope")
    with pytest.raises(ConfigError, match=r"controllers\.lqr"):
        simulate_entry(data, "lqr", {"type": "lqr", "bogus": 1})
