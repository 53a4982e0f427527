//! The extended Kalman filter against the Kalman filter's closed form on
//! linear systems, its convergence on the pendulum from a wrong start, the
//! measurement Jacobians against hand derivatives, and bad input refused
//! by name.

use nmpc_core::estimate::{
    EstimateError, ExtendedKalmanFilter, MeasurementModel, Position, StateSelection,
};
use nmpc_core::nalgebra::{DMatrix, Matrix1, Matrix2, Matrix3, SMatrix, SVector, Vector1, Vector2};
use nmpc_core::{Model, Number};

/// xorshift64* with Box-Muller: a deterministic standard normal stream.
struct Gaussian {
    state: u64,
    spare: Option<f64>,
}

impl Gaussian {
    fn new(seed: u64) -> Self {
        Self {
            state: seed.max(1),
            spare: None,
        }
    }

    /// Uniform in (0, 1].
    fn uniform(&mut self) -> f64 {
        self.state ^= self.state >> 12;
        self.state ^= self.state << 25;
        self.state ^= self.state >> 27;
        let bits = self.state.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11;
        (bits as f64 + 1.0) / (1u64 << 53) as f64
    }

    fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let (u1, u2) = (self.uniform(), self.uniform());
        let r = (-2.0 * u1.ln()).sqrt();
        let phi = 2.0 * std::f64::consts::PI * u2;
        self.spare = Some(r * phi.sin());
        r * phi.cos()
    }

    /// A sample of `N(0, L L')`.
    fn sample<const N: usize>(&mut self, l: &SMatrix<f64, N, N>) -> SVector<f64, N> {
        l * SVector::<f64, N>::from_fn(|_, _| self.normal())
    }
}

/// A factor `L` with `L L' = m`, for a positive
/// semi-definite `m` (from its eigen decomposition, so a singular `m` is
/// fine).
fn factor<const N: usize>(m: &SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
    let eig = DMatrix::from_fn(N, N, |r, c| m[(r, c)]).symmetric_eigen();
    let l = &eig.eigenvectors * DMatrix::from_diagonal(&eig.eigenvalues.map(|l| l.max(0.0).sqrt()));
    SMatrix::from_fn(|r, c| l[(r, c)])
}

/// Three states, linear: an oscillator and a lag driven by its position.
/// Explicit Euler with one substep, so `A = I + T Ac` and `B = T Bc`.
#[derive(Clone, Copy, Debug, Model)]
#[model(states = 3, inputs = 1, dynamics = ode, integrator = euler, substeps = 1, sample_time = 0.1)]
struct Oscillator;

impl Oscillator {
    fn ode<D: Number>(&self, x: &SVector<D, 3>, u: &SVector<D, 1>) -> SVector<D, 3> {
        SVector::from([
            x[1],
            -(x[0] * 2.0) - x[1] * 0.5 + u[0],
            x[0] * 0.4 - x[2] * 0.3,
        ])
    }
}

const T: f64 = 0.1;

fn oscillator_matrices() -> (Matrix3<f64>, SMatrix<f64, 3, 1>) {
    let ac = Matrix3::new(0.0, 1.0, 0.0, -2.0, -0.5, 0.0, 0.4, 0.0, -0.3);
    let bc = SMatrix::<f64, 3, 1>::new(0.0, 1.0, 0.0);
    (Matrix3::identity() + ac * T, bc * T)
}

/// Two linear combinations of the oscillator's states, hand-written (its
/// Jacobian comes from the trait's dual numbers).
#[derive(Clone, Copy, Debug)]
struct Mixed;

const MIXED_C: [[f64; 3]; 2] = [[1.0, 0.0, 1.0], [0.0, 1.0, -0.5]];

impl MeasurementModel<3, 1, 2> for Mixed {
    fn measure<D: Number>(&self, x: &SVector<D, 3>, _u: &SVector<D, 1>) -> SVector<D, 2> {
        SVector::from([
            x[0] * MIXED_C[0][0] + x[1] * MIXED_C[0][1] + x[2] * MIXED_C[0][2],
            x[0] * MIXED_C[1][0] + x[1] * MIXED_C[1][1] + x[2] * MIXED_C[1][2],
        ])
    }
}

