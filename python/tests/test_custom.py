"""Custom factors in Python against the native ones: residuals, Jacobians, solves."""

import threading

import numpy as np
import pytest

import fgrcl
from test_graph import chain

SIG = [0.05, 0.05, 0.01]


def wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def rot(t):
    c, s = np.cos(t), np.sin(t)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def between_product(x, z):
    """Vectorised `r = [t_E; θ_E]` of `E = Z⁻¹ T_i⁻¹ T_j` (the `product` chart) with the
    Jacobians for right perturbations: `H_j = H_E`, `H_i = −H_E Ad(A⁻¹)`, `A = T_i⁻¹ T_j`."""
    xi, xj = x
    ti, tj, zt = xi[:, :2], xj[:, :2], z[:, :2]
    ri, rz = rot(xi[:, 2]), rot(z[:, 2])
    a_t = np.einsum("nji,nj->ni", ri, tj - ti)           # A = T_i⁻¹ T_j
    a_th = xj[:, 2] - xi[:, 2]
    e_t = np.einsum("nji,nj->ni", rz, a_t - zt)          # E = Z⁻¹ A
    e_th = wrap(a_th - z[:, 2])
    r = np.concatenate([e_t, e_th[:, None]], 1)
    n = len(r)
    he = np.zeros((n, 3, 3))
    he[:, :2, :2] = rot(e_th)
    he[:, 2, 2] = 1.0
    # Ad(A⁻¹) = [[R_Aᵀ, (u_y, −u_x)], [0, 1]] with u = −R_Aᵀ t_A the translation of A⁻¹.
    ra = rot(a_th)
    u = -np.einsum("nji,nj->ni", ra, a_t)
    ad = np.zeros((n, 3, 3))
    ad[:, :2, :2] = np.transpose(ra, (0, 2, 1))
    ad[:, 0, 2], ad[:, 1, 2], ad[:, 2, 2] = u[:, 1], -u[:, 0], 1.0
    return r, [-he @ ad, he]


def native_and_custom(n=30, jacobians=True):
    g, v, _ = chain(n)
    edges = [(f.keys, f.to_dict()["z"]) for f in (g[i] for i in g.ids()) if f.kind == "between_pose2"]
    z = np.array([[e["t"][0], e["t"][1], e["theta"]] for _, e in edges])
    keys = [k for k, _ in edges]
    native, custom = fgrcl.FactorGraph(), fgrcl.FactorGraph()
    prior = fgrcl.Factor("prior_pose2", ["x0"], z=fgrcl.Pose2(), config={"noise": fgrcl.diagonal([1e-3] * 3)})
    native.add(prior)
    custom.add(prior)
    for k, row in zip(keys, z):
        native.add(fgrcl.Factor("between_pose2", k, z=fgrcl.Pose2(*row),
                                config={"chart": "product", "noise": fgrcl.diagonal(SIG)}))
    fn = between_product if jacobians else (lambda x, d: between_product(x, d)[0])
    batch = fgrcl.CustomFactors(keys, 3, fn, noise=fgrcl.diagonal(SIG), data=z, jacobians=jacobians)
    custom.add(batch)
    return native, custom, v, batch


@pytest.mark.parametrize("jacobians", [True, False])
def test_custom_factor_equals_the_native_one(jacobians):
    native, custom, v, batch = native_and_custom(jacobians=jacobians)
    tol = 1e-12 if jacobians else 1e-7
    for i in native.ids()[1:]:
        bn, an, cn = native[i].linearize(v)
        bc, ac, cc = custom[i].linearize(v)
        np.testing.assert_allclose(bc, bn, atol=1e-12)
        for x, y in zip(ac, an):
            np.testing.assert_allclose(x, y, atol=tol * max(1.0, np.abs(y).max()))
        assert cc == pytest.approx(cn, rel=1e-12)
    assert custom.error(v) == pytest.approx(native.error(v), rel=1e-12)
    # One call evaluates the whole batch (plus 2 per tangent column without Jacobians).
    calls = batch.calls
    custom.error(v.retract("x3", [0.01, 0, 0]))
    assert batch.calls == calls + 1


@pytest.mark.parametrize("solver", [s["name"] for s in fgrcl.solvers()])
@pytest.mark.parametrize("jacobians", [True, False])
def test_solve_with_custom_factors_equals_the_native_solve(jacobians, solver):
    native, custom, v, _ = native_and_custom(jacobians=jacobians)
    rn, rc = fgrcl.optimize(native, v, solver), fgrcl.optimize(custom, v, solver)
    assert rc.iterations == rn.iterations or jacobians is False
    assert rc.final_cost == pytest.approx(rn.final_cost, rel=1e-9, abs=1e-12)
    for k in v.keys():
        np.testing.assert_allclose(rc.values[k].vector(), rn.values[k].vector(), atol=1e-7)


