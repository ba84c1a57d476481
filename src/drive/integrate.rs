//! Integrators for the drive's ODE x' = f(x, t) = A x + N(x, t).
//!
//! [`Etd2`]: second-order exponential time differencing (ETD2RK, Cox and
//! Matthews 2002). A is the exact linear part at the mean mesh stiffness
//! (it holds every stiff mode: 543 Hz, 13.9 kHz, 64 kHz, the current
//! loops), integrated exactly by e^{hA}; N = f - A x (stiffness ripple,
//! meshing error, friction, dead time, d-q cross-coupling, commands) is
//! interpolated linearly over the step:
//!   a       = e^{hA} x_n + h phi_1(hA) N(x_n, t_n)
//!   x_{n+1} = a + h phi_2(hA) [N(a, t_n + h) - N(x_n, t_n)]
//! Since h phi_1(hA) A = e^{hA} - I, this is, with f = f(x, t):
//!   a       = x_n + P1 f(x_n, t_n)
//!   x_{n+1} = x_n + M0 f(x_n, t_n) + P2 f(a, t_n + h),  M0 = P1 - P2 - P2 A P1,
//! (P1 = h phi_1(hA), P2 = h phi_2(hA)): two evaluations and three 13 x 13
//! products a step instead of five (measured: see the bench). The time
//! loop's evaluations turn the meshing error's and the dead time's sines
//! by angle addition from an anchor the evaluations share
//! ([`Etd2::step_turned`], [`crate::numeric::Turning`]) instead of
//! computing them afresh.
//! Local error O(h^3) in the slow forcing; no stability limit from the
//! stiff linear modes. The step is fixed (the propagators are built once,
//! 3 x 13 x 13 matrices from one augmented exponential); its accuracy is
//! controlled against a 1 us RK4 reference of the same f (tests, bench), not
//! adaptively: a study runs thousands of identical-cost, deterministic runs.
//!
//! [`rk4`]: the classical explicit method, the reference at 1 us (stable
//! below about 6.9 us because of the 64 kHz mode).

use super::model::{Inputs, Physics, State, Turns, STATES};
use super::params::DriveModel;
use crate::numeric::phi_propagators;
use nalgebra::{DMatrix, SMatrix};

type Mat = SMatrix<f64, STATES, STATES>;

/// Exponential integrator with its propagators for one step size.
#[derive(Debug, Clone)]
pub struct Etd2 {
    pub step_s: f64,
    a: Mat,
    p1: Mat,
    p2: Mat,
    m0: Mat,
    /// P2 A, for the multistep form.
    p2a: Mat,
}

impl Etd2 {
    pub fn new(model: &DriveModel, step_s: f64) -> Self {
        Self::with_linear(model.linear_matrix(), step_s)
    }

    /// For the plant under a sampled controller: its linear part has no
    /// controller (the held voltage is an input, constant over the step).
    pub fn for_plant(model: &DriveModel, step_s: f64) -> Self {
        Self::with_linear(model.linear_matrix_of(Physics::LinearPlant), step_s)
    }

    fn with_linear(a: Mat, step_s: f64) -> Self {
        let dyn_a = DMatrix::from_iterator(STATES, STATES, a.iter().copied());
        let (p0, p1, p2) = phi_propagators(&dyn_a, step_s);
        let conv = |m: &DMatrix<f64>| Mat::from_iterator(m.iter().copied());
        let (_phi0, p1, p2) = (conv(&p0), conv(&p1), conv(&p2));
        let m0 = p1 - p2 - p2 * a * p1;
        let p2a = p2 * a;
        Self {
            step_s,
            a,
            p1,
            p2,
            m0,
            p2a,
        }
    }

    /// The linear part A.
    pub fn linear(&self) -> &Mat {
        &self.a
    }

    /// One step from (x, t).
    #[inline(always)]
    pub fn step(&self, model: &DriveModel, x: &State, t: f64, inputs: &Inputs) -> State {
        self.step_with(model, x, t, inputs, Physics::Full)
    }

    /// [`Self::step`] with the meshing error's and the dead time's sines
    /// turned from an anchor (`turns`, carried from step to
    /// step: [`DriveModel::derivative_turned`]): the continuous time
    /// loop's step.
    #[inline(always)]
    pub(crate) fn step_turned(
        &self,
        model: &DriveModel,
        x: &State,
        t: f64,
        inputs: &Inputs,
        turns: &mut Turns,
    ) -> State {
        self.step_by(x, t, |x, t| model.derivative_turned(x, t, inputs, turns))
    }

    /// One step of the model evaluated as `physics` says (the held
    /// voltage of a sampled controller). Always inlined: the time loop's
    /// AVX2 build compiles it for AVX2 (`simulate::coupled_avx2`).
    #[inline(always)]
    pub fn step_with(
        &self,
        model: &DriveModel,
        x: &State,
        t: f64,
        inputs: &Inputs,
        physics: Physics,
    ) -> State {
        self.step_by(x, t, |x, t| model.derivative(x, t, inputs, physics))
    }

    /// The ETD2RK step with the derivative `f(x, t)`: every step above.
    #[inline(always)]
    fn step_by(&self, x: &State, t: f64, mut f: impl FnMut(&State, f64) -> State) -> State {
        let f0 = f(x, t);
        let a = x + mat_vec(&self.p1, &f0);
        let f1 = f(&a, t + self.step_s);
        x + mat_vec(&self.m0, &f0) + mat_vec(&self.p2, &f1)
    }
}

