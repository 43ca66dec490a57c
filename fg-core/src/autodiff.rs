//! Forward-mode automatic differentiation for typed models (feature `autodiff`, on
//! `num-dual`'s dual vectors).
//!
//! A model written once, generic over a [`Real`] scalar ([`AutoDiff::residual_ad`]), gets its
//! Jacobian blocks from [`evaluate`]: for each variable `x_k` in turn, `x_k ⊕ δ` is formed with
//! `δ` the dual parts (`R (I + ⌊δ_ω⌋×)`, `t + R δ_v` for a pose: the canonical retraction to
//! first order, which is all a dual number keeps), the other variables as constants, and row `i`
//! of block `k` is the derivative part of `r_i`. One pass per variable, each carrying as many
//! derivative directions as that variable's tangent dimension.

use nalgebra::{Matrix3, RealField, SMatrix, SVector, Vector2, Vector3};
pub use num_dual::DualSVec64;
use num_dual::{Derivative, DualVec};

use crate::manifold::{Point2, Point3, Pose2, Pose3, PoseChart, Rot3};
use crate::typed::{Fixed, Inputs, Jacobians, Model, Vars};

/// A scalar a residual can be written over: `f64`, or a dual number.
pub trait Real: RealField + Copy {
    /// The constant `x`.
    fn c(x: f64) -> Self {
        nalgebra::convert(x)
    }
}

impl<T: RealField + Copy> Real for T {}

/// A variable that autodiff can perturb: its value over a scalar `T`.
pub trait Lift: Fixed {
    type Lifted<T: Real>: Clone + std::fmt::Debug;
    /// The dual scalar of this variable's pass: one derivative direction per tangent axis.
    type Dual: Real;
    fn constant<T: Real>(&self) -> Self::Lifted<T>;
    /// `x ⊕ δ`, `δ` the dual parts.
    fn seeded(&self) -> Self::Lifted<Self::Dual>;
    /// The block `∂r/∂δ` from the derivative parts of `r`.
    fn block<const R: usize>(r: &SVector<Self::Dual, R>) -> Self::Block<R>;
    /// The real parts of `r`.
    fn value<const R: usize>(r: &SVector<Self::Dual, R>) -> SVector<f64, R>;
}

fn seed<const N: usize>(i: usize) -> DualSVec64<N> {
    DualSVec64::<N>::from_re(0.0).derivative(i)
}

/// The dual number `re + Σ d_k ε_k`.
fn dual<const N: usize>(re: f64, d: [f64; N]) -> DualSVec64<N> {
    DualVec::new(re, Derivative::some(SVector::from(d)))
}

/// `R (I + ⌊ω⌋×)` with `ω` the dual parts `0..3`, its derivatives written out: with
/// `(j, a, b)` cyclic, column `j` of `R ⌊ω⌋×` is `R (ω × e_j) = ω_b R e_a − ω_a R e_b`.
fn rotation_seed<const N: usize>(r: &Matrix3<f64>) -> Matrix3<DualSVec64<N>> {
    Matrix3::from_fn(|i, j| {
        let (a, b) = ((j + 1) % 3, (j + 2) % 3);
        let mut d = [0.0; N];
        d[a] = -r[(i, b)];
        d[b] = r[(i, a)];
        dual(r[(i, j)], d)
    })
}

fn rows<const R: usize, const N: usize>(r: &SVector<DualSVec64<N>, R>) -> SMatrix<f64, R, N> {
    let mut b = SMatrix::<f64, R, N>::zeros();
    for i in 0..R {
        if let Some(d) = &r[i].eps.0 {
            for k in 0..N {
                b[(i, k)] = d[k];
            }
        }
    }
    b
}

fn re<const R: usize, const N: usize>(r: &SVector<DualSVec64<N>, R>) -> SVector<f64, R> {
    r.map(|d| d.re)
}

fn lift_matrix<T: Real>(m: &Matrix3<f64>) -> Matrix3<T> {
    m.map(T::c)
}

fn lift_vector<T: Real, const N: usize>(v: &SVector<f64, N>) -> SVector<T, N> {
    v.map(T::c)
}

/// `⌊w⌋×`.
pub fn skew<T: Real>(w: &Vector3<T>) -> Matrix3<T> {
    let z = T::zero();
    Matrix3::new(z, -w.z, w.y, w.z, z, -w.x, -w.y, w.x, z)
}

/// `A B`, written out (nalgebra's generic product is slow on dual numbers).
pub fn mul3<T: Real>(a: &Matrix3<T>, b: &Matrix3<T>) -> Matrix3<T> {
    Matrix3::from_fn(|i, j| a[(i, 0)] * b[(0, j)] + a[(i, 1)] * b[(1, j)] + a[(i, 2)] * b[(2, j)])
}

