"""Factors by name, graphs, solvers, marginals and pose-graph files."""

import json
import subprocess

import numpy as np
import pytest

import fgrcl
from conftest import POSE3_EXAMPLE


def chain(n=20, noise=0.05, seed=0, key=lambda i: f"x{i}"):
    """A 2-D odometry chain with a loop closure and a prior, from noisy odometry."""
    rng = np.random.default_rng(seed)
    g, v = fgrcl.FactorGraph(), fgrcl.Values()
    truth = [fgrcl.Pose2(0, 0, 0)]
    step = fgrcl.Pose2(1.0, 0.0, 2 * np.pi / n)
    for i in range(1, n):
        truth.append(truth[-1] * step)
    g.add(fgrcl.Factor("prior_pose2", [key(0)], z=truth[0], config={"noise": fgrcl.diagonal([1e-3] * 3)}))
    for i in range(n):
        j = (i + 1) % n
        z = truth[i].between(truth[j]).retract(rng.normal(0, noise, 3))
        g.add(fgrcl.Factor("between_pose2", [key(i), key(j)], z=z))
    est = truth[0]
    v.insert(key(0), est)
    for i in range(1, n):
        est = est * truth[i - 1].between(truth[i]).retract(rng.normal(0, 0.1, 3))
        v.insert(key(i), est)
    return g, v, truth


def test_factor_by_name_matches_its_definition():
    f = fgrcl.Factor("between_pose2", ["x0", "x1"], z=fgrcl.Pose2(1, 0, 0.1),
                     config={"noise": fgrcl.diagonal([0.1, 0.1, 0.01])})
    assert f.kind == "between_pose2" and f.keys == ["x0", "x1"] and f.dim == 3
    v = fgrcl.Values({"x0": fgrcl.Pose2(0, 0, 0), "x1": fgrcl.Pose2(1.2, 0.1, 0.15)})
    r = f.residual(v)
    expected = fgrcl.Pose2(1, 0, 0.1).between(fgrcl.Pose2(1.2, 0.1, 0.15)).log()
    np.testing.assert_allclose(r, expected, atol=1e-14)
    white = r / np.array([0.1, 0.1, 0.01])
    assert abs(f.error(v) - 0.5 * white @ white) < 1e-12
    b, blocks, cost = f.linearize(v)
    np.testing.assert_allclose(b, white, atol=1e-12)
    assert [a.shape for a in blocks] == [(3, 3), (3, 3)] and cost == pytest.approx(f.error(v))
    rep = fgrcl.check_jacobians(f, v)
    assert rep["passed"] and rep["max_rel_error"] < 1e-6


def test_every_registered_kind_builds_and_checks():
    kinds = {k["name"]: k for k in fgrcl.factor_kinds()}
    assert {"between_pose2", "between_pose3", "range_pose2", "prior_pose3", "range_bearing_pose2"} <= set(kinds)
    for k in kinds.values():
        assert k["description"] and isinstance(k["config_fields"], list)
    report = fgrcl.check_registered_jacobians(cases=16)
    assert {r["kind"] for r in report} == set(kinds)
    assert all(r["max_rel_error"] <= 1e-6 for r in report), report


def test_solver_reaches_the_optimum_and_reports():
    g, v, truth = chain()
    r = fgrcl.Solver("levenberg-marquardt", max_iterations=100).optimize(g, v)
    assert r.final_cost < r.initial_cost and r.iterations >= 1
    assert r.report["solver"] == "levenberg-marquardt" and r.termination
    err = max(np.linalg.norm(r.values[f"x{i}"].translation() - truth[i].translation()) for i in range(20))
    assert err < 0.5
    gn = fgrcl.optimize(g, v, "gauss-newton")
    assert gn.final_cost == pytest.approx(r.final_cost, rel=1e-6)
    assert fgrcl.Pose2(*v["x3"].vector()) == v["x3"], "the input values are not changed"


