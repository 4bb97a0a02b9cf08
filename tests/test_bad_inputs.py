"""Bad input anywhere (arguments, scenario files, suite configs, states, output locations)
ends in exactly one line naming the field and the value, exit status 2, no traceback, and
nothing written: every check comes before any work."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RUN = ("run", "--solver", "pmp", "--policy", "logistic", "--beta", "1", "--out", "OUT")
BARE = ("run", "--solver", "pmp", "--out", "OUT")  # the weights and their options to add
QUICK = ("suite", "--config", "quick")

FILES = {
    "horizon0.toml": "horizon = 0\n",
    "horizon2000.toml": "horizon = 2000\n",
    "horizn.toml": "horizn = 20\n",
    "iz.toml": "[vehicle]\nI_Z = 13\n",
    "mass_key.toml": "[vehicle]\nmass = 100\n",
    "afile": "not a folder\n",
    "bounds.toml": "[bounds]\nlower = [0, -1, -1, 0]\nupper = [0, 1, 1, 2]\n",
    "q1.toml": "[cost_weights]\nQ1 = [1, 2]\n",
    "key.toml": "colour = 1\n",
    "broken.toml": "horizon = = 3\n",
    "negative_r.toml": "[cost_weights]\nR1 = [1, 1, 1, -1]\n",
    "nan_state.toml": "initial_state = [nan, 0, 0, 0, 0, 0, 0]\n",
    "mass.toml": 'base = "paper"\n[vehicle]\nm = "heavy"\n',
    "dt.toml": "dt = 0\n",
    "deadline.toml": "deadline_ms = -1\n",
    "suite_deadline.toml": 'solvers = ["pmp"]\nscenarios = ["paper"]\npolicies = [{kind = "fixed", alpha = 0.5}]\ndeadline_ms = "soon"\n',
    "suite_missing_solvers.toml": 'scenarios = ["paper"]\npolicies = [{kind = "fixed", alpha = 0.5}]\n',
    "suite_key.toml": 'solvers = ["pmp"]\nscenarios = ["paper"]\npolicies = [{kind = "fixed", alpha = 0.5}]\nfoo = 1\n',
    "suite_option.toml": 'solvers = ["pmp[speed=fast]"]\nscenarios = ["paper"]\npolicies = [{kind = "fixed", alpha = 0.5}]\n',
    "suite_weight.toml": 'solvers = ["pmp"]\nscenarios = ["paper"]\npolicies = [{kind = "pareto"}]\n',
    "suite_alpha.toml": 'solvers = ["pmp"]\nscenarios = ["paper"]\npolicies = [{kind = "fixed", alpha = 2.0}]\n',
    "suite_only.toml": 'solvers = ["pmp"]\nscenarios = ["paper"]\npolicies = [{kind = "lexicographic", solvers = ["sqp"]}]\n',
    "suite_old_key.toml": 'solvers = ["pmp"]\nscenarios = ["paper"]\nweights = [{kind = "logistic", beta = 1.0}]\n',
    "suite_policy.toml": 'solvers = ["pmp"]\nscenarios = ["paper"]\npolicies = [{kind = "pareto"}]\n',
    "suite_slack.toml": 'solvers = ["pmp"]\nscenarios = ["paper"]\npolicies = [{kind = "stabilizing", beta = 10.0, slack = -0.1}]\n',
    "suite_daqpp.toml": 'solvers = ["pmp", "sqp[qp=daqpp]"]\nscenarios = ["paper"]\npolicies = [{kind = "logistic", beta = 1.0}]\n',
    "suite_type.toml": 'solvers = ["pmp[max_iter=many]"]\nscenarios = ["paper"]\npolicies = [{kind = "logistic", beta = 1.0}]\n',
    "suite_literal.toml": 'solvers = ["pmp[linear_solver=lu]"]\nscenarios = ["paper"]\npolicies = [{kind = "logistic", beta = 1.0}]\n',
    "suite_no_alpha.toml": 'solvers = ["pmp"]\nscenarios = ["paper"]\npolicies = [{kind = "fixed"}]\n',
    "suite_alpha_logistic.toml": 'solvers = ["pmp"]\nscenarios = ["paper"]\npolicies = [{kind = "logistic", beta = 1.0, alpha = 0.5}]\n',
    "suite_twice.toml": 'solvers = ["pmp"]\nscenarios = ["paper"]\npolicies = [{kind = "logistic", beta = 1.0}, {kind = "logistic", beta = 1.0}]\n',
    "suite_aplha.toml": 'solvers = ["pmp"]\nscenarios = ["paper"]\npolicies = [{kind = "fixed", aplha = 0.5}]\n',
    "suite_solver_key.toml": 'solver = ["pmp"]\nscenarios = ["paper"]\npolicies = [{kind = "fixed", alpha = 0.5}]\n',
    "suite_two_mistakes.toml": 'solvers = ["pmpx", "sqp"]\nscenarios = ["paper", "nope"]\n'
                               'policies = [{kind = "fixed", alpha = 0.5}]\n',
    "suite_unknown_and_more.toml": 'colour = "red"\nsolvers = ["pmpx"]\nscenarios = ["nope"]\n'
                                   'policies = [{kind = "fixed", alpha = 1.5}]\n',
    "suite_two_policies.toml": 'solvers = ["pmp"]\nscenarios = ["paper"]\npolicies = [{kind = '
                               '"logistc", beta = 1.0}, {kind = "fixed", alpha = 1.5}]\n',
    "suite_seeds.toml": 'solvers = ["pmp"]\nscenarios = ["paper"]\nseeds = [0, 0]\npolicies = [{kind = "fixed", alpha = 0.5}]\n',
    "suite_scenario.toml": 'solvers = ["pmp"]\nscenarios = ["horizn.toml"]\npolicies = [{kind = "fixed", alpha = 0.5}]\n',
    "named_paper.toml": 'name = "paper"\n',
    "suite_missing_scenario.toml": 'solvers = ["pmp"]\nscenarios = ["nowhere.toml"]\npolicies = [{kind = "fixed", alpha = 0.5}]\n',
    "suite_same_name.toml": 'solvers = ["pmp"]\nscenarios = ["paper", "named_paper.toml"]\npolicies = [{kind = "fixed", alpha = 0.5}]\n',
    "spline_bad.toml": '[path]\nkind = "spline"\nwaypoints = [[0, 0], [1, 1]]\n',
    "plant_bad.toml": '[plant]\ncurrent = [0.1, 0.2, 0.3]\n',
    "damping.toml": "[vehicle]\nD_u = -100\n",
    "negative_mass.toml": "[vehicle]\nm = -5\n",
    "added_mass.toml": "[vehicle]\nY_vdot = 600\n",
    "plant_damping.toml": 'base = "mismatch+20"\n[plant_vehicle]\nN_r = -3.5\n',
    "plant_inertia.toml": "[vehicle]\nI_z = 0\n",
    "inf_mass.toml": "[vehicle]\nm = inf\n",
    "matrix_m.toml": '[vehicle]\nbase = "supply"\nM = [[1, 0, 0], [0, 1, 2], [0, 2, 1]]\n',
    "matrix_m_asym.toml": '[vehicle]\nbase = "supply"\nM = [[1, 0, 0], [0, 1, 0.5], [0, 0, 1]]\n',
    "matrix_d.toml": '[vehicle]\nbase = "supply"\nD_linear = [[1, 0, 0], [0, 1, 9], [0, -9, -1]]\n',
    "matrix_quad.toml": '[vehicle]\nbase = "supply"\nD_quadratic = [[-1, 0, 0], [0, 0, 0], [0, 0, 0]]\n',
    "matrix_b.toml": '[plant_vehicle]\nbase = "supply"\nB = [[1, 0, 0], [0, 1, 0], [0, 0, 0]]\n',
    "bounds_short.toml": '[bounds]\nlower = [-2000, -2000, -900]\n',
    "matrix_shape.toml": '[vehicle]\nbase = "supply"\nB = [[1, 0, 0], [0, 1, 0]]\n',
    "matrix_nan.toml": '[vehicle]\nbase = "supply"\nD_cubic = [[0, 0, 0], [0, nan, 0], [0, 0, 0]]\n',
    "matrix_units.toml": '[vehicle]\nmodel = "matrix"\nM = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n'
                         'D_linear = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\nB = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n'
                         'inputs = ["a", "b", "c"]\n',
    "states_short.json": '{"states": [[0, 0, 0, 0, 0, 0]]}',
    "states_nan.json": '{"states": [[NaN, 0, 0, 0, 0, 0, 0]]}',
    "states_text.json": "states: 1",
    "states_ok.json": '{"states": [[0.5, 0, 0, 0, 0, 0, 0]]}',
}  # fmt: skip

CASES = [
    ((*RUN[:2], "pmq", *RUN[3:]), "error: --solver: unknown solver 'pmq' (known: ipopt, pmp, "),
    ((*BARE, "--alpha", "1.5", "--policy", "fixed"), "error: --alpha: must be in (0, 1), got 1.5"),
    ((*BARE, "--policy", "fixed", "--alpha", "0"), "error: --alpha: must be in (0, 1), got 0.0"),
    ((*RUN, "--beta", "-1"), "error: --beta: must be a positive finite number, got -1.0"),
    ((*RUN, "--beta", "inf"), "error: --beta: expected a finite number, got 'inf'"),
    ((*RUN, "--steps", "0"), "error: --steps: expected an integer >= 1, got '0'"),
    ((*RUN, "--steps", "ten"), "error: --steps: expected an integer, got 'ten'"),
    ((*RUN, "--deadline", "-5"), "error: --deadline: must be a positive number of ms, got -5"),
    ((*RUN, "--deadline", "0"), "error: --deadline: must be a positive number of ms, got 0"),
    ((*RUN, "--deadline", "soon"), "error: --deadline: expected a number, got 'soon'"),
    ((*RUN, "--scenario", "deadline.toml"), "error: deadline_ms: must be a positive number of ms, got -1"),
    (("suite", "--config", "suite_deadline.toml", "--out", "OUT"),
     "error: --config: deadline_ms: expected a number of ms, got 'soon'"),
    ((*RUN, "--scenario", "papr"), "error: --scenario: unknown name 'papr' (known: paper, paper-ff, "),
    (("run", "--solver", "pmp", "--qp-solver", "osqp", "--policy", "fixed", "--out", "OUT"),
     "error: --qp-solver: solver 'pmp' solves no QP subproblem"),
    (("run", "--solver", "sqp", "--qp-solver", "nope", "--policy", "fixed", "--out", "OUT"),
     "error: --qp-solver: unknown or not installed 'nope' (available: osqp, daqp-condensed, "),
    ((*RUN, "--scenario", "circle"), "error: --scenario: unknown name 'circle' (known: paper, "
     "paper-ff, line, circle-centre, figure-eight, spline, current, turning-current, "
     "current-ofs, turning-current-ofs, mismatch+20, mismatch-20, noise, thrust-500N, vehicle-falcon, vehicle-supply, vehicle-otter, or a .toml file); did you mean "
     "'circle-centre'?"),
    ((*RUN, "--scenario", "spline_bad.toml"), "error: path.waypoints: need at least 3 [x, y] pairs"),
    ((*RUN, "--scenario", "plant_bad.toml"), "error: plant.current: expected 2 entries, got 3"),
    ((*RUN, "--scenario", "nowhere.toml"), "error: --scenario: file not found: nowhere.toml"),
    ((*RUN, "--scenario", "horizon0.toml"), "error: horizon: must be an integer >= 1, got 0"),
    ((*RUN, "--scenario", "bounds.toml"), "error: bounds: lower[0] = 0.0 must be below upper[0] = 0.0"),
    ((*RUN, "--scenario", "q1.toml"), "error: cost_weights.Q1: expected 7 entries, got 2"),
    ((*RUN, "--scenario", "key.toml"), "error: colour: unknown key in key.toml"),
    ((*RUN, "--scenario", "broken.toml"), "error: --scenario: broken.toml is not valid TOML: "),
    ((*RUN, "--scenario", "negative_r.toml"), "error: cost_weights.R1[3]: must be >= 0, got -1.0"),
    ((*RUN, "--scenario", "nan_state.toml"), "error: initial_state[0]: must be finite, got nan"),
    ((*RUN, "--scenario", "mass.toml"), "error: vehicle.m: expected a number, got 'heavy'"),
    # coefficients outside their physical range, in the model's and in the plant's table
    ((*RUN, "--scenario", "damping.toml"), "error: vehicle.D_u: must be >= 0 (N s^2/m^2), got -100"),
    ((*RUN, "--scenario", "negative_mass.toml"), "error: vehicle.m: must be > 0 (kg), got -5"),
    ((*RUN, "--scenario", "added_mass.toml"),
     "error: vehicle.Y_vdot: M_y = m - Y_vdot must be > 0 (kg), got 116.0 - 600 = -484"),
    ((*RUN, "--scenario", "plant_damping.toml"),
     "error: plant_vehicle.N_r: must be >= 0 (N m s/rad), got -3.5"),
    ((*RUN, "--scenario", "plant_inertia.toml"), "error: vehicle.I_z: must be > 0 (kg m^2), got 0"),
    ((*RUN, "--scenario", "inf_mass.toml"), "error: vehicle.m: must be finite, got inf"),
    (("scenario", "damping.toml"), "error: vehicle.D_u: must be >= 0 (N s^2/m^2), got -100"),
    # a matrix vehicle's refusals (docs/scenarios.md, [vehicle])
    (("scenario", "matrix_m.toml"), "error: vehicle.M: must be positive definite (smallest eigenvalue -1)"),
    (("scenario", "matrix_m_asym.toml"), "error: vehicle.M: must be symmetric (M[i][j] = M[j][i])"),
    ((*RUN, "--scenario", "matrix_d.toml"), "error: vehicle.D_linear: adds energy: the symmetric part"),
    (("scenario", "matrix_quad.toml"), "error: vehicle.D_quadratic[0][0]: adds energy: a diagonal entry must be >= 0, got -1.0"),
    (("scenario", "matrix_b.toml"), "error: plant_vehicle.B: must be of full column rank (singular values 1, 1, 0)"),
    (("scenario", "bounds_short.toml"), "error: bounds: lower has 3 entries and upper 4: both need one per input (the vehicle's inputs and v_s)"),
    (("scenario", "matrix_shape.toml"), "error: vehicle.B: expected a 3 x k matrix"),
    (("scenario", "matrix_nan.toml"), "error: vehicle.D_cubic[1][1]: must be finite, got nan"),
    (("scenario", "matrix_units.toml"), 'error: vehicle.units: required for model = "matrix"'),
    (("suite", "--config", "quik", "--out", "OUT"), "error: --config: unknown name 'quik' (known: "
     "default, parity, quick, realtime, robustness, scenarios, speed, vehicles, or a .toml "
     "file); did you mean 'quick'?"),
    (("compile-ahead", "--config", "robustnes"), "error: --config: unknown name 'robustnes' (known: "),
    (("solvers", "ipopt", "sqpp"), "error: solver: unknown solver 'sqpp' (known: ipopt, "),
    ((*QUICK, "--scheduler", "tcp://127.0.0.1:1", "--tls-dir", "empty_dir", "--out", "OUT"),
     "error: --tls-dir: applies only with --scheduler tls://HOST:PORT"),
    ((*QUICK, "--scheduler", "tls://127.0.0.1:1", "--tls-dir", "empty_dir", "--out", "OUT"),
     "error: --tls-dir: empty_dir/ca.pem not found (a folder written by `python -m benchmarks tls-certs`)"),
    ((*QUICK, "--scheduler", "tls://127.0.0.1:1", "--out", "OUT"),
     "error: --scheduler: tls://127.0.0.1:1 takes only clients with a certificate of its CA: give --tls-dir"),
    (("tls-certs", "--out", "afile"), "error: --out: afile is a file, not a folder"),
    (("tls-certs", "--out", "OUT", "--days", "0"), "error: --days: expected an integer >= 1, got '0'"),
    ((*RUN, "--scenario", "dt.toml"), "error: dt: must be a positive finite number, got 0"),
    (("run", "--solver", "pmp", "--policy", "often", "--out", "OUT"),
     "error: --policy: invalid choice: 'often'"),
    (("solve", "--solver", "pmp", "--alpha", "0.5", "--states", "states_short.json", "--out", "o.json"),
     "error: states[0]: expected a list of 7 numbers, got [0, 0, 0, 0, 0, 0]"),
    (("solve", "--solver", "pmp", "--alpha", "0.5", "--states", "states_nan.json", "--out", "o.json"),
     "error: states[0]: must be finite, got [nan, 0, 0, 0, 0, 0, 0]"),
    (("solve", "--solver", "pmp", "--alpha", "0.5", "--states", "states_text.json", "--out", "o.json"),
     "error: --states: states_text.json is not valid JSON: "),
    (("solve", "--solver", "pmp", "--alpha", "-0.5", "--states", "states_text.json", "--out", "o.json"),
     "error: --alpha: must be in (0, 1), got -0.5"),
    (("suite", "--config", "absent.toml", "--out", "OUT"), "error: --config: file not found: absent.toml"),
    (("suite", "--config", "suite_missing_solvers.toml", "--out", "OUT"),
     "error: --config: solvers must be a non-empty list"),
    (("suite", "--config", "suite_key.toml", "--out", "OUT"), "error: --config: foo: unknown key (known: "),
    (("suite", "--config", "suite_option.toml", "--out", "OUT"),
     "error: --config: solvers: 'pmp[speed=fast]': unknown option 'speed' for solver 'pmp' (known: "),
    (("suite", "--config", "suite_weight.toml", "--out", "OUT"),
     "error: --config: policies[0] needs kind = one of fixed, logistic, stabilizing, lexicographic"),
    (("suite", "--config", "suite_only.toml", "--out", "OUT"),
     "error: --config: policies[0].solvers: 'sqp' is not in solvers"),
    (("suite", "--config", "suite_old_key.toml", "--out", "OUT"),
     "error: --config: 2 problems: weights: unknown key (known: deadline_ms, initial_heading, "
     "initial_offset_m, memory_limit_mb, policies, run_timeout_s, scenarios, seeds, solvers, "
     "steps, vehicles); renamed policies; policies must be a non-empty list"),
    (("suite", "--config", "suite_policy.toml", "--out", "OUT"),
     "error: --config: policies[0] needs kind = one of fixed, logistic, stabilizing, lexicographic"),
    (("suite", "--config", "suite_slack.toml", "--out", "OUT"),
     "error: --config: policies[0].slack: must be in [0, 1), got -0.1"),
    (("pareto", "--state", "1,2,3", "--out", "OUT"),
     "error: --state: expected 7 finite numbers, got '1,2,3'"),
    (("pareto", "--state", "a,b", "--out", "OUT"),
     "error: --state: expected 7 comma-separated numbers, got 'a,b'"),
    (("pareto", "--run", "nowhere", "--out", "OUT"),
     "error: --run: nowhere/steps.csv not found (a folder written by `run`)"),
    (("pareto", "--solvers", "ipopt,nope", "--out", "OUT"), "error: --solvers: unknown solver 'nope'"),
    (("pareto", "--points", "1", "--out", "OUT"), "error: --points: need at least 2, got 1"),
    ((*BARE, "--policy", "lexicographic", "--eps", "-1"),
     "error: --eps: must be a finite number > 0, got -1.0"),
    (("suite", "--config", "suite_alpha.toml", "--out", "OUT"),
     "error: --config: policies[0].alpha: must be in (0, 1), got 2.0"),
    (("suite", "--config", "quick", "--workers", "0", "--out", "OUT"),
     "error: --workers: expected an integer >= 1, got '0'"),
    (("report", "empty_dir"), "error: empty_dir: no results to report (run the suite first"),
    (("perf-check", "--solvers", "pmp,nope"), "error: --solvers: unknown solver 'nope'"),
    (("perf-check", "--calibration-scale", "-1"), "error: --calibration-scale: must be positive, got -1.0"),
    (("frobnicate",), "error: command: invalid choice: 'frobnicate'"),
    # options that do not apply to the weight policy, or that it needs
    ((*BARE, "--policy", "fixed"), "error: --alpha: required with --policy fixed (the fixed weight on J1, in (0, 1))"),
    ((*BARE, "--policy", "fixed", "--alpha", "0.5", "--beta", "10"),
     "error: --beta: does not apply to --policy fixed (it takes --alpha)"),
    ((*BARE, "--policy", "logistic"), "error: --beta: required with --policy logistic"),
    ((*RUN, "--alpha", "0.5"), "error: --alpha: does not apply to --policy logistic (it takes --beta)"),
    ((*BARE, "--policy", "stabilizing", "--beta", "10", "--eps", "0.1"),
     "error: --eps: does not apply to --policy stabilizing (it takes --beta, --slack)"),
    ((*BARE, "--policy", "lexicographic", "--slack", "0.1"),
     "error: --slack: does not apply to --policy lexicographic (it takes --eps)"),
    ((*BARE, "--policy", "stabilizing"), "error: --beta: required with --policy stabilizing"),
    (("pareto", "--state", "0.5,0,0,0,0,0,0", "--step", "3", "--out", "OUT"),
     "error: --step: applies only with --run DIR"),
    (("suite", "--config", "quick", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1", "--out", "OUT"),
     "error: --scheduler: not allowed with argument --workers"),
    (("perf-check", "--reason", "faster"), "error: --reason: applies only with --update-baseline"),
    # output locations: a file, a path under a file, a folder that cannot be written
    ((*RUN[:-1], "afile"), "error: --out: afile is a file, not a folder"),
    ((*RUN[:-1], "afile/sub"), "error: --out: cannot create afile/sub: afile is a file, not a folder"),
    ((*RUN[:-1], "/sys/mompc-bench-out"), "error: --out: cannot create /sys/mompc-bench-out in /sys ("),
    ((*QUICK, "--out", "afile"), "error: --out: afile is a file, not a folder"),
    ((*QUICK, "--out", "afile/results"), "error: --out: cannot create afile/results: afile is a file"),
    ((*QUICK, "--out", "/sys/mompc-bench-out"), "error: --out: cannot create /sys/mompc-bench-out in /sys ("),
    (("solve", "--solver", "pmp", "--alpha", "0.5", "--states", "states_ok.json", "--out", "empty_dir"),
     "error: --out: empty_dir is a folder, not a file"),
    (("solve", "--solver", "pmp", "--alpha", "0.5", "--states", "states_ok.json", "--out", "afile/o.json"),
     "error: --out: afile is a file, not a folder"),
    (("pareto", "--out", "afile"), "error: --out: afile is a file, not a folder"),
    (("limit", "--scenarios", "paper", "--out", "afile/sub"), "error: --out: cannot create afile/sub: afile is a file"),
    (("horizon", "--out", "afile"), "error: --out: afile is a file, not a folder"),
    (("perf-check", "--out", "afile"), "error: --out: afile is a file, not a folder"),
    (("report", "afile"), "error: report: afile is not a folder"),
    # a suite config is validated whole before the first run
    (("suite", "--config", "suite_daqpp.toml", "--out", "OUT"),
     "error: --config: solvers: 'sqp[qp=daqpp]': qp_solver: unknown or not installed 'daqpp' (available: osqp, "),
    (("suite", "--config", "suite_type.toml", "--out", "OUT"),
     "error: --config: solvers: 'pmp[max_iter=many]': option max_iter of solver 'pmp': expected int, got 'many'"),
    (("suite", "--config", "suite_literal.toml", "--out", "OUT"),
     "error: --config: solvers: 'pmp[linear_solver=lu]': option linear_solver of solver 'pmp': expected one of riccati, dense, got 'lu'"),
    (("suite", "--config", "suite_no_alpha.toml", "--out", "OUT"),
     "error: --config: policies[0].alpha: required with kind fixed"),
    (("suite", "--config", "suite_alpha_logistic.toml", "--out", "OUT"),
     "error: --config: policies[0].alpha: does not apply to kind logistic (it takes beta)"),
    (("suite", "--config", "suite_twice.toml", "--out", "OUT"),
     "error: --config: two runs would be 'pmp/logistic(beta=1)/paper': an entry is repeated"),
    (("suite", "--config", "suite_same_name.toml", "--out", "OUT"),
     "error: --config: two runs would be 'pmp/fixed(alpha=0.5)/paper': scenarios 'paper' and 'named_paper.toml' are both named 'paper'"),
    (("suite", "--config", "suite_seeds.toml", "--out", "OUT"), "error: --config: seeds: repeated seed in [0, 0]"),
    (("suite", "--config", "suite_scenario.toml", "--out", "OUT"),
     "error: --config: scenarios: horizn: unknown key in horizn.toml"),
    (("suite", "--config", "suite_missing_scenario.toml", "--out", "OUT"),
     "error: --config: scenario file nowhere.toml not found next to the config ("),
    (("run", "--solver", "pmp[max_iter=0.5]", "--policy", "logistic", "--beta", "1", "--out", "OUT"),
     "error: --solver: 'pmp[max_iter=0.5]': option max_iter of solver 'pmp': expected int, got 0.5"),
    # unknown keys suggest the closest valid one
    (("suite", "--config", "suite_aplha.toml", "--out", "OUT"),
     "error: --config: policies[0].aplha: unknown key (known: alpha, beta, eps, kind, slack, solvers); did you mean 'alpha'?"),
    (("suite", "--config", "suite_solver_key.toml", "--out", "OUT"),
     "error: --config: 2 problems: solver: unknown key (known: "),
    (("suite", "--config", "suite_two_mistakes.toml", "--out", "OUT"),
     "error: --config: 2 problems: solvers: unknown solver 'pmpx' (known: "),
    # an unknown key does not hide the other problems
    (("suite", "--config", "suite_unknown_and_more.toml", "--out", "OUT"),
     "error: --config: 4 problems: colour: unknown key (known: "),
    (("suite", "--config", "suite_two_policies.toml", "--out", "OUT"),
     "error: --config: 2 problems: policies[0] needs kind = one of fixed, logistic, stabilizing, "
     "lexicographic, got 'logistc'; did you mean 'logistic'?; policies[1].alpha: must be in "
     "(0, 1), got 1.5"),
    ((*RUN, "--scenario", "horizn.toml"), "error: horizn: unknown key in horizn.toml (known: "),
    ((*RUN, "--scenario", "iz.toml"), "error: vehicle.I_Z: unknown key (known: "),
    ((*RUN, "--scenario", "mass_key.toml"), "error: vehicle.mass: unknown key (known: "),
    # absurd horizons
    ((*RUN, "--scenario", "horizon2000.toml"), "error: horizon: at most 400 stages, got 2000"),
    (("horizon", "--horizons", "10,2000", "--out", "OUT"), "error: --horizons: at most 400 stages, got 2000"),
    (("horizon", "--horizons", "ten", "--out", "OUT"), "error: --horizons: expected comma-separated integers, got 'ten'"),
    # the scenario command
    (("scenario", "papr"), "error: scenario: unknown name 'papr' (known: paper, paper-ff, "),
    # a misspelt choice: the choices and the closest (the policy, a study, a command)
    ((*BARE, "--policy", "logistc"), "error: --policy: invalid choice: 'logistc' (choose from "
     "fixed, logistic, stabilizing, lexicographic); did you mean 'logistic'?"),
    (("bench", "--only", "horizn", "--out", "OUT"), "error: --only: unknown study horizn; "),
    (("solver", "ipopt"), "error: command: invalid choice: 'solver' (choose from run, "),
    (("scenario", "horizn.toml"), "error: horizn: unknown key in horizn.toml"),
]  # fmt: skip
NAMED_IN_MESSAGE = ("iz.toml", "mass_key.toml", "mass.toml", "horizn.toml", "damping.toml",
                    "plant_damping.toml")  # fmt: skip
HINTS = {"suite_solver_key.toml": "did you mean 'solvers'?", "horizn.toml": "did you mean 'horizon'?",
         "iz.toml": "did you mean 'I_z'?", "mass_key.toml": "did you mean 'm'?",
         "suite_daqpp.toml": "did you mean 'daqp'?", "robustnes": "did you mean 'robustness'?",
         "sqpp": "did you mean 'sqp'?", "horizn": "did you mean 'horizon'?",
         "solver": "did you mean 'solvers'?",
         "suite_two_mistakes.toml": "; scenarios: unknown name 'nope' (known: ",
         "suite_unknown_and_more.toml": "policies[0].alpha: must be in (0, 1), got 1.5"}  # fmt: skip


@pytest.mark.parametrize(("args", "message"), CASES, ids=[" ".join(a)[:60] for a, _ in CASES])
def test_bad_input(tmp_path: Path, args: tuple[str, ...], message: str) -> None:
    for name, text in FILES.items():
        (tmp_path / name).write_text(text)
    (tmp_path / "empty_dir").mkdir()
    before = sorted(tmp_path.rglob("*"))
    args = tuple(str(tmp_path / "out") if a == "OUT" else a for a in args)
    proc = subprocess.run([sys.executable, "-m", "benchmarks", *args], cwd=tmp_path,
                          env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(message), lines[0]
    assert "Traceback" not in proc.stderr
    assert proc.stdout == ""
    assert sorted(tmp_path.rglob("*")) == before  # nothing created, nothing half-written
    for file, hint in HINTS.items():
        if file in args:
            assert hint in lines[0], lines[0]
    for file in NAMED_IN_MESSAGE:  # an error inside a scenario file names the file
        if file in args:
            assert f"(in {file})" in lines[0] or f"in {file} (" in lines[0], lines[0]