/// A double integrator by explicit Euler: position and velocity.
#[derive(Clone, Copy, Debug, Model)]
#[model(states = 2, inputs = 1, dynamics = ode, integrator = euler, substeps = 1, sample_time = 0.1)]
struct DoubleIntegrator;

impl DoubleIntegrator {
    fn ode<D: Number>(&self, x: &SVector<D, 2>, u: &SVector<D, 1>) -> SVector<D, 2> {
        SVector::from([x[1], u[0]])
    }
}

/// The Kalman filter's closed form, written out: prediction, gain by the
/// inverse of the innovation covariance, and the covariance in its short
/// form `(I - K C) P-`.
struct ClosedForm<const NX: usize, const NU: usize, const NY: usize> {
    a: SMatrix<f64, NX, NX>,
    b: SMatrix<f64, NX, NU>,
    c: SMatrix<f64, NY, NX>,
    q: SMatrix<f64, NX, NX>,
    r: SMatrix<f64, NY, NY>,
    x: SVector<f64, NX>,
    p: SMatrix<f64, NX, NX>,
}

impl<const NX: usize, const NU: usize, const NY: usize> ClosedForm<NX, NU, NY> {
    /// One sample; returns the innovation and `v' S^-1 v`.
    fn step(&mut self, u: &SVector<f64, NU>, y: &SVector<f64, NY>) -> (SVector<f64, NY>, f64) {
        let x = self.a * self.x + self.b * u;
        let p = self.a * self.p * self.a.transpose() + self.q;
        let s = self.c * p * self.c.transpose() + self.r;
        let s_inv = s.try_inverse().expect("S invertible");
        let k = p * self.c.transpose() * s_inv;
        let v = y - self.c * x;
        self.x = x + k * v;
        self.p = (SMatrix::<f64, NX, NX>::identity() - k * self.c) * p;
        (v, (v.transpose() * s_inv * v)[0])
    }
}

/// Runs the filter and the closed form side by side for 50 samples on a
/// simulated truth with Gaussian process and measurement noise, and
/// compares state, covariance, innovation and NIS to 1e-12.
fn against_closed_form<const NX: usize, const NY: usize, M, H>(
    model: M,
    measurement: H,
    kf: ClosedForm<NX, 1, NY>,
    truth: SVector<f64, NX>,
    seed: u64,
) where
    M: Model<NX, 1> + Clone,
    H: MeasurementModel<NX, 1, NY>,
{
    let mut kf = kf;
    let mut filter = ExtendedKalmanFilter::builder(model.clone(), measurement)
        .initial_state(kf.x)
        .initial_covariance(kf.p)
        .process_noise(kf.q)
        .measurement_noise(kf.r)
        .build()
        .expect("filter");
    let (lq, lr) = (factor(&kf.q), factor(&kf.r));
    let mut noise = Gaussian::new(seed);
    let mut x = truth;
    let (mut worst_x, mut worst_p) = (0.0f64, 0.0f64);
    for k in 0..50 {
        let u = Vector1::new((0.3 * k as f64).sin());
        x = kf.a * x + kf.b * u + noise.sample(&lq);
        let y = kf.c * x + noise.sample(&lr);
        let (v, nis) = kf.step(&u, &y);
        let est = filter.step(&u, &y).expect("step");
        let dx = (est.state - kf.x).amax() / (1.0 + kf.x.amax());
        let dp = (est.covariance - kf.p).amax() / kf.p.amax();
        worst_x = worst_x.max(dx);
        worst_p = worst_p.max(dp);
        assert!(
            (est.report.innovation - v).amax() <= 1e-12 * (1.0 + v.amax()),
            "step {k}: innovation {} against {v}",
            est.report.innovation
        );
        assert!(
            (est.report.nis - nis).abs() <= 1e-12 * (1.0 + nis),
            "step {k}: NIS {} against {nis}",
            est.report.nis
        );
        assert_eq!(est.state, *filter.state());
        assert_eq!(est.covariance, est.covariance.transpose(), "step {k}");
    }
    assert!(worst_x <= 1e-12, "state differs by {worst_x:e} (relative)");
    assert!(
        worst_p <= 1e-12,
        "covariance differs by {worst_p:e} (relative)"
    );
    // The model's own step is the closed form's A and B.
    let lin = model.linearize(&truth, &Vector1::new(0.7));
    assert!((lin.a - kf.a).amax() <= 1e-15 && (lin.b - kf.b).amax() <= 1e-15);
}