/// `Aᵀ B`, written out.
pub fn mul3_tn<T: Real>(a: &Matrix3<T>, b: &Matrix3<T>) -> Matrix3<T> {
    Matrix3::from_fn(|i, j| a[(0, i)] * b[(0, j)] + a[(1, i)] * b[(1, j)] + a[(2, i)] * b[(2, j)])
}

/// `A v`, written out.
pub fn mulv<T: Real>(a: &Matrix3<T>, v: &Vector3<T>) -> Vector3<T> {
    Vector3::from_fn(|i, _| a[(i, 0)] * v.x + a[(i, 1)] * v.y + a[(i, 2)] * v.z)
}

/// `Aᵀ v`, written out.
pub fn mulv_t<T: Real>(a: &Matrix3<T>, v: &Vector3<T>) -> Vector3<T> {
    Vector3::from_fn(|i, _| a[(0, i)] * v.x + a[(1, i)] * v.y + a[(2, i)] * v.z)
}

/// A pose over a scalar `T`: `p ↦ R p + t`.
#[derive(Clone, Debug)]
pub struct Pose3Of<T: Real> {
    pub rot: Matrix3<T>,
    pub t: Vector3<T>,
}

impl<T: Real> Pose3Of<T> {
    pub fn compose(&self, o: &Self) -> Self {
        Self {
            rot: mul3(&self.rot, &o.rot),
            t: mulv(&self.rot, &o.t) + self.t,
        }
    }
    pub fn inverse(&self) -> Self {
        let rt = self.rot.transpose();
        Self {
            t: -mulv(&rt, &self.t),
            rot: rt,
        }
    }
    /// `T⁻¹ S = (Rᵀ R_s, Rᵀ (t_s − t))`.
    pub fn between(&self, o: &Self) -> Self {
        Self {
            rot: mul3_tn(&self.rot, &o.rot),
            t: mulv_t(&self.rot, &(o.t - self.t)),
        }
    }
    /// `Log(T) = [ω; Jl(ω)⁻¹ t]`.
    pub fn log(&self) -> SVector<T, 6> {
        let w = so3_log(&self.rot);
        let t2 = w.norm_squared();
        let c = if t2 < T::c(2.5e-3) {
            T::c(1.0 / 12.0) + t2 / T::c(720.0) + t2 * t2 / T::c(30240.0)
        } else {
            let t = t2.sqrt();
            T::one() / t2 - (t * T::c(0.5)).cos() / (t * T::c(0.5)).sin() / (t * T::c(2.0))
        };
        // Jl⁻¹ t = t − ½ ω × t + c ω × (ω × t).
        let wt = w.cross(&self.t);
        let v = self.t - wt * T::c(0.5) + w.cross(&wt) * c;
        SVector::<T, 6>::new(w.x, w.y, w.z, v.x, v.y, v.z)
    }
    /// The chart coordinates of a relative pose (see [`PoseChart`]).
    pub fn chart(&self, chart: PoseChart) -> SVector<T, 6> {
        match chart {
            PoseChart::Lie => self.log(),
            PoseChart::Product => {
                let w = so3_log(&self.rot);
                SVector::<T, 6>::new(w.x, w.y, w.z, self.t.x, self.t.y, self.t.z)
            }
        }
    }
}

/// `Log(R)` through the unit quaternion (Shepperd's branch by the largest diagonal), with the
/// series `2 v/w (1 − |v|²/(3 w²))` near the identity.
pub fn so3_log<T: Real>(m: &Matrix3<T>) -> Vector3<T> {
    let (one, two, quarter) = (T::one(), T::c(2.0), T::c(0.25));
    let tr = m[(0, 0)] + m[(1, 1)] + m[(2, 2)];
    let (w, x, y, z) = if tr > T::zero() {
        let s = (tr + one).sqrt() * two;
        let q = (
            s * quarter,
            m[(2, 1)] - m[(1, 2)],
            m[(0, 2)] - m[(2, 0)],
            m[(1, 0)] - m[(0, 1)],
        );
        (q.0, q.1 / s, q.2 / s, q.3 / s)
    } else if m[(0, 0)] > m[(1, 1)] && m[(0, 0)] > m[(2, 2)] {
        let s = (one + m[(0, 0)] - m[(1, 1)] - m[(2, 2)]).sqrt() * two;
        let w = (m[(2, 1)] - m[(1, 2)]) / s;
        (
            w,
            s * quarter,
            (m[(0, 1)] + m[(1, 0)]) / s,
            (m[(0, 2)] + m[(2, 0)]) / s,
        )
    } else if m[(1, 1)] > m[(2, 2)] {
        let s = (one + m[(1, 1)] - m[(0, 0)] - m[(2, 2)]).sqrt() * two;
        let w = (m[(0, 2)] - m[(2, 0)]) / s;
        (
            w,
            (m[(0, 1)] + m[(1, 0)]) / s,
            s * quarter,
            (m[(1, 2)] + m[(2, 1)]) / s,
        )
    } else {
        let s = (one + m[(2, 2)] - m[(0, 0)] - m[(1, 1)]).sqrt() * two;
        let w = (m[(1, 0)] - m[(0, 1)]) / s;
        (
            w,
            (m[(0, 2)] + m[(2, 0)]) / s,
            (m[(1, 2)] + m[(2, 1)]) / s,
            s * quarter,
        )
    };
    let sign = if w < T::zero() { -one } else { one };
    let (w, v) = (w * sign, Vector3::new(x, y, z) * sign);
    let n2 = v.norm_squared();
    if n2 < T::c(1e-16) {
        v * (two / w * (one - n2 / (T::c(3.0) * w * w)))
    } else {
        let n = n2.sqrt();
        v * (two * n.atan2(w) / n)
    }
}

