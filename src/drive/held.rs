//! The plant under a sampled controller's held voltage in forcing form,
//! and its ETD2 step ([`Etd2Held`], the default plant step).
//!
//! Over one current-loop period the plant is x' = A x + B n(x, t): A its
//! linear part ([`Physics::LinearPlant`]: the mechanics at the mean mesh
//! stiffness, the windings' resistance and back-EMF, no controller), and
//! all the rest enters through six forcing inputs, each reaching one to
//! three rows:
//!
//! | n | what | enters |
//! |---|---|---|
//! | dT, N m | reluctance torque, T_e - K_t i_q | motor speed, twist rate (1/J_m) |
//! | df_n, N | the mesh force's stiffness ripple and meshing-error terms | twist, mesh and support rates |
//! | f_l, N | friction and load on the carriage | support rate (1/m_l) |
//! | omega_ref, rad/s | the speed command | motor lag |
//! | v_d, v_q, V | the held voltage, the dead-time error and the d-q cross-coupling | the currents (1/L_d, 1/L_q) |
//!
//! with B the 10 x 6 matrix of where each enters. ETD2 in this form is
//!   a_{n+1} = E x_n + P1 B n_n
//!   x_{n+1} = a_{n+1} + P2 B (n_{n+1} - n_n),   n_{n+1} = n(a_{n+1}, t_n + h)
//! (E = e^{hA}, P1 = h phi_1(hA), P2 = h phi_2(hA)), with the forcing
//! evaluated once a step, at the predicted state a_{n+1}, and carried to
//! the next step as its n_n (predict, evaluate, correct: PEC). ETD2RK,
//! the dense [`super::integrate::Etd2Plant`], evaluates it twice, at a and
//! again at the corrected x; the corrected state differs from a by
//! P2 B (n_{n+1} - n_n) = O(h^2), so the carried evaluation perturbs the
//! forcing by O(h^2) and the method stays second order (tested: halving
//! the step quarters the error, against RK4 on the same plant). The held
//! voltage enters n linearly, so the carried n takes the new period's
//! voltage exactly.
//!
//! Against the dense step: one forcing evaluation a step instead of two,
//! one 10 x 16 and one 10 x 6 product instead of three 10 x 10 ones,
//! evaluations that skip the linear part's arithmetic, and the meshing
//! error's and the dead time's sines turned by angle addition from an
//! anchor ([`Turning`](crate::numeric::Turning)) instead of computed
//! afresh. Against RK4 inside each
//! period (tests/simulate.rs, which assert issue 3's bounds: TE RMS 0.5 %,
//! the mesh line 1 %, acceleration lines below 1 kHz 2 %) the forcing step
//! measured 1e-7 in TE RMS and at most 0.6 % in the acceleration lines on
//! the paper run, 1.6e-6 in TE RMS across helix, grade and feed, and 4e-5
//! in the following error of the motions, the reversal included, where
//! friction and the dead time's sign are steepest. The second-order
//! argument above assumes a smooth forcing; at those crossings the
//! accuracy rests on those tests. The time of each step is printed side
//! by side by `cargo bench --bench servo` (README).

use super::integrate::{PLANT, PLANT_STATES as P};
use super::model::{Inputs, Physics, State, Turns};
use super::params::DriveModel;
use crate::motor::transforms::Dq;
use crate::numeric::phi_propagators;
use nalgebra::DMatrix;

/// The forcing inputs: reluctance torque, mesh force, load force, speed
/// command, d and q voltage.
pub const FORCINGS: usize = 6;
const F: usize = FORCINGS;
/// The d and q voltage among them, in V.
const VOLT_D: usize = 4;
const VOLT_Q: usize = 5;

/// Indices into the plant's ten states ([`PLANT`] of the full state).
mod px {
    pub const OMEGA_M: usize = 0;
    pub const LAG: usize = 1;
    pub const TWIST: usize = 2;
    pub const TWIST_RATE: usize = 3;
    pub const MESH: usize = 4;
    pub const MESH_RATE: usize = 5;
    pub const SUPPORT_RATE: usize = 7;
    pub const I_D: usize = 8;
    pub const I_Q: usize = 9;
}

