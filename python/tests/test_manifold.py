"""Every manifold operation of Pose2, Rot3 and Pose3 against the Rust results
(fixtures/manifold_ops.json, written and checked by the Rust test `manifold_fixture`)."""

import json

import numpy as np
import pytest

import fgrcl
from conftest import FIXTURES

OPS = json.loads((FIXTURES / "manifold_ops.json").read_text())
TOL = 1e-12


def close(a, b):
    np.testing.assert_allclose(np.asarray(a, float), np.asarray(b, float), rtol=0, atol=TOL)


def pose3(d):
    return fgrcl.Pose3(np.array(d["rotation"]), d["translation"])


def close_group_ops(cls, a, b, o, coords):
    """compose (also as `*`), inverse, between, retract, local, log and exp against `o`, the
    group elements compared through `coords`."""
    close(coords(a.compose(b)), o["compose"])
    close(coords(a * b), o["compose"])
    close(coords(a.inverse()), o["inverse"])
    close(coords(a.between(b)), o["between"])
    close(coords(a.retract(o["delta"])), o["retract"])
    close(a.local(b), o["local"])
    close(a.log(), o["log"])
    close(coords(cls.exp(o["delta"])), o["exp"])


def test_pose2_operations():
    o = OPS["pose2"]
    a, b = fgrcl.Pose2(*o["a"]), fgrcl.Pose2(*o["b"])
    close_group_ops(fgrcl.Pose2, a, b, o, fgrcl.Pose2.vector)
    close(a.transform_from(o["point"]), o["transform_from"])
    close(a.transform_to(o["point"]), o["transform_to"])
    m = a.matrix()
    close(m[:2, 2], o["a"][:2])
    close(fgrcl.Pose2.from_matrix(m).vector(), o["a"])
    close((a.matrix() @ b.matrix()), a.compose(b).matrix())


def test_rot3_operations():
    o = OPS["rot3"]
    a, b = fgrcl.Rot3.rpy(*o["a_rpy"]), fgrcl.Rot3.rpy(*o["b_rpy"])
    close(a.matrix(), o["a"])
    close(b.matrix(), o["b"])
    close(a.quaternion(), o["quaternion"])
    close(fgrcl.Rot3.from_quaternion(*o["quaternion"]).matrix(), o["a"])
    close(fgrcl.Rot3(np.array(o["a"])).matrix(), o["a"])
    close_group_ops(fgrcl.Rot3, a, b, o, fgrcl.Rot3.matrix)
    close(a.rotate(o["point"]), o["rotate"])
    close(a.unrotate(o["point"]), o["unrotate"])


def test_pose3_operations():
    o, r = OPS["pose3"], OPS["rot3"]
    a = fgrcl.Pose3(fgrcl.Rot3.rpy(*r["a_rpy"]), o["a_t"])
    b = fgrcl.Pose3(fgrcl.Rot3.rpy(*r["b_rpy"]), o["b_t"])
    for name, got in [("compose", a.compose(b)), ("inverse", a.inverse()),
                      ("between", a.between(b)), ("retract", a.retract(o["delta"])),
                      ("exp", fgrcl.Pose3.exp(o["delta"]))]:
        close(got.rotation().matrix(), o[name]["rotation"])
        close(got.translation(), o[name]["translation"])
    close(a.local(b), o["local"])
    close(a.log(), o["log"])
    close(a.transform_from(o["point"]), o["transform_from"])
    close(a.transform_to(o["point"]), o["transform_to"])
    close(fgrcl.Pose3.from_matrix(a.matrix()).matrix(), a.matrix())
    close(a.matrix() @ b.matrix(), (a * b).matrix())
    close(pose3(o["compose"]).matrix(), a.compose(b).matrix())


def test_retract_local_round_trip_and_equality():
    a, b = fgrcl.Pose2(1, 2, 3), fgrcl.Pose2(-1, 0.5, -3)
    close(a.retract(a.local(b)).vector(), b.vector())
    assert a == fgrcl.Pose2(1, 2, 3) and a != b
    import pickle
    assert pickle.loads(pickle.dumps(a)) == a


def test_bad_manifold_inputs_raise():
    with pytest.raises(fgrcl.InputError, match="not a rotation"):
        fgrcl.Rot3(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(fgrcl.InputError, match="expected 6 numbers"):
        fgrcl.Pose3().retract([1, 2, 3])
    with pytest.raises(fgrcl.InputError, match="finite"):
        fgrcl.Pose2(float("nan"), 0, 0)