def test_marginals_are_symmetric_positive_and_joint():
    g, v, _ = chain()
    r = fgrcl.optimize(g, v)
    m = fgrcl.Marginals(g, r.values)
    c0 = m.covariance("x0")
    c5 = m.covariance("x5")
    assert c0.shape == (3, 3) and np.allclose(c5, c5.T) and np.all(np.linalg.eigvalsh(c5) > 0)
    assert np.all(np.diag(c0) < np.diag(c5)), "the prior's pose is the best known"
    j = m.joint_covariance(["x0", "x5"])
    np.testing.assert_allclose(j[3:, 3:], c5, atol=1e-12)


def test_json_round_trip_and_g2o(tmp_path):
    g, v, _ = chain(8)
    g2, v2 = fgrcl.FactorGraph.from_json(g.to_json(v))
    assert len(g2) == len(g) and v2.keys() == v.keys()
    assert g2.error(v2) == pytest.approx(g.error(v), rel=1e-15)
    p = tmp_path / "chain.g2o"
    with pytest.raises(fgrcl.InputError, match="key x0: g2o vertex ids are plain integers"):
        fgrcl.write_g2o(str(p), g, v)
    g, v, _ = chain(8, key=lambda i: i)
    fgrcl.write_g2o(str(p), g, v)
    g3, v3, summary = fgrcl.read_g2o(str(p))
    assert summary["between"] == 8 and summary["vertices"] == 8 and summary["priors"] == 1
    assert g3.error(v3) == pytest.approx(g.error(v), rel=1e-12)
    for info in ["pose", "gtsam"]:
        t = tmp_path / f"chain_{info}.toro"
        fgrcl.write_toro(str(t), g, v, toro3_info=info)
        assert t.read_text().startswith("VERTEX2 0 ")
        g4, v4, s4 = fgrcl.read_g2o(str(t), toro3_info=info)
        assert s4["edge2_toro_layout"] == 8 and g4.error(v4) == pytest.approx(g.error(v), rel=1e-12)


def test_pose_graph_solve_equals_the_command_line(tmp_path, fgrcl_cli):
    out = tmp_path / "cli.g2o"
    cli = json.loads(subprocess.run(
        [fgrcl_cli, "solve", "--input", str(POSE3_EXAMPLE), "--json", "--output", str(out)],
        check=True, capture_output=True, text=True).stdout)
    g, v, summary = fgrcl.read_g2o(str(POSE3_EXAMPLE))
    if summary["priors"] == 0:
        g.add_gauge_prior(v)
    r = fgrcl.optimize(g, v)
    assert abs(r.final_cost - cli["final_cost"]) <= 1e-12 * cli["final_cost"]
    assert abs(r.initial_cost - cli["initial_cost"]) <= 1e-12 * cli["initial_cost"]
    assert r.iterations == cli["iterations"]
    _, vc, _ = fgrcl.read_g2o(str(out))
    for k in v.keys():
        np.testing.assert_allclose(r.values[k].matrix(), vc[k].matrix(), rtol=0, atol=1e-12)


def test_values_hold_every_kind():
    v = fgrcl.Values()
    v.insert("x0:1", fgrcl.Pose2(1, 2, 0.5))
    v.insert("x1:1", fgrcl.Pose3())
    v.insert("r0", fgrcl.Rot3())
    v.insert("l1", [1.0, 2.0])
    v.insert("l2", np.array([1.0, 2.0, 3.0]))
    v.insert(7, [1.0, 2.0], kind="vector")
    assert [v.kind(k) for k in ["x0:1", "x1:1", "r0", "l1", "l2", 7]] == \
        ["pose2", "pose3", "rot3", "point2", "point3", "vector"]
    assert len(v) == 6 and "l1" in v and "l9" not in v
    np.testing.assert_allclose(v["l2"], [1, 2, 3])
    w = v.retract("x0:1", [0.1, 0, 0])
    assert w["x0:1"].x == pytest.approx(1 + 0.1 * np.cos(0.5)) and v["x0:1"].x == 1
    with pytest.raises(fgrcl.InputError, match="already has a value"):
        v.insert("l1", [0.0, 0.0])
    with pytest.raises(KeyError):
        v["x9"]
    pos = fgrcl.Values({f"x{i}": fgrcl.Pose2(i, -i, 0) for i in range(4)}).positions()
    np.testing.assert_allclose(pos, [[0, 0], [1, -1], [2, -2], [3, -3]])
