"""The fused learning stack against the five modular systems it replaces.

RefinementStack's Python backend promises the modular diagram's arithmetic
in the same order, so that comparison is exact (tolerance 0): any
difference is a divergence of the two implementations, not round-off.  Its
numba backend matches the Python one to round-off (tolerances below).
"""

import numpy as np
import pytest
from exact_operator import with_exact_operator

from kinrefine.diagrams.point_refinement import (
    run_point_refinement,
)
from kinrefine.diagrams.point_scenario import (
    PointScenario,
)
from kinrefine.systems import jit
from kinrefine.systems.refinement_stack import RefinementStack
from kinrefine.systems.rls_learner import RlsParams
from kinrefine.systems.station_backend import numba_available

# The numba backend against the Python one: each logged signal within
# COMPILED_TOLERANCE of its largest magnitude (at least 1).  The kernels
# differ in the last bit where the Python uses numpy's SIMD exp and
# OpenBLAS sums (systems/stack_kernel.py); the closed loop carries those
# ulps along: 1e-13 of the accelerations' scale after 15 s, 1e-16 relative
# on positions.
COMPILED_TOLERANCE = 1e-12
# The Frenet-Serret frame normalises v x a (eq 32): where |v x a| is small
# (the frame near its hold threshold, as at a turn) the normalisation
# amplifies the ulps of v and a by |v| |a| / |v x a|.  Measured 1.09e-12 at
# the turn at 0.6 of variant a (d_normal); checked at ten times the others'.
COMPILED_FRAME_TOLERANCE = 1e-11

# Forward past 0.6, back to 0.3, forward again: two direction changes (two
# covariance resets and resynchronisations) inside a few seconds.
PASS_WITH_TURNS = [[(0.6, 0.2), (0.3, 0.2), (0.5, 0.2)]]


@pytest.fixture(
    scope="module",
    params=[("a", "filtered"), ("c", "filtered"), ("a", "augmented")],
    ids=lambda p: "-".join(p),
)
def runs(request):
    variant, regressor = request.param
    # The operator who knows the path: the tolerances above were measured on
    # its trajectory.  On the perceived path's (a-augmented) the same ulps
    # reach 1.17e-12 on a forcing row and 1.07e-11 on the frame, through the
    # same amplification near the turns (tests/exact_operator.py).
    scenario = with_exact_operator(
        PointScenario(
            variant=variant,
            passes=PASS_WITH_TURNS,
            velocity_profile=[],
            regressor=regressor,
        )
    )
    results = {
        "python": run_point_refinement(
            scenario, max_time=20.0, fused=True, backend="python"
        ),
        "modular": run_point_refinement(scenario, max_time=20.0, fused=False),
    }
    if numba_available():
        results["numba"] = run_point_refinement(
            scenario, max_time=20.0, fused=True, backend="numba"
        )
    return results


@pytest.fixture
def both(runs):
    return runs["python"], runs["modular"]


@pytest.mark.slow
def test_trajectories_are_identical(both):
    fused, modular = both
    for name in ("cdmp", "tool", "hand", "frame"):
        a, b = fused.logs[name].data(), modular.logs[name].data()
        assert a.shape == b.shape
        np.testing.assert_array_equal(a, b, err_msg=name)
    # The session did turn, so the resets and resynchronisations ran.
    assert fused.metrics["passes"][1]["direction_changes"] >= 2


@pytest.mark.slow
def test_refined_policies_are_identical(both):
    fused, modular = both
    np.testing.assert_array_equal(
        fused.refined_policy.weights_vector(), modular.refined_policy.weights_vector()
    )
    assert not np.array_equal(
        fused.refined_policy.weights_vector(), fused.initial_policy.weights_vector()
    )


@pytest.mark.slow
def test_logged_nu_is_the_value_the_cdmp_applied(both):
    # The fused stack's nu output is the scaling of its last tick, which the
    # CDMP's state records as |nu| (speed) and the running direction.  (The
    # modular phase controller's output is what the next tick will apply,
    # from inputs that depend on time as well, so the two logs are not a
    # plain shift of each other.)
    fused, _ = both
    nu = fused.logs["nu"].data()[0]
    state = fused.logs["cdmp"].data()
    moving = nu != 0.0
    np.testing.assert_array_equal(np.abs(nu[moving]), state[15, moving])
    np.testing.assert_array_equal(np.sign(nu[moving]), state[14, moving])