impl Lift for Pose3 {
    type Lifted<T: Real> = Pose3Of<T>;
    type Dual = DualSVec64<6>;
    fn constant<T: Real>(&self) -> Pose3Of<T> {
        Pose3Of {
            rot: lift_matrix(&self.rot.matrix()),
            t: lift_vector(&self.t),
        }
    }
    fn seeded(&self) -> Pose3Of<DualSVec64<6>> {
        let r = self.rot.matrix();
        Pose3Of {
            rot: rotation_seed(&r),
            t: Vector3::from_fn(|i, _| {
                dual(self.t[i], [0.0, 0.0, 0.0, r[(i, 0)], r[(i, 1)], r[(i, 2)]])
            }),
        }
    }
    fn block<const R: usize>(r: &SVector<DualSVec64<6>, R>) -> SMatrix<f64, R, 6> {
        rows(r)
    }
    fn value<const R: usize>(r: &SVector<Self::Dual, R>) -> SVector<f64, R> {
        re(r)
    }
}

impl Lift for Rot3 {
    type Lifted<T: Real> = Matrix3<T>;
    type Dual = DualSVec64<3>;
    fn constant<T: Real>(&self) -> Matrix3<T> {
        lift_matrix(&self.matrix())
    }
    fn seeded(&self) -> Matrix3<DualSVec64<3>> {
        rotation_seed(&self.matrix())
    }
    fn block<const R: usize>(r: &SVector<DualSVec64<3>, R>) -> SMatrix<f64, R, 3> {
        rows(r)
    }
    fn value<const R: usize>(r: &SVector<Self::Dual, R>) -> SVector<f64, R> {
        re(r)
    }
}

/// A planar pose over a scalar `T`.
#[derive(Clone, Debug)]
pub struct Pose2Of<T: Real> {
    pub t: Vector2<T>,
    pub theta: T,
}

impl Lift for Pose2 {
    type Lifted<T: Real> = Pose2Of<T>;
    type Dual = DualSVec64<3>;
    fn constant<T: Real>(&self) -> Pose2Of<T> {
        Pose2Of {
            t: lift_vector(&self.t),
            theta: T::c(self.theta),
        }
    }
    fn seeded(&self) -> Pose2Of<DualSVec64<3>> {
        let x = self.constant::<DualSVec64<3>>();
        let (s, c) = self.theta.sin_cos();
        let (s, c) = (DualSVec64::<3>::c(s), DualSVec64::<3>::c(c));
        let (vx, vy) = (seed::<3>(0), seed::<3>(1));
        Pose2Of {
            t: x.t + Vector2::new(c * vx - s * vy, s * vx + c * vy),
            theta: x.theta + seed(2),
        }
    }
    fn block<const R: usize>(r: &SVector<DualSVec64<3>, R>) -> SMatrix<f64, R, 3> {
        rows(r)
    }
    fn value<const R: usize>(r: &SVector<Self::Dual, R>) -> SVector<f64, R> {
        re(r)
    }
}

macro_rules! lift_point {
    ($t:ty, $n:literal) => {
        impl Lift for $t {
            type Lifted<T: Real> = SVector<T, $n>;
            type Dual = DualSVec64<$n>;
            fn constant<T: Real>(&self) -> SVector<T, $n> {
                lift_vector(self)
            }
            fn seeded(&self) -> SVector<DualSVec64<$n>, $n> {
                SVector::<DualSVec64<$n>, $n>::from_fn(|i, _| {
                    DualVec::new(
                        self[i],
                        Derivative::derivative_generic(nalgebra::Const::<$n>, nalgebra::U1, i),
                    )
                })
            }
            fn block<const R: usize>(r: &SVector<DualSVec64<$n>, R>) -> SMatrix<f64, R, $n> {
                rows(r)
            }
            fn value<const R: usize>(r: &SVector<DualSVec64<$n>, R>) -> SVector<f64, R> {
                re(r)
            }
        }
    };
}
lift_point!(Point2, 2);
lift_point!(Point3, 3);

