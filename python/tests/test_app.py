"""The application from Python: configurations, run, ablate, association, smoothers."""

import json
import subprocess

import numpy as np
import pytest

import fgrcl
from conftest import TWO_SCANS

QUICK = ["source.simulation.steps=40"]


def test_config_forms_agree():
    d = fgrcl.Config.default(QUICK)
    assert d.robots == 3 and d.seed == 1
    t = fgrcl.Config.from_toml(d.to_toml())
    assert t.to_dict() == d.to_dict()
    c = fgrcl.Config.from_dict({"source": {"simulation": {"steps": 40}}, "association": {"method": "gnn"}})
    assert c.to_dict()["association"]["method"] == "gnn"
    assert c.with_sets(["association.method=jpda"]).to_dict()["association"]["method"] == "jpda"


def test_run_returns_rows_and_trajectories(tmp_path):
    res = fgrcl.run(fgrcl.Config.default(QUICK), out=str(tmp_path / "run"))
    assert [r["robot"] for r in res["rows"]] == [0, 1, 2]
    for r in res["rows"]:
        assert r["all_finite"] and 0 < r["position_rmse"]["mean"] < 5
    run = res["runs"]["run"][0]
    assert run["seed"] == 1 and len(run["times"]) == 40
    assert run["estimate"][0].shape == (40, 3) and run["truth"][0].shape == (40, 3)
    assert (tmp_path / "run" / "summary.json").exists()
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["rows"][0]["position_rmse"] == res["rows"][0]["position_rmse"]


def test_ablate_two_seeds_and_the_table():
    res = fgrcl.ablate(fgrcl.Config.default(QUICK), cases={"gnn": ["association.method=gnn"], "jpda": "association.method=jpda"}, seeds=2)
    assert res["seeds"] == [1, 2] and [c["label"] for c in res["cases"]] == ["gnn", "jpda"]
    assert len(res["rows"]) == 6 and "jpda" in res["table"] and "runs" not in res
    with pytest.raises(fgrcl.ConfigError, match="--seeds"):
        fgrcl.ablate(seeds=0)
    with pytest.raises(fgrcl.ConfigError, match="association.p_d"):
        fgrcl.ablate(cases=["bad:association.p_d=1.5"], seeds=1)


def test_association_equals_the_command_line(fgrcl_cli):
    scans = json.loads(TWO_SCANS.read_text())
    for method in ["jpda", "gnn", "pda"]:
        cli = json.loads(subprocess.run([fgrcl_cli, "assoc", "--input", str(TWO_SCANS), "--method", method],
                                        check=True, capture_output=True, text=True).stdout)
        a = fgrcl.Associator(method)
        for scan, want in zip(scans, cli):
            got = a.associate(scan)
            np.testing.assert_allclose(got["beta"], np.array(want["beta"]).reshape(got["beta"].shape), atol=1e-15)
            np.testing.assert_allclose(got["beta0"], want["beta0"], atol=1e-15)
            assert got.get("assignment") == want.get("assignment")


def test_association_of_a_scan_built_in_python():
    scan = {"d": 1, "p_d": 0.9, "p_g": 0.99, "clutter_density": 0.05,
            "targets": [{"id": "a", "zhat": [0.0], "S": [[0.01]]}, {"id": "b", "zhat": [1.0], "S": [[0.01]]}],
            "detections": np.array([[0.02], [0.97], [5.0]])}
    r = fgrcl.associate(scan)
    assert r["targets"] == ["a", "b"] and r["beta"].shape == (3, 2)
    np.testing.assert_allclose(r["beta"].sum(0) + r["beta0"], 1, atol=1e-12)
    assert r["beta"][0, 0] > 0.9 and r["beta"][1, 1] > 0.9 and r["beta"][2].sum() < 1e-6
    assert fgrcl.associate(scan, "gnn")["assignment"] == [0, 1]
    with pytest.raises(fgrcl.InputError, match="scan"):
        fgrcl.associate({"targets": [], "detections": [[1.0, 2.0]]})


@pytest.mark.parametrize("kind", ["batch", "incremental"])
def test_smoothers_track_a_chain(kind):
    # The incremental smoother relinearises every variable that moved (threshold 0) and
    # iterates to convergence at each step here, so both reach the exact chain (with iSAM2's
    # one step per update it lags by about 1 cm after 24 steps).
    settings = {"relinearize_threshold": 0.0, "max_iterations": 10} if kind == "incremental" else None
    sm = fgrcl.Smoother(kind, lag=6, settings=settings)
    noise = {"noise": fgrcl.diagonal([0.01, 0.01, 0.001])}
    sm.update({"x0": fgrcl.Pose2()}, [fgrcl.Factor("prior_pose2", ["x0"], z=fgrcl.Pose2(), config=noise)])
    rng = np.random.default_rng(3)
    for k in range(1, 25):
        f = [fgrcl.Factor("between_pose2", [f"x{k-1}", f"x{k}"], z=fgrcl.Pose2(1, 0, 0.05), config=noise)]
        guess = sm.values()[f"x{k-1}"] * fgrcl.Pose2(1, 0, 0.05).retract(rng.normal(0, 0.05, 3))
        summary = sm.update({f"x{k}": guess}, f)
        assert summary["seconds"] >= 0 and not summary["rejected"]
        # Steps 0..k are in; a lag of 6 keeps k-5..k, so one step leaves each update from k = 6.
        assert summary["marginalized"] == (1 if k >= 6 else 0)
    v = sm.values()
    assert len(v) == 6 and sm.newest == 24 and "x18" not in v
    expected = fgrcl.Pose2()
    for _ in range(24):
        expected = expected * fgrcl.Pose2(1, 0, 0.05)
    np.testing.assert_allclose(v["x24"].vector(), expected.vector(), atol=1e-6)
    c = sm.joint_covariance(["x24"])
    assert c.shape == (3, 3) and np.all(np.linalg.eigvalsh(c) > 0)


def test_error_kinds_carry_the_command_lines_messages(tmp_path):
    with pytest.raises(fgrcl.ConfigError, match=r"association\.p_d"):
        fgrcl.Config.default(["association.p_d=1.5"])
    with pytest.raises(fgrcl.ConfigError, match="registered: "):
        fgrcl.Solver("no-such-solver")
    with pytest.raises(fgrcl.ConfigError, match=r'solver levenberg-marquardt: config: invalid type: string "many"'):
        fgrcl.Solver("levenberg-marquardt", max_iterations="many")
    bad = tmp_path / "bad.g2o"
    bad.write_text("VERTEX_SE2 0 0 0 0\nEDGE_SE2 0 1 nope\n")
    with pytest.raises(fgrcl.InputError, match=r"bad.g2o:2"):
        fgrcl.read_g2o(str(bad))
    with pytest.raises(fgrcl.InputError, match="factor between_pose2"):
        fgrcl.Factor("between_pose2", ["x0"], z=fgrcl.Pose2())
    with pytest.raises(fgrcl.InputError, match="key `x:y:z`"):
        fgrcl.Values().insert("x:y:z", fgrcl.Pose2())
    g = fgrcl.FactorGraph()
    g.add(fgrcl.Factor("between_pose2", ["x0", "x1"], z=fgrcl.Pose2(1, 0, 0)))
    v = fgrcl.Values({"x0": fgrcl.Pose2(), "x1": fgrcl.Pose2()})
    with pytest.raises(fgrcl.SolveError):
        fgrcl.optimize(g, v, "gauss-newton")
    assert issubclass(fgrcl.SolveError, fgrcl.FgrclError) and issubclass(fgrcl.FgrclError, Exception)