def test_bad_configuration_is_refused(dmp):
    params = RlsParams(K_l=(1.0,) * 6)
    with pytest.raises(ValueError, match="phase_mode"):
        RefinementStack(dmp, phase_mode="force", displacement="d", rls_params=params)
    with pytest.raises(ValueError, match="displacement"):
        RefinementStack(dmp, phase_mode="wrench", displacement="e", rls_params=params)
    with pytest.raises(ValueError, match="min_speed"):
        RefinementStack(
            dmp,
            phase_mode="wrench",
            displacement="d",
            rls_params=params,
            min_speed=-1.0,
        )


def test_declares_only_the_inputs_it_uses(dmp):
    params = RlsParams(K_l=(1.0,) * 6)
    names = {
        (mode, variant): [
            RefinementStack(
                dmp, phase_mode=mode, displacement=variant, rls_params=params
            )
            .get_input_port(i)
            .get_name()
            for i in range(3 if (mode, variant) == ("wrench", "d") else 2)
        ]
        for mode, variant in (("wrench", "d"), ("displacement", "d_double_prime"))
    }
    assert names[("wrench", "d")] == ["F_T", "p_WT", "quaternion_WT"]
    assert names[("displacement", "d_double_prime")] == ["p_WT", "quaternion_WT"]


@pytest.mark.slow
def test_numba_backend_matches_python(runs):
    if "numba" not in runs:
        pytest.skip("numba is not installed")
    python, compiled = runs["python"], runs["numba"]
    for name in ("cdmp", "tool", "hand", "frame", "nu", "progress"):
        a, b = python.logs[name].data(), compiled.logs[name].data()
        assert a.shape == b.shape, name
        scale = np.maximum(np.abs(a).max(axis=1, keepdims=True), 1.0)
        tolerance = COMPILED_FRAME_TOLERANCE if name == "frame" else COMPILED_TOLERANCE
        assert np.all(np.abs(b - a) <= tolerance * scale), name
    # The operator's legs and the turns are the same events, at the same ticks.
    np.testing.assert_array_equal(
        python.logs["leg"].data(), compiled.logs["leg"].data()
    )
    np.testing.assert_array_equal(
        python.logs["cdmp"].data()[14], compiled.logs["cdmp"].data()[14]
    )
    assert compiled.metrics["passes"][1]["direction_changes"] >= 2
    # The weights went through two resynchronisations, refits to sampled
    # paths differentiated twice (np.gradient at 5 ms, about 1e4 per ulp of
    # a sample): 1e-13 of their scale here, checked at 1e-12.
    w_python = python.refined_policy.weights_vector()
    w_compiled = compiled.refined_policy.weights_vector()
    scale = np.abs(w_python).max()
    assert np.max(np.abs(w_compiled - w_python)) <= COMPILED_TOLERANCE * scale


def test_backend_option(dmp, monkeypatch):
    params = RlsParams(K_l=(1.0,) * 6)
    options = {"phase_mode": "wrench", "displacement": "d", "rls_params": params}
    expected = "numba" if numba_available() else "python"
    assert RefinementStack(dmp, **options).backend == expected
    assert RefinementStack(dmp, **options, backend="python").backend == "python"
    with pytest.raises(ValueError, match="backend"):
        RefinementStack(dmp, **options, backend="cython")
    # Without numba the default falls back to Python; asking for numba fails.
    monkeypatch.setattr(jit, "njit", None)
    assert RefinementStack(dmp, **options).backend == "python"
    with pytest.raises(ValueError, match="numba"):
        RefinementStack(dmp, **options, backend="numba")