/// The variables of an autodiff model, all [`Lift`].
pub trait LiftVars: Vars {
    type Lifted<T: Real>;
    fn constants<T: Real>(x: &Self::Refs<'_>) -> Self::Lifted<T>;
    /// Every block, one pass per variable, and the residual (the first pass's real parts).
    fn jacobians<F: Generic<Self, R>, const R: usize>(
        f: &F,
        x: &Self::Refs<'_>,
        out: &mut Self::Blocks<R>,
    ) -> SVector<f64, R>;
}

impl<A: Lift> LiftVars for (A,) {
    type Lifted<T: Real> = (A::Lifted<T>,);
    fn constants<T: Real>(x: &(&A,)) -> (A::Lifted<T>,) {
        (x.0.constant(),)
    }
    fn jacobians<F: Generic<Self, R>, const R: usize>(
        f: &F,
        x: &Self::Refs<'_>,
        out: &mut Self::Blocks<R>,
    ) -> SVector<f64, R> {
        let r = f.at((x.0.seeded(),));
        out.0 = A::block(&r);
        A::value(&r)
    }
}

impl<A: Lift, B: Lift> LiftVars for (A, B) {
    type Lifted<T: Real> = (A::Lifted<T>, B::Lifted<T>);
    fn constants<T: Real>(x: &(&A, &B)) -> Self::Lifted<T> {
        (x.0.constant(), x.1.constant())
    }
    fn jacobians<F: Generic<Self, R>, const R: usize>(
        f: &F,
        x: &Self::Refs<'_>,
        out: &mut Self::Blocks<R>,
    ) -> SVector<f64, R> {
        let r = f.at((x.0.seeded(), x.1.constant()));
        out.0 = A::block(&r);
        out.1 = B::block(&f.at((x.0.constant(), x.1.seeded())));
        A::value(&r)
    }
}

impl<A: Lift, B: Lift, C: Lift> LiftVars for (A, B, C) {
    type Lifted<T: Real> = (A::Lifted<T>, B::Lifted<T>, C::Lifted<T>);
    fn constants<T: Real>(x: &(&A, &B, &C)) -> Self::Lifted<T> {
        (x.0.constant(), x.1.constant(), x.2.constant())
    }
    fn jacobians<F: Generic<Self, R>, const R: usize>(
        f: &F,
        x: &Self::Refs<'_>,
        out: &mut Self::Blocks<R>,
    ) -> SVector<f64, R> {
        let r = f.at((x.0.seeded(), x.1.constant(), x.2.constant()));
        out.0 = A::block(&r);
        out.1 = B::block(&f.at((x.0.constant(), x.1.seeded(), x.2.constant())));
        out.2 = C::block(&f.at((x.0.constant(), x.1.constant(), x.2.seeded())));
        A::value(&r)
    }
}

/// A residual over any [`Real`] on the lifted variables `L` (what [`LiftVars`] calls).
pub trait Generic<L: ?Sized, const R: usize> {
    fn at<T: Real>(&self, x: <L as LiftVars>::Lifted<T>) -> SVector<T, R>
    where
        L: LiftVars;
}

impl<M: AutoDiff<R>, const R: usize> Generic<M::Vars, R> for M {
    fn at<T: Real>(&self, x: <M::Vars as LiftVars>::Lifted<T>) -> SVector<T, R> {
        self.residual_ad(x)
    }
}

/// A model whose residual is written once over any [`Real`]; its [`Model::residual`] is
/// `fg_core::autodiff::evaluate(self, x, j)`.
pub trait AutoDiff<const R: usize>: Model<Residual = SVector<f64, R>, Vars: LiftVars> {
    fn residual_ad<T: Real>(&self, x: <Self::Vars as LiftVars>::Lifted<T>) -> SVector<T, R>;
}

/// The residual at `x` and, when `j` is given, its Jacobian blocks by forward-mode autodiff.
pub fn evaluate<M: AutoDiff<R>, const R: usize>(
    m: &M,
    x: Inputs<'_, M>,
    j: Option<&mut Jacobians<M>>,
) -> SVector<f64, R> {
    match j {
        Some(j) => M::Vars::jacobians(m, &x, j),
        None => m.residual_ad(M::Vars::constants::<f64>(&x)),
    }
}
