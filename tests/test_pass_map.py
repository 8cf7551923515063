"""The lifted pass map of eqs (25)-(26) (analysis/pass_map.py).

The fast tests use a quick pass (nu = 4, a 0.25 s press at the end:
1500 ticks instead of the report's 9667) so that they stay a few seconds;
the map's properties do not depend on the pass being slow.
"""

import json

import numpy as np
import pytest

from kinrefine.analysis import pass_cli, pass_map
from kinrefine.diagrams.point_scenario import (
    PointScenario,
    target_path_for,
)

QUICK = {"nu": 4.0, "end_dwell": 0.25}


@pytest.fixture(scope="module")
def target(dmp):
    return target_path_for(dmp, PointScenario(variant="a"))[0]


def _relative_prediction_error(dmp, target, regressor, displacement, kappa):
    model = pass_map.PassModel(regressor=regressor, displacement=displacement, **QUICK)
    profile = pass_map.pass_profile(dmp, target, model)
    M, b = pass_map.lifted_pass(dmp, profile, model, [kappa])
    W0 = pass_map.position_weights(dmp)
    predicted = (M[0] @ W0.ravel() + b[0]).reshape(W0.shape)
    actual = pass_map.reference_pass(dmp, profile, model, kappa)
    return np.abs(predicted - actual).max() / np.abs(actual - W0).max()


@pytest.mark.parametrize(
    ("regressor", "displacement"),
    [("kernel", "d"), ("filtered", "d_prime"), ("augmented", "d_double_prime")],
)
def test_the_lifted_map_predicts_the_pass_of_the_cdmp_and_learner(
    dmp, target, regressor, displacement
):
    # The reference runs CartesianDmp.step (RK4) and RlsCore.update tick by
    # tick; the map steps the lag semi-implicitly (lag_step).  Measured at
    # kappa 0.7: 0.31, 0.30 and 0.10 % of the weights' largest change (0.13 %
    # for x(s) with d at nu = 0.75, kappa 1); 3 % is 10 x that and below
    # what taking the initial path through the lag model instead of the
    # CDMP's RK4 rollout gave at nu = 0.75 (6-9 %, on the first kernels).
    error = _relative_prediction_error(dmp, target, regressor, displacement, 0.7)
    assert error < 0.03


def test_spectral_radius_of_the_papers_regressor_exceeds_one(dmp, target):
    """x(s) of eq (25): the pass map has a growing mode at every kappa, its
    radius rising with kappa; the filtered regressor's stays at or below 1
    (modes of weakly excited kernels sit just under 1)."""
    kappas = [0.2, 1.0]
    radii = {}
    for regressor in ("kernel", "filtered"):
        model = pass_map.PassModel(regressor=regressor, **QUICK)
        profile = pass_map.pass_profile(dmp, target, model)
        M, _ = pass_map.lifted_pass(dmp, profile, model, kappas)
        radii[regressor] = pass_map.spectral_radius(M)
    # Measured 1.0077 and 1.0421 (kernel) on the quick pass (1.0232 and
    # 1.1271 at nu = 0.75); 1e-3 leaves room for LAPACK's eigvals.
    np.testing.assert_allclose(radii["kernel"], [1.0077, 1.0421], atol=1e-3)
    assert np.all(radii["filtered"] <= 1.0 + 1e-9)


def test_kappa_turn_interpolates_the_last_ratio():
    errors = [[4.0, 2.0, 1.0], [4.0, 2.0, 2.0], [4.0, 2.0, 3.0]]
    # Ratios 0.5, 1.0, 1.5: 1 is crossed at the second kappa exactly
    # (strictly above 1 only at the third, interpolated back to 1).
    assert pass_cli.kappa_turn([0.1, 0.2, 0.3], errors) == pytest.approx(0.2)
    assert pass_cli.kappa_turn([0.1, 0.2], [[2.0, 1.0], [2.0, 1.5]]) is None


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"regressor": "x(s)"}, "regressor must be one of"),
        ({"displacement": "d_normal"}, "displacement must be one of"),
        ({"nu": 0.0}, "nu must be a positive number"),
        ({"end_dwell": -1.0}, "end_dwell must be >= 0"),
        ({"robot_stiffness": (3000.0,)}, "robot_stiffness must be"),
    ],
)
def test_model_refuses_bad_input(kwargs, message):
    with pytest.raises(ValueError, match=message):
        pass_map.PassModel(**kwargs)