def _pushed_stack(
    dmp,
    backend,
    *,
    K_l,
    push,
    offset=(0.0, 0.0, 0.0),
    gain_input=False,
    K_l_source=None,
):
    """A simulator of the stack alone, its tool held at the policy's start
    moved by ``offset`` [m] and pushed with ``push`` [N] along each world
    axis; with ``gain_input`` its K_l port is declared and fed by
    ``K_l_source`` if given (else left unconnected, ``K_l`` the parameter).
    Returns (simulator, stack)."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    builder = DiagramBuilder()
    stack = builder.AddSystem(
        RefinementStack(
            dmp,
            phase_mode="wrench",
            displacement="d",
            rls_params=RlsParams(K_l=(K_l,) * 6),
            gain_input=gain_input,
            backend=backend,
        )
    )
    initial = dmp.initial_state()
    inputs = {
        "p_WT": initial[0:3] + np.asarray(offset),
        "quaternion_WT": initial[6:10],
        "F_T": np.array((0.0, 0.0, 0.0, push, push, push)),
    }
    if K_l_source is not None:
        inputs["K_l"] = np.asarray(K_l_source)
    for name, value in inputs.items():
        source = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(source.get_output_port(), stack.GetInputPort(name))
    return Simulator(builder.Build()), stack


def _gain_port_session(dmp, K_l_source, backend):
    """The stack with its K_l port fed by ``K_l_source`` (or unconnected, and
    the same K_l as a parameter), a tool held 5 mm to the side and pushed
    along the path with 5 N for 1.5 s: the learned weights."""
    simulator, stack = _pushed_stack(
        dmp, backend, K_l=20.0, push=5.0, offset=(0.0, 0.005, 0.0),
        gain_input=True, K_l_source=K_l_source,
    )  # fmt: skip
    simulator.AdvanceTo(1.5)
    context = stack.GetMyContextFromRoot(simulator.get_context())
    return stack.GetOutputPort("weights").Eval(context).copy()


# The numba case is slow (its own compilation, ~15 s) and in the slow lane.
@pytest.mark.parametrize(
    "backend",
    ["python", pytest.param("numba", marks=pytest.mark.slow)]
    if numba_available()
    else ["python"],
)
def test_the_gain_port_replaces_the_parameter(dmp, backend):
    initial = dmp.weights_vector()
    by_parameter = _gain_port_session(dmp, None, backend)
    by_port = _gain_port_session(dmp, (20.0,) * 6, backend)
    # The same gain by the port or by the parameter: the same arithmetic.
    np.testing.assert_array_equal(by_port, by_parameter)
    assert not np.array_equal(by_port, initial)
    # A gain of 0 on the port overrides the parameter's 20: nothing learned.
    np.testing.assert_array_equal(_gain_port_session(dmp, (0.0,) * 6, backend), initial)
    # A bad gain (NaN, negative) learns nothing either, and no NaN gets in.
    for bad in ((np.nan,) * 6, (-1.0,) * 6):
        np.testing.assert_array_equal(_gain_port_session(dmp, bad, backend), initial)


def _pushed_nu(dmp, backend, phase_gains=None):
    """nu of the first ticks under a constant push of 3 N along each axis,
    eq (18)'s gains set in the context first if given (two ticks: the
    tangent is still the initial frame's, the same in every run)."""
    simulator, stack = _pushed_stack(dmp, backend, K_l=0.0, push=3.0)
    context = stack.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    if phase_gains is not None:
        stack.SetPhaseGains(context, *phase_gains)
    simulator.AdvanceTo(0.002)
    return stack.GetOutputPort("nu").Eval(context)[0], stack.GetPhaseGains(context)


@pytest.mark.parametrize(
    "backend",
    ["python", pytest.param("numba", marks=pytest.mark.slow)]
    if numba_available()
    else ["python"],
)
def test_phase_gains_are_a_context_parameter(dmp, backend):
    nu_default, gains = _pushed_nu(dmp, backend)
    assert gains == (0.1, 1.0)
    nu_low, gains_low = _pushed_nu(dmp, backend, (0.025, 0.25))
    assert gains_low == (0.025, 0.25)
    # eq (18) is linear in k1 beyond the deadband and the torque is 0: a
    # quarter of k1 is a quarter of nu (to round-off of the same arithmetic).
    assert abs(nu_default) > 0.05
    assert nu_low == pytest.approx(0.25 * nu_default, rel=1e-12)
    with pytest.raises(ValueError, match="k1"):
        _pushed_nu(dmp, backend, (float("nan"), 0.1))
    with pytest.raises(ValueError, match="k2"):
        _pushed_nu(dmp, backend, (0.1, -1.0))
