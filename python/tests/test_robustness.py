"""Bad input and unusual use: clear exceptions, no hang, no stale result, no abort."""

import pickle
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import fgrcl
from test_custom import between_product, native_and_custom


def run_isolated(code, timeout=120):
    """Runs `code` in a fresh interpreter: a hang fails the test instead of hanging it."""
    p = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                       text=True, timeout=timeout)
    assert p.returncode == 0, p.stdout + p.stderr
    return p.stdout


def test_reading_state_from_another_thread_during_a_solve_does_not_deadlock():
    out = run_isolated("""
        import sys, threading
        sys.path.insert(0, %r)
        import fgrcl
        from test_custom import native_and_custom, between_product
        _, custom, v, batch = native_and_custom(n=3000)
        sm = fgrcl.Smoother("batch", lag=5)
        sm.update({"x0": fgrcl.Pose2()}, [fgrcl.Factor("prior_pose2", ["x0"], z=fgrcl.Pose2())])
        done = threading.Event()
        def poll():
            while not done.is_set():
                batch.calls, sm.newest, sm.lag, len(sm.values())
        t = threading.Thread(target=poll); t.start()
        for k in range(1, 4):
            fgrcl.optimize(custom, v, max_iterations=3)
            f = fgrcl.CustomFactors([[f"x{k-1}", f"x{k}"]], 3, between_product, data=[[1, 0, 0]], jacobians=True)
            sm.update({f"x{k}": fgrcl.Pose2(k, 0, 0)}, f)
        done.set(); t.join()
        print("ok", sm.newest)
    """ % str(__import__("pathlib").Path(__file__).parent))
    assert out.strip() == "ok 3"


def test_a_function_evaluating_its_own_batch_is_refused_not_a_hang():
    run_isolated("""
        import fgrcl, numpy as np
        v = fgrcl.Values({"x0": fgrcl.Pose2()})
        holder = []
        def f(x, d):
            holder[0].error(v)
            return np.zeros(1)
        holder.append(fgrcl.CustomFactor(["x0"], 1, f))
        try:
            holder[0].error(v)
            raise SystemExit("no error")
        except fgrcl.InputError as e:
            assert "would wait for itself" in str(e), e
    """)


def test_custom_results_follow_the_data_and_the_function_between_calls():
    z = np.array([[1.0, 0.0, 0.0]])
    v = fgrcl.Values({"x0": fgrcl.Pose2(), "x1": fgrcl.Pose2(1, 0, 0)})
    scale = [1.0]
    b = fgrcl.CustomFactors([["x0", "x1"]], 3, lambda x, d: scale[0] * between_product(x, d)[0], data=z)
    g = fgrcl.FactorGraph()
    g.add(b)
    assert g.error(v) == pytest.approx(0.0, abs=1e-20)
    z[0, 0] = 2.0                      # the batch holds its own copy
    assert g.error(v) == pytest.approx(0.0, abs=1e-20)
    v2 = v.retract("x1", [1.0, 0, 0])
    e = g.error(v2)
    scale[0] = 2.0                     # the function's closure changed: a new call recomputes
    assert g.error(v2) == pytest.approx(4 * e)


def test_python_errors_keep_their_type_as_cause_and_interrupts_pass_through():
    def boom(x, d):
        raise ValueError("bad value")

    v = fgrcl.Values({"x0": fgrcl.Pose2()})
    g = fgrcl.FactorGraph()
    g.add(fgrcl.CustomFactor(["x0"], 3, boom))
    with pytest.raises(fgrcl.SolveError) as e:
        fgrcl.optimize(g, v)
    assert isinstance(e.value.__cause__, ValueError)

    def interrupt(x, d):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        fgrcl.CustomFactor(["x0"], 3, interrupt).error(v)


def test_returns_that_could_exhaust_memory_are_refused():
    import itertools

    v = fgrcl.Values({"x0": fgrcl.Pose2()})
    endless = fgrcl.CustomFactor(["x0"], 3, lambda x, d: (np.zeros(3), itertools.repeat(np.eye(3))), jacobians=True)
    with pytest.raises(fgrcl.InputError, match="expected 1 Jacobian blocks"):
        endless.jacobians(v)
    big = fgrcl.Values()
    big.insert("v0", np.zeros(200_000), kind="vector")
    huge = fgrcl.CustomFactor(["v0"], 1000, lambda x, d: np.zeros(1000))
    with pytest.raises(fgrcl.InputError, match="more than 10"):
        huge.jacobians(big)


def test_bad_keys_values_and_settings_are_exceptions():
    for key in ["é1", "x€", "", "x:1:2", -1]:
        with pytest.raises((fgrcl.InputError, OverflowError)):
            fgrcl.Values().insert(key, fgrcl.Pose2())
    with pytest.raises(fgrcl.InputError, match="not finite"):
        fgrcl.Rot3.rpy(float("nan"), 0, 0)
    with pytest.raises(fgrcl.InputError, match="not finite"):
        fgrcl.Pose3.exp([1e308] * 6)
    with pytest.raises(fgrcl.InputError, match="not finite"):
        fgrcl.Values().insert("l0", [np.inf, 0.0])
    with pytest.raises(fgrcl.InputError, match="not a homogeneous 2-D pose"):
        fgrcl.Pose2.from_matrix(np.ones((3, 3)))
    with pytest.raises(fgrcl.ConfigError, match=r"association\.p_d: None"):
        fgrcl.Config.from_dict({"association": {"p_d": None}})
    with pytest.raises(fgrcl.ConfigError, match="kind: unknown variant `isam`, expected `batch` or `incremental`"):
        fgrcl.Smoother("isam")
    f = fgrcl.Factor("prior_pose2", ["x0"], z=fgrcl.Pose2())
    with pytest.raises(fgrcl.ConfigError, match="step"):
        fgrcl.check_jacobians(f, fgrcl.Values({"x0": fgrcl.Pose2()}), step=0.0)
    with pytest.raises(fgrcl.InputError, match="more than 1000"):
        fgrcl.Factor("between_pose2", (f"x{i}" for i in range(10**9)), z=fgrcl.Pose2())


def test_rotations_compare_up_to_the_quaternion_sign_and_pickle():
    assert fgrcl.Rot3.from_quaternion(-1, 0, 0, 0) == fgrcl.Rot3()
    r = fgrcl.Rot3.rpy(0.1, 0.2, 0.3)
    p = fgrcl.Pose3(r, [1, 2, 3])
    assert pickle.loads(pickle.dumps(r)) == r and pickle.loads(pickle.dumps(p)) == p