def _fake_report(quick):
    kappas = [0.1, 1.0]
    curves = {d: [0.9, 1.1] for d in pass_map.PASS_DISPLACEMENTS}
    report = {
        "loop": "passes",
        "quick": quick,
        "methods": pass_cli.METHODS,
        "kappa_grid": kappas,
        "spectral_radius": {r: dict(curves) for r in ("kernel", "filtered")},
        "divergence": {
            r: {d: {"kappa_turn": 0.5, "passes": 5} for d in curves}
            for r in ("kernel", "filtered")
        },
        "seconds": 0.0,
    }
    if not quick:
        report["simulated"] = [
            {
                "kappa": 1.0,
                "position_rms_m": [9e-3, 3e-3, 4e-3],
                "ratios": [1 / 3, 4 / 3],
                "predicted_m": [9e-3, 2e-3, 3e-3],
            }
        ]
    return report


@pytest.mark.parametrize("quick", [True, False])
def test_cli_writes_the_report_and_figure(tmp_path, monkeypatch, capsys, quick):
    from kinrefine.cli import main

    monkeypatch.setattr(pass_cli, "compute_passes_report", _fake_report)
    out = tmp_path / "passes"
    args = ["stability", "--loop", "passes", "--out", str(out)]
    assert main(args + (["--quick"] if quick else [])) == 0
    report = json.loads((out / "stability.json").read_text())
    assert report["loop"] == "passes"
    assert (out / "passes_spectral_radius.png").stat().st_size > 0
    printed = capsys.readouterr().out
    assert ("--quick leaves out: the point-diagram and robot-free" in printed) == quick
    assert "| kernel | d'' | 0.9000 | 1.1000 | 0.5 |" in printed


@pytest.mark.slow
def test_predicted_turn_of_the_papers_regressor_against_the_passes_it_runs(dmp, target):
    """Eq (25) as written (x(s)) with d'': the lifted map predicts that over
    five passes the error still falls at kappa 0.2 and grows again at 0.7
    (the turn over five passes at kappa 0.364, docs/experiments/
    stability_passes.md).  The check runs five passes of the CDMP and the
    learner that run (reference_pass, each from the last one's weights)."""
    model = pass_map.PassModel(regressor="kernel", displacement="d_double_prime")
    profile = pass_map.pass_profile(dmp, target, model)
    kappas = [0.2, 0.7]
    M, b = pass_map.lifted_pass(dmp, profile, model, kappas)
    for j, kappa in enumerate(kappas):
        predicted = pass_map.path_errors(dmp, profile, M[j], b[j], 5)
        W = pass_map.position_weights(dmp)
        simulated = [
            pass_map.rollout_error(
                pass_map.with_position_weights(dmp, W), profile, model
            )
        ]
        for _ in range(5):
            W = pass_map.reference_pass(
                dmp, profile, model, kappa, pass_map.with_position_weights(dmp, W)
            )
            simulated.append(
                pass_map.rollout_error(
                    pass_map.with_position_weights(dmp, W), profile, model
                )
            )
        # The lag's discretisation differs from RK4 by ~0.2 % of a pass's
        # change and compounds over the passes; 10 % per pass still tells a
        # falling error from one that grows 18 % a pass (the prediction at
        # kappa 0.7 between passes 4 and 5).
        np.testing.assert_allclose(simulated, predicted, rtol=0.1)
        growing = simulated[5] > simulated[4]
        assert growing == (kappa > 0.364)


def test_cli_refuses_a_robot(tmp_path, capsys):
    from kinrefine.cli import main

    out = tmp_path / "passes"
    assert (
        main(["stability", "--loop", "passes", "--robot", "ur10", "--out", str(out)])
        == 2
    )
    assert "--loop passes takes no --robot" in capsys.readouterr().out
    assert not out.exists()
