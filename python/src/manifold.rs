//! `Pose2`, `Pose3` and `Rot3`: the framework's manifold types, immutable, with numpy in and
//! out. Retractions are the framework's canonical ones: right perturbations `x · Exp(δ)`,
//! `δ = [x, y, θ]` for `Pose2` and `[ω; v]` (rotation first) for `Pose3`.

use nalgebra::{Matrix3, SVector, Vector3, Vector6};
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;

use crate::convert::{array1, fixed_of, input_err, matrix_of};

/// A numpy vector returned to Python.
type Array<'py> = Bound<'py, PyArray1<f64>>;

/// `f(v)` for a length-`N` vector `v` given from Python (`what` names it in errors).
fn map_vector<'py, const N: usize>(
    py: Python<'py>,
    v: &Bound<'_, PyAny>,
    what: &str,
    f: impl Fn(SVector<f64, N>) -> SVector<f64, N>,
) -> PyResult<Array<'py>> {
    let v = SVector::<f64, N>::from(fixed_of::<N>(v, what)?);
    Ok(array1(py, f(v).as_slice()))
}

/// What `__reduce__` returns for pickling: a callable and its arguments.
type Reduce<'py, A> = (Bound<'py, PyAny>, A);

fn rows3(m: &Matrix3<f64>) -> Vec<Vec<f64>> {
    (0..3)
        .map(|i| (0..3).map(|j| m[(i, j)]).collect())
        .collect()
}

fn mat3(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Matrix3<f64>> {
    let (r, c, v) = matrix_of(obj, what)?;
    if (r, c) != (3, 3) {
        return Err(input_err(format!(
            "{what}: expected a 3×3 matrix, got {r}×{c}"
        )));
    }
    Ok(Matrix3::from_row_slice(&v))
}

/// The group operations of a manifold class, in one `#[pymethods]` block with the class's own
/// methods: `compose` (`*`), `inverse`, `between`, `exp`, `log`, `retract` and `local`.
///
/// `pose $d` adds a pose's `translation`, `transform_from` and `transform_to` (on points of
/// dimension `$d`).
macro_rules! lie_group {
    ($ty:ident, $inner:ty, $tangent:ident, $n:literal, pose $d:literal, { $($own:tt)* }) => {
        lie_group!($ty, $inner, $tangent, $n, {
            fn translation<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
                array1(py, self.0.t.as_slice())
            }
            /// `R p + t`.
            fn transform_from<'py>(&self, py: Python<'py>, p: &Bound<'_, PyAny>) -> PyResult<Array<'py>> {
                map_vector::<$d>(py, p, "point", |p| self.0.transform_from(&p))
            }
            /// `Rᵀ (p − t)`.
            fn transform_to<'py>(&self, py: Python<'py>, p: &Bound<'_, PyAny>) -> PyResult<Array<'py>> {
                map_vector::<$d>(py, p, "point", |p| self.0.transform_to(&p))
            }
            $($own)*
        });
    };
    ($ty:ident, $inner:ty, $tangent:ident, $n:literal, { $($own:tt)* }) => {
        #[pymethods]
        impl $ty {
            /// `self · other`.
            fn compose(&self, other: &$ty) -> PyResult<Self> {
                Self::checked(self.0.compose(&other.0))
            }
            fn __mul__(&self, other: &$ty) -> PyResult<Self> {
                self.compose(other)
            }
            fn inverse(&self) -> PyResult<Self> {
                Self::checked(self.0.inverse())
            }
            /// `self⁻¹ · other`.
            fn between(&self, other: &$ty) -> PyResult<Self> {
                Self::checked(self.0.between(&other.0))
            }
            /// `Exp(ξ)`.
            #[staticmethod]
            fn exp(xi: &Bound<'_, PyAny>) -> PyResult<Self> {
                Self::checked(<$inner>::exp(&$tangent::from(fixed_of::<$n>(xi, "xi")?)))
            }
            /// `Log(self)`.
            fn log<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
                array1(py, self.0.log().as_slice())
            }
            /// `self · Exp(δ)`.
            fn retract(&self, delta: &Bound<'_, PyAny>) -> PyResult<Self> {
                Self::checked(self.0.retract(&$tangent::from(fixed_of::<$n>(delta, "delta")?)))
            }
            /// `Log(self⁻¹ · other)`, so that `self.retract(self.local(other)) == other`.
            fn local<'py>(&self, py: Python<'py>, other: &$ty) -> Bound<'py, PyArray1<f64>> {
                array1(py, self.0.local(&other.0).as_slice())
            }
            $($own)*
        }

        impl $ty {
            /// The result, refused when it is not finite (an overflow).
            fn checked(x: $inner) -> PyResult<Self> {
                if fg_core::Variable::into_value(x).is_finite() {
                    Ok(Self(x))
                } else {
                    Err(input_err(concat!(stringify!($ty), ": the result is not finite")))
                }
            }
        }
    };
}

