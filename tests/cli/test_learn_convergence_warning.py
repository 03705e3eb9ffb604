"""`learn` says when its chains have not converged: in the summary and in the model's metadata."""

from __future__ import annotations


import numpy as np

from pctl_varpomdp.examples import driving
from pctl_varpomdp.learning import diagnostics
from pctl_varpomdp.model.io import load_model


def _learn(run_cli, tmp_path, iterations):
    sc = driving.default_scenario()
    demos = driving.simulate(sc, (120, 120), rng=np.random.default_rng(3))
    paths = [str(p) for p in driving.write_demonstrations(demos, tmp_path, sc)]
    out = tmp_path / "m.json"
    cmd = ["learn", *paths, "--order", "1", "--out", str(out),
           "--iterations", str(iterations), "--chains", "2", "--seed", "1", "--action-column", "action"]
    proc = run_cli(*cmd)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout, load_model(out).metadata["diagnostics"]


def test_short_run_warns_and_never_prints_nan(run_cli, tmp_path):
    out, diag = _learn(run_cli, tmp_path, 20)
    assert "nan" not in out.lower()
    assert diag["warnings"] and all(f"warning: {w}" in out for w in diag["warnings"])
    assert any("effective sample size of log_prob" in w or "R-hat of log_prob" in w for w in diag["warnings"])
    assert diag["thresholds"] == {"rhat_max": 1.1, "ess_min": 50.0, "disagree_max": 0.05}
    # the chains' segmentations are compared too, in the summary and the metadata
    agree = diag["agreement"]
    assert set(diag["rhat"]) == {"log_prob", "num_modes", "hamming"}
    assert f"chains disagree on {agree['disagreeing_rows']} of" in out
    assert agree["hamming_between_chains"][0][0] == 0.0 and agree["reference_chain"] in (0, 1)
    best = diag["chains_log_prob"]["best"]
    assert len(best) == 2 and best[agree["reference_chain"]] == max(best)
    runs = [b - a for series in agree["disagreeing_runs"] for a, b in series]
    assert sum(runs) == agree["disagreeing_rows"] and all(n > 0 for n in runs)


def test_too_few_draws_say_why_the_diagnostics_are_undefined(run_cli, tmp_path):
    out, diag = _learn(run_cli, tmp_path, 4)
    assert "nan" not in out.lower()
    assert diag["rhat"]["log_prob"] is None and diag["ess"]["log_prob"] is None
    assert "post-burn-in draws per chain" in diag["undefined"]["log_prob"]
    assert "undefined: only 2 post-burn-in draws" in out and diag["warnings"]


def test_check_convergence_thresholds():
    rng = np.random.default_rng(0)
    good = diagnostics.check_convergence(rng.standard_normal((2, 400)))
    assert good.warnings == () and good.rhat < 1.1 and good.ess > 50
    apart = diagnostics.check_convergence(rng.standard_normal((2, 400)) + np.array([[0.0], [5.0]]))
    assert any("R-hat of log_prob" in w for w in apart.warnings)
    sticky = diagnostics.check_convergence(np.cumsum(rng.standard_normal((2, 400)), axis=1))   # random walks
    assert any("effective sample size" in w for w in sticky.warnings)
    stopped = np.full((2, 10), np.nan)
    stopped[:, :8] = rng.standard_normal((2, 8))
    c = diagnostics.check_convergence(stopped)
    assert c.draws == 8 and c.rhat is not None