#[test]
fn three_states_mixed_outputs_equal_the_kalman_filter_closed_form() {
    let (a, b) = oscillator_matrices();
    let c = SMatrix::<f64, 2, 3>::from_fn(|i, j| MIXED_C[i][j]);
    let l = Matrix3::new(0.01, 0.0, 0.0, 0.004, 0.02, 0.0, -0.003, 0.002, 0.01);
    let kf = ClosedForm {
        a,
        b,
        c,
        q: l * l.transpose(),
        r: Matrix2::new(0.01, 0.002, 0.002, 0.02),
        x: SVector::from([0.0, 0.0, 0.0]),
        p: Matrix3::new(1.0, 0.1, 0.0, 0.1, 0.5, 0.0, 0.0, 0.0, 0.25),
    };
    against_closed_form(
        Oscillator,
        Mixed,
        kf,
        SVector::from([0.8, -0.4, 0.3]),
        0x5eed_0001,
    );
}

#[test]
fn double_integrator_with_rank_one_process_noise_equals_the_closed_form() {
    // Noise on the acceleration only: Q = G G' s^2, positive semi-definite.
    let g = Vector2::new(0.5 * T * T, T);
    let kf = ClosedForm {
        a: Matrix2::new(1.0, T, 0.0, 1.0),
        b: SMatrix::<f64, 2, 1>::new(0.0, T),
        c: SMatrix::<f64, 1, 2>::new(1.0, 0.0),
        q: g * g.transpose() * 0.04,
        r: Matrix1::new(1e-3),
        x: Vector2::new(0.5, 0.0),
        p: Matrix2::new(0.3, 0.0, 0.0, 1.0),
    };
    against_closed_form(
        DoubleIntegrator,
        StateSelection::<2, 1>::new([0]).expect("selection"),
        kf,
        Vector2::new(0.0, 0.3),
        0x5eed_0002,
    );
}

/// A damped pendulum, `theta'' = -(g/l) sin(theta) - 0.2 theta' + u`, by
/// RK4 over 0.05 s.
#[derive(Clone, Copy, Debug, Model)]
#[model(states = 2, inputs = 1, dynamics = ode, integrator = rk4, substeps = 4, sample_time = 0.05)]
struct Pendulum;

impl Pendulum {
    fn ode<D: Number>(&self, x: &SVector<D, 2>, u: &SVector<D, 1>) -> SVector<D, 2> {
        SVector::from([x[1], -(x[0].sin() * 9.81) - x[1] * 0.2 + u[0]])
    }
}

#[test]
fn pendulum_estimate_converges_from_a_wrong_start_with_the_angle_alone() {
    let q = Matrix2::new(1e-8, 0.0, 0.0, 1e-5);
    let r = Matrix1::new(1e-4);
    let mut filter = ExtendedKalmanFilter::builder(Pendulum, StateSelection::leading().unwrap())
        .initial_state(Vector2::new(0.2, -1.0))
        .initial_covariance(Matrix2::new(1.0, 0.0, 0.0, 4.0))
        .process_noise(q)
        .measurement_noise(r)
        .build()
        .expect("filter");
    let (lq, lr) = (factor(&q), factor(&r));
    let mut noise = Gaussian::new(0x9e37_79b9);
    let mut x = Vector2::new(1.0, 0.5);
    let initial = (filter.state() - x).norm();
    let mut errors = Vec::new();
    let mut nis = Vec::new();
    let mut within_three_sigma = 0;
    for k in 0..200 {
        let u = Vector1::new(0.5 * (0.7 * k as f64 * 0.05).sin());
        x = Pendulum.predict(&x, &u) + noise.sample(&lq);
        let y = Vector1::new(x[0]) + noise.sample(&lr);
        let est = filter.step(&u, &y).expect("step");
        let e = est.state - x;
        errors.push(e);
        nis.push(est.report.nis);
        if k >= 100 {
            let p = est.covariance;
            if e[0].abs() <= 3.0 * p[(0, 0)].sqrt() && e[1].abs() <= 3.0 * p[(1, 1)].sqrt() {
                within_three_sigma += 1;
            }
        }
    }
    let late = |from: usize| {
        errors[from..]
            .iter()
            .map(|e| e.norm())
            .fold(0.0f64, f64::max)
    };
    // The unmeasured velocity is recovered: a twentieth of the initial
    // error after 5 s and throughout the last 5 s.
    assert!(
        late(100) < 0.05 * initial,
        "largest error over the last 5 s: {} (initial {initial})",
        late(100)
    );
    assert!(
        errors[199][1].abs() < 0.05,
        "velocity error {}",
        errors[199][1]
    );
    // The filter is consistent once converged: the NIS averages its
    // chi-square mean of 1 (standard deviation of a 100-sample mean about
    // 0.14), and the errors sit within three standard deviations of the
    // filter's covariance nearly always.
    let mean_nis = nis[100..].iter().sum::<f64>() / 100.0;
    assert!((0.6..1.5).contains(&mean_nis), "mean NIS {mean_nis}");
    assert!(
        within_three_sigma >= 95,
        "{within_three_sigma} of 100 within 3 sigma"
    );
}