/// A planar pose `(x, y, θ)`: rotation by θ then translation.
#[pyclass(module = "fgrcl", frozen, from_py_object)]
#[derive(Clone, Copy, Debug)]
pub struct Pose2(pub fg_core::Pose2);

lie_group!(Pose2, fg_core::Pose2, Vector3, 3, pose 2, {
    #[new]
    #[pyo3(signature = (x = 0.0, y = 0.0, theta = 0.0))]
    fn new(x: f64, y: f64, theta: f64) -> PyResult<Self> {
        if !(x.is_finite() && y.is_finite() && theta.is_finite()) {
            return Err(input_err("Pose2: x, y and theta must be finite"));
        }
        Ok(Self(fg_core::Pose2::new(x, y, theta)))
    }
    /// From a 3×3 homogeneous matrix.
    #[staticmethod]
    fn from_matrix(m: &Bound<'_, PyAny>) -> PyResult<Self> {
        let m = mat3(m, "matrix")?;
        let r = m.fixed_view::<2, 2>(0, 0).into_owned();
        let orth = (r.transpose() * r - nalgebra::Matrix2::identity()).amax();
        let last = (m[(2, 0)].abs() + m[(2, 1)].abs() + (m[(2, 2)] - 1.0).abs()).max(orth);
        if last > 1e-6 || r.determinant() < 0.0 {
            return Err(input_err(format!(
                "matrix: not a homogeneous 2-D pose (rotation block ‖RᵀR − I‖max {orth:.3e}, last row {:?})",
                [m[(2, 0)], m[(2, 1)], m[(2, 2)]]
            )));
        }
        Ok(Self(fg_core::Pose2::new(
            m[(0, 2)],
            m[(1, 2)],
            m[(1, 0)].atan2(m[(0, 0)]),
        )))
    }
    #[getter]
    fn x(&self) -> f64 {
        self.0.t.x
    }
    #[getter]
    fn y(&self) -> f64 {
        self.0.t.y
    }
    #[getter]
    fn theta(&self) -> f64 {
        self.0.theta
    }
    /// `[x, y, θ]`.
    fn vector<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        array1(py, &[self.0.t.x, self.0.t.y, self.0.theta])
    }
    /// The 3×3 homogeneous matrix.
    fn matrix<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let (c, s) = (self.0.theta.cos(), self.0.theta.sin());
        let rows = vec![
            vec![c, -s, self.0.t.x],
            vec![s, c, self.0.t.y],
            vec![0.0, 0.0, 1.0],
        ];
        Ok(PyArray2::from_vec2(py, &rows)?)
    }
    fn __repr__(&self) -> String {
        format!(
            "Pose2(x={}, y={}, theta={})",
            self.0.t.x, self.0.t.y, self.0.theta
        )
    }
    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<Pose2>()
            .map(|o| o.get().0 == self.0)
            .unwrap_or(false)
    }
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Reduce<'py, (f64, f64, f64)>> {
        Ok((
            py.get_type::<Pose2>().into_any(),
            (self.0.t.x, self.0.t.y, self.0.theta),
        ))
    }
});

/// A 3-D rotation (a unit quaternion inside).
#[pyclass(module = "fgrcl", frozen, from_py_object)]
#[derive(Clone, Copy, Debug)]
pub struct Rot3(pub fg_core::Rot3);