/// m v column by column, as nalgebra's product does it (the first column
/// times its entry, then each next one added), so the same numbers to the
/// bit, but inlined into the time loop, and so compiled for AVX2 in its
/// AVX2 build (the profile showed nalgebra's product as a call into
/// baseline code, not inlined).
/// Measured on the continuous paper run with dead time (2-core AMD EPYC,
/// 12 runs alternated with nalgebra's): `wall_ms` median 42.07 -> 39.70
/// (fastest 39.34 -> 37.82), every output the same. (At the baseline,
/// before the AVX2 build, the same loop was slower than nalgebra's.)
#[inline(always)]
fn mat_vec(m: &Mat, v: &State) -> State {
    let mut y = m.column(0) * v[0];
    for j in 1..STATES {
        let c = v[j];
        for i in 0..STATES {
            y[i] += m[(i, j)] * c;
        }
    }
    y
}

/// The states a sampled controller's plant has: all but the three PI
/// integrals, which the discrete controller keeps itself.
pub(crate) const PLANT: [usize; PLANT_STATES] = [0, 1, 3, 4, 5, 6, 7, 8, 9, 10];
pub(crate) const PLANT_STATES: usize = 10;
type PlantMat = SMatrix<f64, PLANT_STATES, PLANT_STATES>;
type PlantVec = nalgebra::SVector<f64, PLANT_STATES>;

/// [`Etd2`] on the plant under a sampled controller, with its propagators
/// restricted to the ten states the plant has (the PI integrals' rows and
/// columns are zero): 10 x 10 products instead of 13 x 13, the same step.
#[derive(Debug, Clone)]
pub struct Etd2Plant {
    pub step_s: f64,
    p1: PlantMat,
    p2: PlantMat,
    m0: PlantMat,
}

impl Etd2Plant {
    pub fn new(model: &DriveModel, step_s: f64) -> Self {
        let full = Etd2::for_plant(model, step_s);
        let restrict = |m: &Mat| PlantMat::from_fn(|i, j| m[(PLANT[i], PLANT[j])]);
        Self {
            step_s,
            p1: restrict(&full.p1),
            p2: restrict(&full.p2),
            m0: restrict(&full.m0),
        }
    }

    /// One step with the controller's held voltage `u` (always inlined,
    /// as [`Etd2::step_with`] is).
    #[inline(always)]
    pub fn step(
        &self,
        model: &DriveModel,
        x: &State,
        t: f64,
        inputs: &Inputs,
        u: crate::motor::transforms::Dq,
    ) -> State {
        let physics = Physics::Held(u);
        let gather = |v: &State| PlantVec::from_fn(|i, _| v[PLANT[i]]);
        let scatter = |v: &PlantVec| {
            let mut out = State::zeros();
            for (i, &k) in PLANT.iter().enumerate() {
                out[k] = v[i];
            }
            out
        };
        let x0 = gather(x);
        let f0 = gather(&model.derivative(x, t, inputs, physics));
        let a = scatter(&(x0 + self.p1 * f0));
        let f1 = gather(&model.derivative(&a, t + self.step_s, inputs, physics));
        scatter(&(x0 + self.m0 * f0 + self.p2 * f1))
    }
}

/// ETD2 in multistep (exponential Adams-Bashforth) form, Cox and Matthews
/// 2002: N linear through the last two step points,
///   x_{n+1} = e^{hA} x_n + P1 N_n + P2 (N_n - N_{n-1}),
/// that is x_{n+1} = x_n + P1 f_n + P2 (f_n - f_{n-1}) - P2 A (x_n - x_{n-1}):
/// one evaluation of f a step instead of two. Started by one ETD2RK step.
#[derive(Debug, Clone)]
pub struct EtdAb2 {
    etd: Etd2,
    previous: Option<(State, State)>, // (x_{n-1}, f_{n-1})
}

impl EtdAb2 {
    pub fn new(model: &DriveModel, step_s: f64) -> Self {
        Self {
            etd: Etd2::new(model, step_s),
            previous: None,
        }
    }

    #[inline(always)]
    pub fn step(&mut self, model: &DriveModel, x: &State, t: f64, inputs: &Inputs) -> State {
        let f = model.derivative(x, t, inputs, Physics::Full);
        let next = match &self.previous {
            Some((x_prev, f_prev)) => {
                let e = &self.etd;
                x + e.p1 * f + e.p2 * (f - f_prev) - e.p2a * (x - x_prev)
            }
            None => self.etd.step(model, x, t, inputs),
        };
        self.previous = Some((*x, f));
        next
    }
}

/// RK4 over one period `h` of a sampled controller, in `substeps` equal
/// steps with the held voltage `u`: the reference for the plant steps.
#[inline(never)]
pub fn rk4_held(
    model: &DriveModel,
    x: &State,
    t: f64,
    h: f64,
    substeps: usize,
    inputs: &Inputs,
    u: crate::motor::transforms::Dq,
) -> State {
    let f = |x: &State, t: f64| model.derivative(x, t, inputs, Physics::Held(u));
    let dt = h / substeps as f64;
    let mut x = *x;
    for k in 0..substeps {
        let t = t + k as f64 * dt;
        let k1 = f(&x, t);
        let k2 = f(&(x + k1 * (0.5 * dt)), t + 0.5 * dt);
        let k3 = f(&(x + k2 * (0.5 * dt)), t + 0.5 * dt);
        let k4 = f(&(x + k3 * dt), t + dt);
        x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0);
    }
    x
}

/// One classical RK4 step of the full model.
#[inline]
pub fn rk4(model: &DriveModel, x: &State, t: f64, h: f64, inputs: &Inputs) -> State {
    let f = |x: &State, t: f64| model.derivative(x, t, inputs, Physics::Full);
    let k1 = f(x, t);
    let k2 = f(&(x + k1 * (0.5 * h)), t + 0.5 * h);
    let k3 = f(&(x + k2 * (0.5 * h)), t + 0.5 * h);
    let k4 = f(&(x + k3 * h), t + h);
    x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
}