#[test]
fn joseph_form_keeps_the_covariance_symmetric_positive_semi_definite() {
    // A nearly exact sensor on a large uncertainty, where the update
    // cancels most of the covariance and rounding is at its worst.
    let mut filter = ExtendedKalmanFilter::builder(Oscillator, Mixed)
        .initial_state(SVector::zeros())
        .initial_covariance(Matrix3::new(1e6, 3e5, 1e3, 3e5, 2e6, -4e4, 1e3, -4e4, 5e5))
        .process_noise(Matrix3::zeros())
        .measurement_noise(Matrix2::new(1e-10, 0.0, 0.0, 1e-10))
        .build()
        .expect("filter");
    for k in 0..100 {
        let u = Vector1::new(k as f64 * 0.01);
        let est = filter
            .step(&u, &Vector2::new(0.1 * k as f64, -0.05))
            .expect("step");
        let p = est.covariance;
        assert_eq!(p, p.transpose(), "step {k}");
        let eig = p.symmetric_eigenvalues();
        assert!(
            eig.min() >= -1e-12 * eig.max().max(1e-30),
            "step {k}: eigenvalues {eig}"
        );
    }
}

/// `y = [sin(x0) x1, x0^2 + u]`, its Jacobian by dual numbers.
struct Nonlinear;

impl MeasurementModel<2, 1, 2> for Nonlinear {
    fn measure<D: Number>(&self, x: &SVector<D, 2>, u: &SVector<D, 1>) -> SVector<D, 2> {
        SVector::from([x[0].sin() * x[1], x[0] * x[0] + u[0]])
    }
}