impl DriveModel {
    /// The six forcing inputs n(x, t) of the plant under the held voltage
    /// `u` at the plant state `x` (see the module's table), the command's
    /// speed and angle at t being `reference` (`inputs.speed.at(t)`).
    #[inline(always)]
    pub(crate) fn held_forcing(
        &self,
        x: &[f64; P],
        t: f64,
        inputs: &Inputs,
        u: Dq,
        (omega_ref, theta_ref): (f64, f64),
        turns: &mut Turns,
    ) -> [f64; F] {
        use px::*;
        let d = &self.drive;
        let motor = &d.motor;
        let k = &self.k;
        let (r, ca) = (self.pitch_radius_m, self.cos_alpha_n);
        let theta_m = theta_ref - x[LAG];
        let theta_g = (theta_m - x[TWIST]) * k.inv_ratio;
        let omega_g = (x[OMEGA_M] - x[TWIST_RATE]) * k.inv_ratio;
        let v_l = r * omega_g - x[MESH_RATE] - x[SUPPORT_RATE];

        // The mesh force beyond k_mean cos(a_n) q_n + c_n cos(a_n) q_n'.
        let (e, slope) = if inputs.mesh_error {
            self.meshing_error_at(
                theta_g,
                #[inline(always)]
                |m, theta| m.error_and_slope_turned(theta, &mut turns.mesh),
            )
        } else {
            (0.0, 0.0)
        };
        let k_n = self.curve.stiffness_at(k.phase_per_rad * theta_g);
        let df_n = (k_n - self.curve.mean_n_per_m) * ca * x[MESH]
            - ca * ca * (k_n * e + self.mesh_damping_n_s_per_m * slope * omega_g);
        let f_l = inputs.friction_n * (v_l * k.inv_vs).tanh() + inputs.load_force(t);

        let current = Dq {
            d: x[I_D],
            q: x[I_Q],
        };
        let p = motor.pole_pairs as f64;
        let applied = match &inputs.dead_time {
            Some(dt) => {
                let err = dt.voltage_error_dq_turned(current, p * theta_m, &mut turns.electrical);
                Dq {
                    d: u.d + err.d,
                    q: u.q + err.q,
                }
            }
            None => u,
        };
        let omega_e = p * x[OMEGA_M];
        [
            motor.torque_n_m(current) - motor.torque_constant_n_m_per_a() * current.q,
            df_n,
            f_l,
            omega_ref,
            applied.d + omega_e * motor.lq_h * current.q,
            applied.q - omega_e * motor.ld_h * current.d,
        ]
    }

    /// B: where each forcing input enters the plant's rates (10 x 6).
    pub(crate) fn held_forcing_matrix(&self) -> DMatrix<f64> {
        use px::*;
        let k = &self.k;
        let r = self.pitch_radius_m;
        let mut b = DMatrix::zeros(P, F);
        // Torque on the motor: its speed, and the twist through it.
        b[(OMEGA_M, 0)] = k.inv_jm;
        b[(TWIST_RATE, 0)] = k.inv_jm;
        // Mesh force: on the pinion's rotation (through the twist and the
        // mesh deflection) and translation (mesh and support deflections).
        b[(TWIST_RATE, 1)] = self.drive.mechanics.ratio * r * k.inv_jg;
        b[(MESH_RATE, 1)] = -(r * r * k.inv_jg + k.inv_mg);
        b[(SUPPORT_RATE, 1)] = k.inv_mg;
        b[(SUPPORT_RATE, 2)] = k.inv_ml;
        b[(LAG, 3)] = 1.0;
        b[(I_D, 4)] = k.inv_ld;
        b[(I_Q, 5)] = k.inv_lq;
        b
    }
}

/// ETD2 on the plant under a held voltage in forcing form, one forcing
/// evaluation a step (see the module). Steps follow each other: the last
/// step's evaluation is carried to the step that starts at its end time,
/// which must start from the state it left (as the time loop does);
/// a step at any other time evaluates afresh.
#[derive(Debug, Clone)]
pub struct Etd2Held {
    pub step_s: f64,
    /// [E | P1 B] column by column: the ten states', then the six forcings'.
    first: [[f64; P]; P + F],
    /// P2 B, column by column.
    second: [[f64; P]; F],
    turns: Turns,
    /// The last step's end: its time, forcing and held voltage.
    carried: Option<(f64, [f64; F], Dq)>,
}

