//! Discretisation of continuous dynamics over one sampling period.

use nalgebra::{SMatrix, SVector};

use crate::{ContinuousLinearization, Dynamics, Error, Linearization, Model, Number};

/// How continuous dynamics become a one-step predictor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Integrator {
    /// Explicit Euler with `substeps` equal steps per sampling period.
    Euler {
        /// Steps per sampling period, at least 1.
        substeps: usize,
    },
    /// The classical fourth-order Runge-Kutta method with `substeps` equal
    /// steps per sampling period.
    Rk4 {
        /// Steps per sampling period, at least 1.
        substeps: usize,
    },
    /// The user's function already is the predictor `x(k+1) = F(x(k), u(k))`.
    Discrete,
}

impl Integrator {
    /// Checks the number of substeps.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] when `substeps` is zero or above
    /// [`crate::MAX_SUBSTEPS`].
    pub fn validate(&self) -> Result<(), Error> {
        match *self {
            Integrator::Euler { substeps } | Integrator::Rk4 { substeps }
                if substeps > crate::MAX_SUBSTEPS =>
            {
                Err(Error::InvalidSetting {
                    name: "substeps",
                    value: format!("{substeps} (limit {})", crate::MAX_SUBSTEPS),
                    reason: "more integration steps per sampling period than any integrator accepts",
                })
            }
            Integrator::Euler { substeps } | Integrator::Rk4 { substeps } if substeps == 0 => {
                Err(Error::InvalidSetting {
                    name: "substeps",
                    value: "0".into(),
                    reason: "an integrator needs at least one step per sampling period",
                })
            }
            _ => Ok(()),
        }
    }

    /// Advances `x` over `duration` seconds with `u` held constant.
    ///
    /// For [`Integrator::Discrete`], `f` is the predictor itself and
    /// `duration` is ignored.
    pub fn integrate<D, F, const NX: usize, const NU: usize>(
        &self,
        f: F,
        x: &SVector<D, NX>,
        u: &SVector<D, NU>,
        duration: f64,
    ) -> SVector<D, NX>
    where
        D: Number,
        F: Fn(&SVector<D, NX>, &SVector<D, NU>) -> SVector<D, NX>,
    {
        match *self {
            Integrator::Discrete => f(x, u),
            Integrator::Euler { substeps } => euler(f, x, u, duration, substeps),
            Integrator::Rk4 { substeps } => rk4(f, x, u, duration, substeps),
        }
    }
}

/// Explicit Euler: `substeps` steps of `h = duration / substeps`.
pub fn euler<D, F, const NX: usize, const NU: usize>(
    f: F,
    x: &SVector<D, NX>,
    u: &SVector<D, NU>,
    duration: f64,
    substeps: usize,
) -> SVector<D, NX>
where
    D: Number,
    F: Fn(&SVector<D, NX>, &SVector<D, NU>) -> SVector<D, NX>,
{
    let n = substeps.max(1);
    let h = D::from(duration / n as f64);
    let mut state = *x;
    for _ in 0..n {
        let k = f(&state, u);
        state += k * h;
    }
    state
}

/// Classical RK4: `substeps` steps of `h = duration / substeps`.
pub fn rk4<D, F, const NX: usize, const NU: usize>(
    f: F,
    x: &SVector<D, NX>,
    u: &SVector<D, NU>,
    duration: f64,
    substeps: usize,
) -> SVector<D, NX>
where
    D: Number,
    F: Fn(&SVector<D, NX>, &SVector<D, NU>) -> SVector<D, NX>,
{
    let n = substeps.max(1);
    let h = duration / n as f64;
    // Scaled by plain f64 (`D: Mul<f64>`): on dual numbers that skips a
    // dual-by-dual product per element and stage.
    let axpy = |x: &SVector<D, NX>, k: &SVector<D, NX>, a: f64| {
        SVector::<D, NX>::from_fn(|i, _| x[i] + k[i] * a)
    };
    let mut state = *x;
    for _ in 0..n {
        let k1 = f(&state, u);
        let k2 = f(&axpy(&state, &k1, 0.5 * h), u);
        let k3 = f(&axpy(&state, &k2, 0.5 * h), u);
        let k4 = f(&axpy(&state, &k3, h), u);
        for i in 0..NX {
            state[i] += (k1[i] + (k2[i] + k3[i]) * 2.0 + k4[i]) * (h / 6.0);
        }
    }
    state
}

