"""Monte Carlo draws of fault kinds and targets (``--vary 'faults.N.kind=choice(...)'``):
every option is drawn, seeded, validated against the scenario and the vehicle before any run."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from hybridauv.cli.main import main
from hybridauv.core.errors import ConfigError
from hybridauv.scenarios.schema import load_scenario
from hybridauv.simulation.faults import DegradedFault, LossFault, StuckFault
from hybridauv.studies.montecarlo import make_study, run_seeds, simulate_run
from hybridauv.studies.perturbation import check_perturbations, load_vary_file, parse_vary
from hybridauv.vehicle.forms import load_vehicle

OID1 = load_vehicle("oid1")
STUCK_BOW = '[[faults]]\nkind = "stuck"\nactuator = "bow_plane"\nstart = 10.0\nend = 40.0\n'
KINDS = "faults.0.kind=choice(stuck, loss, degraded(efficiency=0.4))"
ACTUATORS = "faults.0.actuator=choice(bow_plane, stern_plane, rudder)"


def _scenario(tmp_path, faults=STUCK_BOW, duration=60.0):
    path = tmp_path / "faulty.toml"
    path.write_text(f'[scenario]\nname = "faulty"\nvehicle = "oid1"\nduration = {duration}\n'
                    '[references.speed]\nkind = "constant"\nvalue = 2.0\n'
                    '[references.heading]\nkind = "constant"\nvalue = 0.0\n'
                    '[references.depth]\nkind = "constant"\nvalue = 5.0\n'
                    '[initial]\neta = [0.0, 0.0, 5.0, 0.0, 0.0, 0.0]\nnu = [2.0, 0.0, 0.0, 0.0, 0.0, 0.0]\n' + faults)
    return path


def _draws(ps, sc, seed, n):
    rng = np.random.default_rng(seed)
    return [ps.apply(OID1, sc, ps.draw(rng)).faults[0] for _ in range(n)]


def test_draws_cover_every_kind_and_actuator_and_keep_the_rest(tmp_path):
    sc = load_scenario(_scenario(tmp_path))
    ps = check_perturbations([parse_vary(KINDS), parse_vary(ACTUATORS), parse_vary("faults.0.start=uniform(-5, 5)")],
                             OID1, sc)
    faults = _draws(ps, sc, 11, 90)
    kinds = {type(f) for f in faults}
    assert kinds == {StuckFault, LossFault, DegradedFault}
    assert {f.actuator for f in faults} == {"bow_plane", "stern_plane", "rudder"}
    assert len({(type(f), f.actuator) for f in faults}) == 9  # the two choices are drawn independently
    for f in faults:
        assert 5.0 <= f.start <= 15.0 and f.end == 40.0  # the entry's end kept, its start drawn
        if isinstance(f, DegradedFault):
            assert f.efficiency == 0.4  # the option's magnitude
        if isinstance(f, StuckFault):
            assert f.position is None  # where it is, as the scenario's entry says
    counts = np.array([sum(isinstance(f, k) for f in faults) for k in (StuckFault, LossFault, DegradedFault)])
    assert np.all(np.abs(counts - 30) < 15)  # equal probabilities (90 draws: 30 +- 4.5 sd each)
    assert isinstance(sc.faults[0], StuckFault) and sc.faults[0].actuator == "bow_plane"  # scenario untouched


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_same_seed_same_draws(seed, tmp_path_factory):
    sc = load_scenario(_scenario(tmp_path_factory.mktemp("s")))
    ps = check_perturbations([parse_vary(KINDS), parse_vary(ACTUATORS)], OID1, sc)
    first, again = _draws(ps, sc, seed, 12), _draws(ps, sc, seed, 12)
    assert first == again
    other = _draws(ps, sc, seed + 1, 12)
    assert all(isinstance(f, (StuckFault, LossFault, DegradedFault)) for f in first + other)


def test_a_drawn_kind_takes_the_entrys_magnitude_and_drops_the_others(tmp_path):
    sc = load_scenario(_scenario(tmp_path, '[[faults]]\nkind = "degraded"\nactuator = "rudder"\nstart = 5.0\n'
                                           'efficiency = 0.3\n'))
    ps = check_perturbations([parse_vary("faults.0.kind=choice(degraded, loss)"),
                              parse_vary("faults.0.efficiency=uniform(-0.1, 0.1)")], OID1, sc)
    degraded = ps.apply(OID1, sc, [0.0, 0.05])
    assert degraded.faults[0] == DegradedFault(kind="degraded", actuator="rudder", start=5.0, efficiency=0.35)
    lost = ps.apply(OID1, sc, [1.0, 0.05])
    assert lost.faults[0] == LossFault(kind="loss", actuator="rudder", start=5.0)
    assert lost.values["faults.0.kind"] == "loss" and np.isnan(lost.values["faults.0.efficiency"])


def test_the_toml_form_is_the_short_form(tmp_path):
    path = tmp_path / "vary.toml"
    path.write_text('[[vary]]\nparameter = "faults.0.kind"\ndistribution = "choice"\n'
                    'options = ["stuck", "loss", "degraded(efficiency=0.4)"]\n')
    (from_file,) = load_vary_file(path)
    short = parse_vary(KINDS)
    assert from_file.options == short.options and from_file.label() == short.label() == KINDS


def test_a_monte_carlo_run_flies_the_drawn_kind_and_records_it(tmp_path):
    """A drawn loss of the port propeller on a 20 s run: its rpm runs down (a dead drive), and
    the row records the option drawn."""
    path = _scenario(tmp_path, '[[faults]]\nkind = "degraded"\nactuator = "propeller_port"\nstart = 5.0\n'
                               'efficiency = 0.5\n', duration=20.0)
    study = make_study(str(path), 4, ["faults.0.kind=choice(degraded, loss)"], ["msc"], 20.0)
    seeds = run_seeds(4, 12)
    picked = {}
    for run, seed in enumerate(seeds):
        rng = np.random.default_rng(int(seed))
        picked.setdefault(study.perturbations.apply(study.vehicle, study.scenario,
                                                    study.perturbations.draw(rng)).values["faults.0.kind"], run)
        if len(picked) == 2:
            break
    assert set(picked) == {"degraded", "loss"}
    for kind, run in picked.items():
        rows, _ = simulate_run(study, run, int(seeds[run]))
        assert rows[0]["vary.faults.0.kind"] == kind and rows[0]["status"] in ("ok", "saturated"), rows[0]


@pytest.mark.parametrize("spec, words", [
    ("faults.0.kind=choice(stuck, bias(bias=1.0))", ["faults.0.kind", "bias(bias=1.0)", "stuck, loss, degraded"]),
    ("faults.0.kind=choice(stuck, lost)", ["'lost'", "did you mean 'loss'", "stuck, loss, degraded, bias"]),
    ("faults.0.kind=choice(stuck, degraded)", ["'degraded'", "needs efficiency", "degraded(efficiency=...)"]),
    ("faults.0.kind=choice(stuck, loss(efficiency=0.2))", ["loss(efficiency=0.2)", "'efficiency'", "takes no value"]),
    ("faults.0.kind=choice(stuck, degraded(efficiency=1.5))", ["degraded(efficiency=1.5)", "efficiency", "less than 1"]),
    ("faults.0.kind=choice(stuck, degraded(efficiency=x))", ["efficiency = 'x'", "not a number"]),
    ("faults.0.kind=choice(stuck(position=2.0), loss)", ["stuck(position=2.0)", "outside the command range",
                                                         "bow_plane"]),
    ("faults.0.kind=choice(stuck)", ["faults.0.kind=choice(stuck)", "at least two options"]),
    ("faults.0.kind=choice(stuck, stuck)", ["repeat an option"]),
    ("faults.0.kind=choice(stuck, (loss))", ["'(loss)'", "NAME or NAME(KEY=NUMBER"]),
    ("faults.0.kind=uniform(0, 1)", ["faults.0.kind", "choice(A, B, ...)"]),
    ("faults.0.start=choice(10, 20)", ["faults.0.start", "normal or uniform"]),
    ("faults.0.actuator=choice(bow_plane, aft_plane)", ["'aft_plane'", "no actuator", "stern_plane, rudder"]),
    ("faults.0.channel=choice(z, theta)", ["faults.0.channel", "actuator 'bow_plane'", "faults.0.actuator"]),
    ("faults.1.kind=choice(stuck, loss)", ["faults.1.kind", "no fault 1"]),
])
def test_bad_choices_are_refused_with_the_key_value_and_what_is_allowed(tmp_path, spec, words):
    sc = load_scenario(_scenario(tmp_path))
    with pytest.raises(ConfigError) as err:
        check_perturbations([parse_vary(spec)], OID1, sc)
    msg = str(err.value)
    assert f"--vary '{spec}'" in msg
    for w in words:
        assert w in msg, (w, msg)


def test_two_faults_drawn_onto_one_actuator_at_once_are_refused(tmp_path):
    sc = load_scenario(_scenario(tmp_path, STUCK_BOW + '[[faults]]\nkind = "loss"\nactuator = "rudder"\nstart = 20.0\n'))
    with pytest.raises(ConfigError, match="both act on 'bow_plane'.*overlap"):
        check_perturbations([parse_vary("faults.1.actuator=choice(rudder, bow_plane)")], OID1, sc)
    check_perturbations([parse_vary("faults.1.actuator=choice(rudder, stern_plane)")], OID1, sc)


def test_a_bad_choice_is_refused_by_the_cli_before_any_run(tmp_path):
    out = tmp_path / "never"
    res = CliRunner().invoke(main, ["montecarlo", str(_scenario(tmp_path)), "--runs", "2", "--workers", "0",
                                    "--vary", "faults.0.kind=choice(stuck, jammed)", "--out", str(out)])
    assert res.exit_code == 2, res.output
    assert "faults.0.kind" in res.output and "'jammed'" in res.output and "stuck, loss, degraded" in res.output
    assert not out.exists()