impl Etd2Held {
    pub fn new(model: &DriveModel, step_s: f64) -> Self {
        let full = model.linear_matrix_of(Physics::LinearPlant);
        // The PI integrals' rows and columns are zero: the plant's block
        // has its own exponential.
        let a = DMatrix::from_fn(P, P, |i, j| full[(PLANT[i], PLANT[j])]);
        let (e, p1, p2) = phi_propagators(&a, step_s);
        let b = model.held_forcing_matrix();
        let (p1b, p2b) = (&p1 * &b, &p2 * &b);
        let column = |m: &DMatrix<f64>, j: usize| std::array::from_fn(|i| m[(i, j)]);
        Self {
            step_s,
            first: std::array::from_fn(|j| {
                if j < P {
                    column(&e, j)
                } else {
                    column(&p1b, j - P)
                }
            }),
            second: std::array::from_fn(|j| column(&p2b, j)),
            turns: Turns::default(),
            carried: None,
        }
    }

    /// One step from (x, t) with the controller's held voltage `u`, the
    /// command's speed and angle at t being `reference` (the controller
    /// has just read them; unused when the last step's evaluation is
    /// carried). The new state by value (the tests'; the time loop steps
    /// in place).
    #[inline]
    pub fn step(
        &mut self,
        model: &DriveModel,
        x: &State,
        t: f64,
        inputs: &Inputs,
        u: Dq,
        reference: (f64, f64),
    ) -> State {
        let mut next = *x;
        self.step_in_place(model, &mut next, t, inputs, u, reference);
        next
    }

    /// [`Etd2Held::step`] writing the new state over `x` (the time loop's:
    /// a state returned by value and copied into place was reloaded across
    /// the stores that built it, a store-forwarding stall that was 9 % of
    /// a sampled study's time in the profile). Always inlined: the time
    /// loop's AVX2 build compiles it for AVX2 (`simulate::coupled_avx2`).
    #[inline(always)]
    pub fn step_in_place(
        &mut self,
        model: &DriveModel,
        x: &mut State,
        t: f64,
        inputs: &Inputs,
        u: Dq,
        reference: (f64, f64),
    ) {
        let x0: [f64; P] = std::array::from_fn(|i| x[PLANT[i]]);
        let n0 = match self.carried.take() {
            // The step that ended here: its forcing, with this period's voltage.
            Some((t_end, mut n, v)) if (t - t_end).abs() < 0.5 * self.step_s => {
                n[VOLT_D] += u.d - v.d;
                n[VOLT_Q] += u.q - v.q;
                n
            }
            _ => model.held_forcing(&x0, t, inputs, u, reference, &mut self.turns),
        };
        let mut a = [0.0; P];
        let (states, forcings) = self.first.split_at(P);
        for (col, s) in states.iter().zip(&x0) {
            axpy(&mut a, col, *s);
        }
        for (col, s) in forcings.iter().zip(&n0) {
            axpy(&mut a, col, *s);
        }
        let t1 = t + self.step_s;
        let n1 = model.held_forcing(&a, t1, inputs, u, inputs.speed.at(t1), &mut self.turns);
        for ((col, s1), s0) in self.second.iter().zip(&n1).zip(&n0) {
            axpy(&mut a, col, s1 - s0);
        }
        self.carried = Some((t1, n1, u));
        // The plant's states, and zero for the PI integrals it has not.
        *x = State::zeros();
        for (i, &k) in PLANT.iter().enumerate() {
            x[k] = a[i];
        }
    }
}

/// y += s col.
#[inline(always)]
fn axpy(y: &mut [f64; P], col: &[f64; P], s: f64) {
    for (y, c) in y.iter_mut().zip(col) {
        *y += c * s;
    }
}

#[cfg(test)]
mod tests {
    use super::super::integrate::Etd2Plant;
    use super::super::model::ix;
    use super::super::FeedDrive;
    use super::*;
    use crate::motor::DeadTime;

    /// The size of each state in a run (rad/s, rad, m, m/s, A).
    const SCALE: [f64; 13] = [
        80.0, 0.01, 0.0, 1e-4, 0.05, 3e-6, 1e-3, 1e-6, 1e-3, 3.0, 20.0, 0.0, 0.0,
    ];