/// One RK4 stage's sensitivity update over the columns of `p` (`C` of
/// them): with the slope `k_j = A p_j` (plus `b_j` for the inputs'
/// columns), `n_j += wn k_j` and `p_j = s_j + wp k_j`, each `p_j`
/// overwritten once its slope is known.
///
/// The columns go in groups of four whose sums run side by side along
/// `A`'s columns, so that no addition waits on the one before (a column
/// at a time, every addition waits on the last). Each sum takes `A`'s
/// columns in order and then `b_j`, the order of nalgebra's `A * P + B`,
/// so the results are the same bits.
#[inline(always)]
fn stage_sensitivity<const NX: usize, const C: usize>(
    stage: &Slope<'_, NX, C>,
    p: &mut SMatrix<f64, NX, C>,
    n: &mut SMatrix<f64, NX, C>,
) {
    const GROUP: usize = 4;
    let full = C / GROUP * GROUP;
    for first in (0..full).step_by(GROUP) {
        columns::<NX, C, GROUP>(stage, p, n, first);
    }
    for first in full..C {
        columns::<NX, C, 1>(stage, p, n, first);
    }
}

/// What one RK4 stage's sensitivity update reads: `A`, the inputs' `B`
/// (none for the states' columns), the step's sensitivity `s` and the
/// weights `[wn, wp]`.
struct Slope<'a, const NX: usize, const C: usize> {
    a: &'a SMatrix<f64, NX, NX>,
    b: Option<&'a SMatrix<f64, NX, C>>,
    s: &'a SMatrix<f64, NX, C>,
    weights: [f64; 2],
}

/// [`stage_sensitivity`] over the `G` columns from `first`.
#[inline(always)]
fn columns<const NX: usize, const C: usize, const G: usize>(
    stage: &Slope<'_, NX, C>,
    p: &mut SMatrix<f64, NX, C>,
    n: &mut SMatrix<f64, NX, C>,
    first: usize,
) {
    let Slope {
        a,
        b,
        s,
        weights: [wn, wp],
    } = *stage;
    let a = a.as_slice();
    let p = p.as_mut_slice();
    let (s, n) = (s.as_slice(), n.as_mut_slice());
    let mut acc = [[0.0; NX]; G];
    // The group's columns, read before any of them is overwritten.
    let pg: [[f64; NX]; G] = std::array::from_fn(|c| {
        p[(first + c) * NX..(first + c + 1) * NX]
            .try_into()
            .expect("a column")
    });
    for m in 0..NX {
        let am: &[f64; NX] = a[m * NX..(m + 1) * NX].try_into().expect("a column");
        for (sum, pc) in acc.iter_mut().zip(&pg) {
            let pm = pc[m];
            for r in 0..NX {
                sum[r] += am[r] * pm;
            }
        }
    }
    for (c, sum) in acc.iter_mut().enumerate() {
        let j = first + c;
        let col = j * NX..(j + 1) * NX;
        if let Some(b) = b {
            let bj: &[f64; NX] = b.as_slice()[col.clone()].try_into().expect("a column");
            for r in 0..NX {
                sum[r] += bj[r];
            }
        }
        let nj: &mut [f64; NX] = (&mut n[col.clone()]).try_into().expect("a column");
        for r in 0..NX {
            nj[r] += sum[r] * wn;
        }
        let sj: &[f64; NX] = s[col.clone()].try_into().expect("a column");
        let pj: &mut [f64; NX] = (&mut p[col]).try_into().expect("a column");
        for r in 0..NX {
            pj[r] = sj[r] + sum[r] * wp;
        }
    }
}

/// Explicit Euler over `substeps` steps with its exact Jacobians, from the
/// continuous dynamics' value and Jacobians at each step: the sensitivities
/// `S = d x / d (x0, u)` follow `S <- S + h (A S + [0 B])`.
///
/// The result is the derivative of [`euler`] itself (the same as dual
/// numbers through it, to rounding), for dynamics whose Jacobian is cheaper
/// by hand than by dual numbers.
pub fn euler_linearization<F, const NX: usize, const NU: usize>(
    f: F,
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    duration: f64,
    substeps: usize,
) -> Linearization<NX, NU>
where
    F: Fn(&SVector<f64, NX>, &SVector<f64, NU>) -> ContinuousLinearization<NX, NU>,
{
    let n = substeps.max(1);
    let h = duration / n as f64;
    let mut state = *x;
    let mut sx = SMatrix::<f64, NX, NX>::identity();
    let mut su = SMatrix::<f64, NX, NU>::zeros();
    for _ in 0..n {
        let l = f(&state, u);
        let (kx, ku) = (l.a * sx, l.a * su + l.b);
        state += l.derivative * h;
        sx += kx * h;
        su += ku * h;
    }
    Linearization {
        next: state,
        a: sx,
        b: su,
    }
}