#[test]
fn measurement_jacobians_match_hand_derivatives() {
    let (x, u) = (Vector2::new(0.7, -1.3), Vector1::new(0.4));
    let lin = Nonlinear.linearize(&x, &u);
    assert_eq!(
        lin.value,
        Vector2::new(0.7f64.sin() * -1.3, 0.7 * 0.7 + 0.4)
    );
    let expected = Matrix2::new(0.7f64.cos() * -1.3, 0.7f64.sin(), 1.4, 0.0);
    assert!((lin.c - expected).amax() <= 1e-15, "{}", lin.c);

    let sel = StateSelection::<3, 3>::new([2, 0, 2]).unwrap();
    let x3 = SVector::from([1.0, 2.0, 3.0]);
    let lin = MeasurementModel::<3, 1, 3>::linearize(&sel, &x3, &u);
    assert_eq!(lin.value, SVector::from([3.0, 1.0, 3.0]));
    let expected = SMatrix::<f64, 3, 3>::new(0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
    assert_eq!(lin.c, expected);
    assert_eq!(sel.indices(), &[2, 0, 2]);
}

fn oscillator_builder()
-> nmpc_core::estimate::ExtendedKalmanFilterBuilder<3, 1, 2, Oscillator, Mixed> {
    ExtendedKalmanFilter::builder(Oscillator, Mixed)
        .initial_state(SVector::zeros())
        .initial_covariance(Matrix3::identity())
        .process_noise(Matrix3::identity() * 1e-3)
        .measurement_noise(Matrix2::identity() * 1e-2)
}

/// The message of `result`'s error, which must contain every fragment.
fn message<T: std::fmt::Debug>(
    result: Result<T, EstimateError>,
    fragments: &[&str],
) -> EstimateError {
    let err = result.expect_err("should be refused");
    let msg = err.to_string();
    for f in fragments {
        assert!(msg.contains(f), "`{msg}` should contain `{f}`");
    }
    err
}

#[test]
fn bad_covariances_and_missing_fields_are_refused_by_name() {
    let err = message(
        oscillator_builder()
            .process_noise(Matrix3::new(1.0, 0.2, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0, 1.0))
            .build(),
        &[
            "`process_noise`",
            "not symmetric",
            "(0, 1) = 0.2",
            "`process_noise` is not symmetric: entry (0, 1) = 0.2 but entry (1, 0) = 0.3",
            "(1, 0) = 0.3",
        ],
    );
    assert!(matches!(
        err,
        EstimateError::NotSymmetric {
            row: 0,
            column: 1,
            ..
        }
    ));
    // Eigenvalues 3 and -1.
    message(
        oscillator_builder()
            .process_noise(Matrix3::new(1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0))
            .build(),
        &["`process_noise`", "positive semi-definite", "-1e0"],
    );
    // Singular: accepted as process noise, refused as measurement noise.
    assert!(
        oscillator_builder()
            .process_noise(Matrix3::zeros())
            .build()
            .is_ok()
    );
    let err = message(
        oscillator_builder()
            .measurement_noise(Matrix2::new(1.0, 1.0, 1.0, 1.0))
            .build(),
        &["`measurement_noise`", "must be positive definite"],
    );
    assert!(matches!(
        err,
        EstimateError::Covariance {
            name: "measurement_noise",
            ..
        }
    ));
    // The guide's message, in full.
    assert_eq!(
        oscillator_builder()
            .measurement_noise(Matrix2::new(1.0, 0.0, 0.0, -1.0))
            .build()
            .unwrap_err()
            .to_string(),
        "`measurement_noise` must be positive definite: its smallest eigenvalue is -1e0 \
         (largest 1e0)"
    );
    message(
        oscillator_builder()
            .initial_covariance(Matrix3::identity() * -1.0)
            .build(),
        &["`initial_covariance`", "positive semi-definite"],
    );
    let mut p = Matrix3::identity();
    p[(2, 1)] = f64::INFINITY;
    let err = message(
        oscillator_builder().initial_covariance(p).build(),
        &["non-finite `initial_covariance`", "entry (2, 1)", "inf"],
    );
    assert_eq!(
        err,
        EstimateError::NonFinite {
            name: "initial_covariance",
            position: Position::Entry(2, 1),
            value: f64::INFINITY
        }
    );
    message(
        oscillator_builder()
            .initial_state(SVector::from([0.0, f64::NAN, 0.0]))
            .build(),
        &["non-finite `initial_state`", "index 1", "NaN"],
    );
    message(
        ExtendedKalmanFilter::builder(Oscillator, Mixed)
            .initial_state(SVector::zeros())
            .initial_covariance(Matrix3::identity())
            .measurement_noise(Matrix2::identity())
            .build(),
        &["`process_noise` is not set: call the builder's `process_noise` before `build`"],
    );
    message(
        StateSelection::<3, 2>::new([0, 3]),
        &["output 1 selects state 3", "the model has 3 states"],
    );
    message(
        StateSelection::<2, 3>::leading(),
        &["output 2 selects state 2"],
    );
}

#[test]
fn bad_measurements_and_inputs_are_refused_and_the_estimate_kept() {
    let mut filter = oscillator_builder().build().unwrap();
    let (u, y) = (Vector1::new(0.1), Vector2::new(0.2, 0.3));
    filter.step(&u, &y).unwrap();
    let (x, p) = (*filter.state(), *filter.covariance());
    message(
        filter.step(&u, &Vector2::new(0.2, f64::NAN)),
        &["non-finite `measurement` at index 1: NaN"],
    );
    message(
        filter.update(&u, &Vector2::new(f64::NEG_INFINITY, 0.0)),
        &["non-finite `measurement` at index 0: -inf"],
    );
    message(
        filter.predict(&Vector1::new(f64::NAN)),
        &["non-finite `input` at index 0"],
    );
    message(
        filter.step_slice(&[0.1, 0.2], &[0.2, 0.3]),
        &["wrong dimension of `input`: expected 1, got 2"],
    );
    message(
        filter.step_slice(&[0.1], &[0.2]),
        &["wrong dimension of `measurement`: expected 2, got 1"],
    );
    message(
        filter.set_measurement_noise(Matrix2::zeros()),
        &["`measurement_noise` must be positive definite"],
    );
    assert_eq!((*filter.state(), *filter.covariance()), (x, p));
    assert_eq!(*filter.measurement_noise(), Matrix2::identity() * 1e-2);
    // The slice form is the same step.
    let mut twin = filter.clone();
    let a = filter.step_slice(&[0.1], &[0.2, 0.3]).unwrap();
    let b = twin.step(&u, &y).unwrap();
    assert_eq!((a.state, a.covariance), (b.state, b.covariance));
}

/// `x+ = sqrt(x) + u`: not finite below zero.
#[derive(Debug)]
struct Root;

impl Model<1, 1> for Root {
    fn sample_time(&self) -> f64 {
        1.0
    }
    fn predict<D: Number>(&self, x: &SVector<D, 1>, u: &SVector<D, 1>) -> SVector<D, 1> {
        SVector::from([x[0].sqrt() + u[0]])
    }
}

#[test]
fn a_model_that_goes_non_finite_is_named_and_the_estimate_kept() {
    let mut filter =
        ExtendedKalmanFilter::builder(Root, StateSelection::<1, 1>::leading().unwrap())
            .initial_state(Vector1::new(-1.0))
            .initial_covariance(Matrix1::new(1.0))
            .process_noise(Matrix1::new(0.0))
            .measurement_noise(Matrix1::new(1.0))
            .build()
            .unwrap();
    let err = message(
        filter.step(&Vector1::new(0.0), &Vector1::new(1.0)),
        &["the predicted state is not finite at index 0: NaN (the estimate is kept as it was)"],
    );
    assert!(matches!(
        err,
        EstimateError::NonFiniteModel {
            what: "predicted state",
            position: Position::Index(0),
            ..
        }
    ));
    assert_eq!(filter.state()[0], -1.0);
    // At zero the state is finite but the Jacobian, 1 / (2 sqrt x), is not.
    filter.reset(Vector1::new(0.0), Matrix1::new(1.0)).unwrap();
    message(
        filter.predict(&Vector1::new(0.0)),
        &["state Jacobian", "entry (0, 0)"],
    );
    assert_eq!(filter.state()[0], 0.0);
}

/// The code of the first fenced block opened by a line ending in `open`,
/// each line's `prefix` removed.
fn first_block(text: &str, open: &str, prefix: &str) -> Vec<String> {
    let mut lines = text.lines();
    lines
        .by_ref()
        .find(|l| l.trim_end().ends_with(open))
        .unwrap_or_else(|| panic!("no block opened by `{open}`"));
    lines
        .map(|l| l.strip_prefix(prefix).unwrap_or(l).to_string())
        .map(|l| {
            if l == prefix.trim_end() {
                String::new()
            } else {
                l
            }
        })
        .take_while(|l| l.trim_end() != "```")
        .collect()
}

#[test]
fn the_guide_shows_the_module_doctest() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let read = |p: &str| {
        std::fs::read_to_string(root.join(p)).unwrap_or_else(|e| panic!("cannot read {p}: {e}"))
    };
    let module = first_block(
        &read("src/estimate/mod.rs"),
        "doc = \"```ignore\")]",
        "//! ",
    );
    let guide = first_block(&read("../docs/guide/estimation.md"), "```rust", "");
    assert!(module.len() > 20, "{} lines", module.len());
    assert_eq!(
        module, guide,
        "docs/guide/estimation.md and the estimate module's doctest"
    );
}
