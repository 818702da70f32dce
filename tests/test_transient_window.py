"""The after-transient window cannot be empty: every command that reports metrics takes
--transient (or transient_s in a file), defaults to 40 s or half a shorter run, and refuses a
window with no sample (transient_s >= t_end), NaN, a negative or a string in one line before
any work; `compute_metrics(result)` uses the config's window."""
from __future__ import annotations

import math

import numpy as np
import pytest

from ismc import cli
from ismc.errors import ParameterError
from ismc.experiments.experiment import load_experiment
from ismc.experiments.scenarios import paper_experiment
from ismc.simulation.metrics import METRIC_NAMES, check_window, compute_metrics, default_transient
from ismc.simulation.simulate import simulate


def test_the_default_window_is_40_s_or_half_a_shorter_run():
    assert default_transient(80.0) == 40.0 and default_transient(40.5) == 40.0
    assert default_transient(40.0) == 20.0 and default_transient(10.0) == 5.0


@pytest.fixture(scope="module")
def short_run():
    return simulate(paper_experiment("pid", "koala-lab", t_end=4.0, transient_s=2.0))


def test_compute_metrics_uses_the_configs_window_and_checks_one_given(short_run):
    r = short_run
    m = compute_metrics(r)
    assert m["transient_s"] == 2.0
    assert [m[k] for k in METRIC_NAMES] == pytest.approx([r.kernel_metrics[k] for k in METRIC_NAMES], nan_ok=True)
    # a window from t = 0 is the whole run
    whole = compute_metrics(r, transient_s=0.0)
    assert whole["max_error_after_transient_m"] == whole["max_error_m"]
    # by hand: the max of |e_k| over the samples t_k >= 3 s
    e = np.hypot(r.error[:, 0], r.error[:, 1])
    assert compute_metrics(r, transient_s=3.0)["max_error_after_transient_m"] == e[r.t >= 3.0].max()
    for bad, match in [(math.nan, r"transient_s must be in \[0, inf\) \[s\], got nan"),
                       (-1.0, r"transient_s must be in \[0, inf\) \[s\], got -1"),
                       ("1", r"transient_s must be a number in \[0, inf\) \[s\], got '1'"),
                       (True, r"got True"),
                       (4.0, r"transient_s 4 s must be < t_end 4 s: the after-transient window t >= 4 s "
                             r"would hold no sample")]:
        with pytest.raises(ParameterError, match=match) as info:
            compute_metrics(r, transient_s=bad)
        assert "\n" not in str(info.value)


def test_simulate_reports_a_window_on_a_short_run(short_run, capsys):
    assert cli.main(["simulate", "--controller", "pid", "--t-end", "4"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("feasibility of eight over 4 s: ")  # the reference's line, then the run's
    assert out.splitlines()[1] == "pid on eight, scenario koala-lab, 4 s, Ts = 0.05 s: ok"  # koala-lab: the default
    row = next(line for line in out.splitlines() if line.startswith("max |e| t>=2s [cm]"))
    want = 100 * short_run.kernel_metrics["max_error_after_transient_m"]   # the same run, window 2 s
    assert row.split()[-1] == f"{want:.2f}" and "n/a" not in out.split("saturated")[0]
    assert cli.main(["simulate", "--controller", "pid", "--t-end", "4", "--transient", "3"]) == 0
    row = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("max |e| t>=3s [cm]"))
    assert row.split()[-1] == f"{100 * compute_metrics(short_run, transient_s=3.0)['max_error_after_transient_m']:.2f}"


@pytest.mark.parametrize("argv, match", [
    (["simulate", "--t-end", "10", "--transient", "10"], "ismc simulate: error: --transient 10 s must be < --t-end 10 s"),
    (["simulate", "--transient", "90"], "--transient 90 s must be < --t-end 80 s"),
    (["simulate", "--transient", "nan"], "argument --transient: must be in (0, inf), got nan"),
    (["simulate", "--transient", "-1"], "argument --transient: must be in (0, inf), got -1"),
    (["simulate", "--transient", "abc"], "argument --transient: must be a number in (0, inf), got 'abc'"),
    (["batch", "--controller", "pid", "--runs", "2", "--t-end", "2", "--transient", "3", "--out", "OUT"],
     "ismc batch: error: --transient 3 s must be < --t-end 2 s"),
    (["batch", "--controller", "pid", "--runs", "2", "--transient", "nan", "--out", "OUT"],
     "ismc batch: error: --transient must be in (0, inf) [s], got nan"),
    (["reproduce", "--transient", "80", "--out", "OUT"], "ismc reproduce: error: --transient 80 s must be < --t-end 80 s"),
    (["reproduce", "--t-end", "10", "--transient", "12", "--out", "OUT"], "--transient 12 s must be < --t-end 10 s"),
    (["compare", "--t-end", "4", "--transient", "5", "--out", "OUT"], "ismc compare: error: --transient 5 s must be < --t-end 4 s"),
])
def test_an_empty_window_is_refused_in_one_line_before_any_work(argv, match, tmp_path, capsys):
    out = tmp_path / "out"
    argv = [str(out) if a == "OUT" else a for a in argv]
    with pytest.raises(SystemExit) as info:
        code = cli.main(argv)
        raise SystemExit(code)
    err = capsys.readouterr().err.strip()
    assert info.value.code == 2 and len(err.splitlines()) == 1 and match in err, err
    assert not out.exists()


@pytest.mark.parametrize("body, line, match", [
    ('kind = "simulate"\nout = "x"\n[config]\nt_end = 4.0\ntransient_s = 5.0\n', 5,
     "config.transient_s 5 s must be < t_end 4 s"),
    ('kind = "reproduce"\nout = "x"\n[reproduce]\nt_end = 10.0\ntransient_s = 20.0\n', 5,
     "transient_s 20 s must be < t_end 10 s"),
    ('kind = "compare"\nout = "x"\n[compare]\nt_end = 4.0\ntransient_s = 5.0\n', 5,
     "transient_s 5 s must be < t_end 4 s"),
])
def test_an_experiment_file_with_an_empty_window_is_refused_at_its_line(body, line, match, tmp_path):
    f = tmp_path / "e.toml"
    f.write_text(body)
    with pytest.raises(ParameterError) as info:
        load_experiment(f)
    assert str(info.value).startswith(f"{f}:{line}: ") and match in str(info.value), str(info.value)


def test_an_experiment_file_without_a_window_gets_the_default(tmp_path):
    f = tmp_path / "e.toml"
    f.write_text('kind = "simulate"\nout = "x"\n[config]\nt_end = 4.0\n')
    exp = load_experiment(f)
    assert exp.config.transient_s == 2.0 and exp.data["config"]["transient_s"] == 2.0  # stored: reruns the same
    f.write_text('kind = "simulate"\nout = "x"\n')
    assert load_experiment(f).config.transient_s == 40.0   # the paper's 80 s keep their 40 s
    assert check_window(1.5, 4.0) == 1.5