/// Classical RK4 over `substeps` steps with its exact Jacobians, from the
/// continuous dynamics' value and Jacobians at each of the method's stages:
/// each stage's slope `k_i` has the sensitivity
/// `A(xi_i) S_i + [0 B(xi_i)]`, where `S_i` is that of the stage's point
/// `xi_i`, and they combine with the method's weights.
///
/// The result is the derivative of [`rk4`] itself (the same as dual
/// numbers through it, to rounding), for dynamics whose Jacobian is cheaper
/// by hand than by dual numbers.
pub fn rk4_linearization<F, const NX: usize, const NU: usize>(
    f: F,
    x: &SVector<f64, NX>,
    u: &SVector<f64, NU>,
    duration: f64,
    substeps: usize,
) -> Linearization<NX, NU>
where
    F: Fn(&SVector<f64, NX>, &SVector<f64, NU>) -> ContinuousLinearization<NX, NU>,
{
    let n = substeps.max(1);
    let h = duration / n as f64;
    let mut state = *x;
    let mut sx = SMatrix::<f64, NX, NX>::identity();
    let mut su = SMatrix::<f64, NX, NU>::zeros();
    for _ in 0..n {
        // Stage i at `state + c_i h k_{i-1}` with sensitivity
        // `S + c_i h dk_{i-1}`.
        let mut point = state;
        let (mut px, mut pu) = (sx, su);
        let (mut nx, mut nu) = (sx, su);
        let mut k = [SVector::<f64, NX>::zeros(); 4];
        for (i, (c, w)) in [(0.5, 1.0), (0.5, 2.0), (1.0, 2.0), (0.0, 1.0)]
            .into_iter()
            .enumerate()
        {
            let l = f(&point, u);
            let (wh, ch) = (w * h / 6.0, c * h);
            let weights = [wh, ch];
            let states = Slope {
                a: &l.a,
                b: None,
                s: &sx,
                weights,
            };
            stage_sensitivity(&states, &mut px, &mut nx);
            let inputs = Slope {
                a: &l.a,
                b: Some(&l.b),
                s: &su,
                weights,
            };
            stage_sensitivity(&inputs, &mut pu, &mut nu);
            k[i] = l.derivative;
            point = SVector::from_fn(|r, _| state[r] + l.derivative[r] * ch);
        }
        // The value by the same operations as `rk4`: with `f`'s values the
        // dynamics' own, the two agree bit for bit.
        for r in 0..NX {
            state[r] += (k[0][r] + (k[1][r] + k[2][r]) * 2.0 + k[3][r]) * (h / 6.0);
        }
        (sx, su) = (nx, nu);
    }
    Linearization {
        next: state,
        a: sx,
        b: su,
    }
}

/// A [`Model`] made from [`Dynamics`] by an [`Integrator`]: the way to get a
/// predictor by hand, without the derive.
#[derive(Clone, Debug)]
pub struct Discretized<F> {
    dynamics: F,
    integrator: Integrator,
    sample_time: f64,
}

impl<F> Discretized<F> {
    /// Discretises `dynamics` over `sample_time` seconds.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] when the sampling time is not positive and
    /// finite, or the integrator has no substeps.
    pub fn new(dynamics: F, integrator: Integrator, sample_time: f64) -> Result<Self, Error> {
        integrator.validate()?;
        if !(sample_time.is_finite() && sample_time > 0.0) {
            return Err(Error::InvalidSetting {
                name: "sample_time",
                value: sample_time.to_string(),
                reason: "the sampling time must be positive and finite",
            });
        }
        Ok(Self {
            dynamics,
            integrator,
            sample_time,
        })
    }

    /// The continuous dynamics.
    pub fn dynamics(&self) -> &F {
        &self.dynamics
    }

    /// The integrator.
    pub fn integrator(&self) -> Integrator {
        self.integrator
    }
}

impl<F: Dynamics<NX, NU>, const NX: usize, const NU: usize> Model<NX, NU> for Discretized<F> {
    fn sample_time(&self) -> f64 {
        self.sample_time
    }

    fn predict<D: Number>(&self, x: &SVector<D, NX>, u: &SVector<D, NU>) -> SVector<D, NX> {
        self.integrator.integrate(
            |x, u| self.dynamics.derivative(x, u),
            x,
            u,
            self.sample_time,
        )
    }
    fn continuous_dynamics(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
    ) -> Option<SVector<f64, NX>> {
        (self.integrator != Integrator::Discrete).then(|| self.dynamics.derivative(x, u))
    }
}