def test_single_custom_factor_and_jacobian_checker():
    def range_residual(x, d):
        (p, q) = x
        return np.array([np.hypot(*(q[:2] - p[:2])) - d[0]])

    f = fgrcl.CustomFactor(["x0", "x1"], 1, range_residual, noise=fgrcl.isotropic(1, 0.1), data=[2.0])
    native = fgrcl.Factor("range_pose2", ["x0", "x1"], range=2.0, config={"noise": fgrcl.isotropic(1, 0.1)})
    v = fgrcl.Values({"x0": fgrcl.Pose2(0, 0, 0.3), "x1": fgrcl.Pose2(1.5, 1.0, -1.0)})
    assert f.error(v) == pytest.approx(native.error(v), rel=1e-12)
    _, jc = f.jacobians(v)
    _, jn = native.jacobians(v)
    for a, b in zip(jc, jn):
        np.testing.assert_allclose(a, b, atol=1e-8)
    assert fgrcl.check_jacobians(f, v, tolerance=1e-5)["passed"]


def test_custom_factor_in_a_smoother():
    """A batch smoother fed custom between factors follows the one fed the native ones."""
    smoothers = {"native": fgrcl.Smoother("batch", lag=5), "custom": fgrcl.Smoother("batch", lag=5)}
    rng = np.random.default_rng(5)
    for sm in smoothers.values():
        sm.update({"x0": fgrcl.Pose2()}, [fgrcl.Factor("prior_pose2", ["x0"], z=fgrcl.Pose2())])
    for k in range(1, 12):
        z = rng.normal([1, 0, 0.1], 0.05)
        keys = [f"x{k-1}", f"x{k}"]
        guess = {f"x{k}": fgrcl.Pose2(k + 0.3, 0.2, 0.1)}
        smoothers["native"].update(guess, fgrcl.Factor("between_pose2", keys, z=fgrcl.Pose2(*z),
                                                       config={"chart": "product"}))
        smoothers["custom"].update(guess, fgrcl.CustomFactors([keys], 3, between_product, data=[z], jacobians=True,
                                                        noise=fgrcl.diagonal([0.01] * 3)))
    n, c = smoothers["native"].values(), smoothers["custom"].values()
    assert smoothers["custom"].newest == 11 and n.keys() == c.keys() and len(c) == 5
    for k in n.keys():
        np.testing.assert_allclose(c[k].vector(), n[k].vector(), atol=1e-9)


def test_errors_of_custom_functions_are_exceptions_with_the_factor():
    def boom(x, d):
        raise ValueError("no residual today")

    f = fgrcl.CustomFactor(["x0"], 3, boom)
    v = fgrcl.Values({"x0": fgrcl.Pose2()})
    with pytest.raises(fgrcl.InputError, match=r"custom factor `custom` on \[x0\].*no residual today"):
        f.error(v)
    bad_shape = fgrcl.CustomFactor(["x0"], 3, lambda x, d: np.zeros(2))
    with pytest.raises(fgrcl.InputError, match=r"residual: expected shape \(3\), got \[2\]"):
        bad_shape.error(v)
    g = fgrcl.FactorGraph()
    g.add(bad_shape)
    with pytest.raises(fgrcl.SolveError, match="expected shape"):
        fgrcl.optimize(g, v)
    with pytest.raises(fgrcl.InputError, match="cannot be saved"):
        g.to_json(v)


def test_solve_releases_the_gil():
    """A Python thread keeps running while the solve runs in Rust: it ticks in the middle of
    the call (with the GIL held there would be no tick between the call's start and end)."""
    import sys
    import time

    native, _, v, _ = native_and_custom(n=3000)
    ticks, done = [], threading.Event()

    def count():
        while not done.is_set() and len(ticks) < 1_000_000:
            ticks.append(time.perf_counter())

    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)
    t = threading.Thread(target=count)
    t.start()
    try:
        time.sleep(0.01)
        t0 = time.perf_counter()
        fgrcl.optimize(native, v, max_iterations=30)
        t1 = time.perf_counter()
    finally:
        done.set()
        t.join()
        sys.setswitchinterval(old)
    lo, hi = t0 + 0.25 * (t1 - t0), t1 - 0.25 * (t1 - t0)
    inside = sum(lo < x < hi for x in ticks)
    assert t1 - t0 > 0.01 and inside > 100, (t1 - t0, inside)