lie_group!(Rot3, fg_core::Rot3, Vector3, 3, {
    /// From a 3×3 rotation matrix (the identity without one).
    #[new]
    #[pyo3(signature = (matrix = None))]
    fn new(matrix: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        match matrix {
            None => Ok(Self(fg_core::Rot3::identity())),
            Some(m) => {
                let m = mat3(m, "matrix")?;
                let orth = (m.transpose() * m - Matrix3::identity()).amax();
                if orth > 1e-6 || m.determinant() < 0.0 {
                    return Err(input_err(format!(
                        "matrix: not a rotation (‖RᵀR − I‖max = {orth:.3e}, det = {:.6})",
                        m.determinant()
                    )));
                }
                Ok(Self(fg_core::Rot3::from_matrix(&m)))
            }
        }
    }
    /// From a unit quaternion `w, x, y, z` (normalised; zero refused).
    #[staticmethod]
    fn from_quaternion(w: f64, x: f64, y: f64, z: f64) -> PyResult<Self> {
        let n = (w * w + x * x + y * y + z * z).sqrt();
        if !n.is_finite() || n < 1e-12 {
            return Err(input_err("quaternion: zero or non-finite"));
        }
        fg_core::Rot3::from_quaternion(w, x, y, z)
            .map(Self)
            .ok_or_else(|| input_err("quaternion: zero"))
    }
    /// `Rz(yaw) Ry(pitch) Rx(roll)`.
    #[staticmethod]
    fn rpy(roll: f64, pitch: f64, yaw: f64) -> PyResult<Self> {
        Self::checked(fg_core::Rot3::from_rpy(roll, pitch, yaw))
    }
    /// `[w, x, y, z]`.
    fn quaternion<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        array1(py, &self.0.wxyz())
    }
    fn matrix<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        Ok(PyArray2::from_vec2(py, &rows3(&self.0.matrix()))?)
    }
    /// `R v`.
    fn rotate<'py>(&self, py: Python<'py>, v: &Bound<'_, PyAny>) -> PyResult<Array<'py>> {
        map_vector::<3>(py, v, "vector", |v| self.0.rotate(&v))
    }
    /// `Rᵀ v`.
    fn unrotate<'py>(&self, py: Python<'py>, v: &Bound<'_, PyAny>) -> PyResult<Array<'py>> {
        map_vector::<3>(py, v, "vector", |v| self.0.unrotate(&v))
    }
    fn __repr__(&self) -> String {
        let q = self.0.wxyz();
        format!(
            "Rot3.from_quaternion({}, {}, {}, {})",
            q[0], q[1], q[2], q[3]
        )
    }
    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<Rot3>()
            .map(|o| same_rotation(&o.get().0, &self.0))
            .unwrap_or(false)
    }
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Reduce<'py, (f64, f64, f64, f64)>> {
        let [w, x, y, z] = self.0.wxyz();
        Ok((
            py.get_type::<Rot3>().getattr("from_quaternion")?,
            (w, x, y, z),
        ))
    }
});

/// A 3-D pose `(R, t)`: `x ↦ R x + t`.
#[pyclass(module = "fgrcl", frozen, from_py_object)]
#[derive(Clone, Copy, Debug)]
pub struct Pose3(pub fg_core::Pose3);

lie_group!(Pose3, fg_core::Pose3, Vector6, 6, pose 3, {
    /// From a rotation (a `Rot3` or a 3×3 matrix) and a translation.
    #[new]
    #[pyo3(signature = (rotation = None, translation = None))]
    fn new(
        rotation: Option<&Bound<'_, PyAny>>,
        translation: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let rot = match rotation {
            None => fg_core::Rot3::identity(),
            Some(r) => match r.cast::<Rot3>() {
                Ok(r) => r.get().0,
                Err(_) => Rot3::new(Some(r))?.0,
            },
        };
        let t = match translation {
            None => Vector3::zeros(),
            Some(t) => Vector3::from(fixed_of::<3>(t, "translation")?),
        };
        Self::checked(fg_core::Pose3::new(rot, t))
    }
    /// From a 4×4 homogeneous matrix.
    #[staticmethod]
    fn from_matrix(m: &Bound<'_, PyAny>) -> PyResult<Self> {
        let (r, c, v) = matrix_of(m, "matrix")?;
        if (r, c) != (4, 4) {
            return Err(input_err(format!("matrix: expected 4×4, got {r}×{c}")));
        }
        let py = m.py();
        let rot = numpy::PyArray2::from_vec2(
            py,
            &[v[0..3].to_vec(), v[4..7].to_vec(), v[8..11].to_vec()],
        )?;
        let rot = Rot3::new(Some(rot.as_any()))?.0;
        Ok(Self(fg_core::Pose3::new(
            rot,
            Vector3::new(v[3], v[7], v[11]),
        )))
    }
    fn rotation(&self) -> Rot3 {
        Rot3(self.0.rot)
    }
    /// The 4×4 homogeneous matrix.
    fn matrix<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let r = self.0.rot.matrix();
        let mut rows = rows3(&r);
        for (i, row) in rows.iter_mut().enumerate() {
            row.push(self.0.t[i]);
        }
        rows.push(vec![0.0, 0.0, 0.0, 1.0]);
        Ok(PyArray2::from_vec2(py, &rows)?)
    }
    fn __repr__(&self) -> String {
        let q = self.0.rot.wxyz();
        format!(
            "Pose3(q=[{}, {}, {}, {}], t=[{}, {}, {}])",
            q[0], q[1], q[2], q[3], self.0.t.x, self.0.t.y, self.0.t.z
        )
    }
    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<Pose3>()
            .map(|o| {
                let o = o.get().0;
                same_rotation(&o.rot, &self.0.rot) && o.t == self.0.t
            })
            .unwrap_or(false)
    }
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Reduce<'py, (Rot3, [f64; 3])>> {
        let t = [self.0.t.x, self.0.t.y, self.0.t.z];
        Ok((py.get_type::<Pose3>().into_any(), (Rot3(self.0.rot), t)))
    }
});

/// `q` and `−q` are one rotation.
fn same_rotation(a: &fg_core::Rot3, b: &fg_core::Rot3) -> bool {
    let (p, q) = (a.wxyz(), b.wxyz());
    p == q || p.iter().zip(&q).all(|(x, y)| *x == -*y)
}