    /// Random states of the size a run reaches.
    fn states(n: usize) -> Vec<State> {
        let mut seed = 7u64;
        let mut next = move || {
            seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        (0..n)
            .map(|_| State::from_fn(|i, _| SCALE[i] * next()))
            .collect()
    }

    fn inputs(model: &DriveModel) -> Inputs {
        let mut sc = crate::drive::CoupledScenario::paper();
        sc.load_steps = vec![(0.5, 120.0)];
        let mut inputs = sc.inputs(model);
        inputs.dead_time = Some(DeadTime::new(6.2));
        inputs
    }

    /// A x + B n(x, t) is the model's own derivative under the held
    /// voltage, row by row to rounding, on the real rack and with unequal
    /// inductances (reluctance torque), with dead time, friction and a load.
    #[test]
    fn the_forcing_form_is_the_models_derivative() {
        for mut drive in [FeedDrive::paper(), FeedDrive::paper_rack()] {
            drive.motor.ld_h *= 0.8;
            let model = drive.model().unwrap();
            let inputs = inputs(&model);
            let a = model.linear_matrix_of(Physics::LinearPlant);
            let b = model.held_forcing_matrix();
            let u = Dq { d: 3.5, q: -41.0 };
            for (k, x) in states(200).iter().enumerate() {
                let t = 0.013 * k as f64;
                let want = model.derivative(x, t, &inputs, Physics::Held(u));
                let xp: [f64; P] = std::array::from_fn(|i| x[PLANT[i]]);
                let reference = inputs.speed.at(t);
                let n = model.held_forcing(&xp, t, &inputs, u, reference, &mut Turns::default());
                let ax = a * x;
                for (i, &row) in PLANT.iter().enumerate() {
                    let bn: f64 = (0..F).map(|j| b[(i, j)] * n[j]).sum();
                    let got = ax[row] + bn;
                    // Rounding of the terms each side sums.
                    let size = (0..P)
                        .map(|j| (a[(row, PLANT[j])] * xp[j]).abs())
                        .sum::<f64>()
                        + (0..F).map(|j| (b[(i, j)] * n[j]).abs()).sum::<f64>();
                    assert!(
                        (got - want[row]).abs() <= 1e-13 * size.max(1e-300),
                        "row {row}: {got} vs {}",
                        want[row]
                    );
                }
                assert_eq!(want[ix::SPEED_INT], 0.0);
            }
        }
    }

    /// Second order, and as accurate as the dense ETD2RK step: over 20 ms
    /// of the plant spinning at the paper's feed under a held voltage, with
    /// dead time, friction and the meshing error, the error against RK4 at
    /// h/64 falls by about four when the step halves (62.5, 31.25, 15.6
    /// us), and at the current loop's 62.5 us it is within 3 times the
    /// dense step's.
    #[test]
    fn the_forcing_step_is_second_order_and_as_accurate_as_the_dense_one() {
        use super::super::integrate::rk4_held;
        let model = FeedDrive::paper().model().unwrap();
        let inputs = inputs(&model);
        let omega = 750.73 / crate::motor::RPM_PER_RAD_S;
        let mut x0 = State::zeros();
        x0[ix::OMEGA_M] = omega;
        x0[ix::I_Q] = 4.0;
        let motor = &model.drive.motor;
        let u = Dq {
            d: -0.5,
            q: motor.pole_pairs as f64 * omega * motor.flux_linkage_wb + motor.resistance_ohm * 4.0,
        };
        let span = 0.02;
        let run = |h: f64, step: &mut dyn FnMut(&State, f64) -> State| {
            let mut x = x0;
            for n in 0..(span / h).round() as usize {
                x = step(&x, n as f64 * h);
            }
            x
        };
        let h0 = 62.5e-6;
        let reference = run(h0 / 64.0, &mut |x, t| {
            rk4_held(&model, x, t, h0 / 64.0, 1, &inputs, u)
        });
        let error = |x: &State| {
            PLANT
                .iter()
                .map(|&i| (x[i] - reference[i]).abs() / SCALE[i])
                .fold(0.0, f64::max)
        };
        let forcing: Vec<f64> = [h0, h0 / 2.0, h0 / 4.0]
            .iter()
            .map(|&h| {
                let mut e = Etd2Held::new(&model, h);
                error(&run(h, &mut |x, t| {
                    e.step(&model, x, t, &inputs, u, inputs.speed.at(t))
                }))
            })
            .collect();
        let dense = Etd2Plant::new(&model, h0);
        let dense = error(&run(h0, &mut |x, t| dense.step(&model, x, t, &inputs, u)));
        for k in 0..2 {
            let ratio = forcing[k] / forcing[k + 1];
            assert!(
                (3.0..6.0).contains(&ratio),
                "errors {forcing:?}: ratio {ratio}"
            );
        }
        assert!(
            forcing[0] < 3.0 * dense,
            "forcing {} vs dense {dense}",
            forcing[0]
        );
    }
}
