//! The coupled electromechanical system as a first-order ODE (MODEL.md
//! sections 5 and 6).
//!
//! Mechanics, four degrees of freedom:
//!   J_m theta_m'' = T_e - T_r,          T_r = k_r (theta_m - i theta_g) + c_r (...)'
//!   J_g theta_g'' = i T_r - f_n r
//!   m_g x_g''     = f_n - F_s,          F_s = k_s (x_g - x_l) + c_s (...)'
//!   m_l x_l''     = F_s - f_l
//!   f_n = k_n(phase) cos(a_n) (r theta_g - x_g - e cos(a_n)) + c_n cos(a_n) (r theta_g' - x_g' - e' cos(a_n))
//! with the mesh stiffness from the PEM curve at the current mesh phase
//! z theta_g / 2 pi and the meshing error e(theta_g) of the accuracy grade.
//!
//! The state is kept in coordinates relative to the commanded motion, so
//! that micrometres survive next to 0.5 m of travel and 800 rad of motor
//! angle: p = theta_ref - theta_m (motor lag), the reducer twist
//! q_r = theta_m - i theta_g, the mesh deflection q_n = r theta_g - x_g and
//! the support deflection q_s = x_g - x_l, with their rates. The
//! transmission error is then exactly
//!   TE = x_ref - x_l = (r/i)(p + q_r) + q_n + q_s.
//! Absolute angles, needed for the mesh phase, the meshing error and the
//! Park transform, come from the analytic theta_ref(t) minus small states.

use super::motion::Motion;
use super::params::DriveModel;
use super::servo::{Feedback, PositionLoop};
use crate::motor::transforms::Dq;
use crate::motor::DeadTime;
use crate::numeric::Turning;
use nalgebra::SVector;

pub const STATES: usize = 13;
pub type State = SVector<f64, STATES>;

/// Indices into [`State`].
pub mod ix {
    /// Motor speed, rad/s.
    pub const OMEGA_M: usize = 0;
    /// theta_ref - theta_m, rad.
    pub const LAG: usize = 1;
    /// Integral of the speed error (speed PI state), rad.
    pub const SPEED_INT: usize = 2;
    /// Reducer twist theta_m - i theta_g, rad, and its rate.
    pub const TWIST: usize = 3;
    pub const TWIST_RATE: usize = 4;
    /// Mesh deflection r theta_g - x_g, m, and its rate.
    pub const MESH: usize = 5;
    pub const MESH_RATE: usize = 6;
    /// Support deflection x_g - x_l, m, and its rate.
    pub const SUPPORT: usize = 7;
    pub const SUPPORT_RATE: usize = 8;
    pub const I_D: usize = 9;
    pub const I_Q: usize = 10;
    /// Current PI integrals, A s.
    pub const INT_D: usize = 11;
    pub const INT_Q: usize = 12;
}

/// A piecewise-constant motor speed command: `(start time s, rad/s)`,
/// sorted, the first at t = 0. Its integral theta_ref(t) is exact.
#[derive(Debug, Clone, PartialEq)]
pub struct SpeedProfile {
    segments: Vec<(f64, f64, f64)>, // (start, speed, angle at start)
}

impl SpeedProfile {
    pub fn new(mut steps: Vec<(f64, f64)>) -> Self {
        steps.sort_by(|a, b| a.0.total_cmp(&b.0));
        if steps.first().is_none_or(|s| s.0 > 0.0) {
            steps.insert(0, (0.0, 0.0));
        }
        let mut segments = Vec::with_capacity(steps.len());
        let mut angle = 0.0;
        for (k, &(t, w)) in steps.iter().enumerate() {
            if k > 0 {
                let (t0, w0, _) = segments[k - 1];
                angle += w0 * (t - t0);
            }
            segments.push((t, w, angle));
        }
        Self { segments }
    }

    pub fn constant(speed_rad_s: f64) -> Self {
        Self::new(vec![(0.0, speed_rad_s)])
    }

    #[inline]
    fn segment(&self, t: f64) -> &(f64, f64, f64) {
        let k = self.segments.partition_point(|s| s.0 <= t).max(1) - 1;
        &self.segments[k]
    }

    /// Speed and angle at t with one segment lookup.
    #[inline]
    pub fn at(&self, t: f64) -> (f64, f64) {
        let (t0, w, a0) = *self.segment(t);
        (w, a0 + w * (t - t0))
    }

    #[inline]
    pub fn speed(&self, t: f64) -> f64 {
        self.segment(t).1
    }

    #[inline]
    pub fn angle(&self, t: f64) -> f64 {
        let (t0, w, a0) = *self.segment(t);
        a0 + w * (t - t0)
    }

    /// Times at which the command changes (after t = 0).
    pub fn change_times(&self) -> impl Iterator<Item = f64> + '_ {
        self.segments.iter().skip(1).map(|s| s.0)
    }
}

/// The commanded motion on the motor side: speed steps (the paper's
/// scenarios) or a position profile (moves, reversals, sinusoids).
#[derive(Debug, Clone, PartialEq)]
pub enum Profile {
    Steps(SpeedProfile),
    Motion(Motion),
}

impl From<SpeedProfile> for Profile {
    fn from(p: SpeedProfile) -> Self {
        Profile::Steps(p)
    }
}

impl Profile {
    /// Speed (rad/s) and angle (rad) at t.
    #[inline(always)]
    pub fn at(&self, t: f64) -> (f64, f64) {
        match self {
            Profile::Steps(p) => p.at(t),
            Profile::Motion(m) => {
                let (w, a, _) = m.at(t);
                (w, a)
            }
        }
    }

    /// Speed, angle and acceleration (rad/s^2) at t.
    #[inline(always)]
    pub fn at3(&self, t: f64) -> (f64, f64, f64) {
        match self {
            Profile::Steps(p) => {
                let (w, a) = p.at(t);
                (w, a, 0.0)
            }
            Profile::Motion(m) => m.at(t),
        }
    }

    #[inline]
    pub fn angle(&self, t: f64) -> f64 {
        match self {
            Profile::Steps(p) => p.angle(t),
            Profile::Motion(m) => m.at(t).1,
        }
    }
}

/// Everything time-dependent or switchable about a run.
#[derive(Debug, Clone)]
pub struct Inputs {
    pub speed: Profile,
    /// Coulomb friction on the carriage, N.
    pub friction_n: f64,
    /// Extra load force on the carriage from a time on: (time s, N), sorted.
    pub load_steps: Vec<(f64, f64)>,
    pub mesh_error: bool,
    pub dead_time: Option<DeadTime>,
    /// The continuous position loop, when the scenario closes it (the
    /// sampled one lives in [`super::servo::Digital`]).
    pub position: Option<PositionLoop>,
}

impl Inputs {
    /// No command, friction, load, meshing error, dead time or position
    /// loop: the plant about rest.
    pub fn quiet() -> Self {
        Inputs {
            speed: SpeedProfile::constant(0.0).into(),
            friction_n: 0.0,
            load_steps: Vec::new(),
            mesh_error: false,
            dead_time: None,
            position: None,
        }
    }

    #[inline]
    pub(crate) fn load_force(&self, t: f64) -> f64 {
        let mut f = 0.0;
        for &(t0, force) in &self.load_steps {
            if t >= t0 {
                f = force;
            }
        }
        f
    }
}

/// Instantaneous physical quantities at a state (for outputs and checks).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observed {
    pub motor_angle_rad: f64,
    pub pinion_angle_rad: f64,
    pub load_position_m: f64,
    pub load_velocity_m_s: f64,
    pub load_accel_m_s2: f64,
    pub transmission_error_m: f64,
    pub mesh_force_n: f64,
    pub motor_torque_n_m: f64,
    pub voltage: Dq,
    pub mesh_stiffness_n_per_m: f64,
}

/// How much of the physics to evaluate: `Linear` is the exact linear part
/// used by the exponential integrator (mean mesh stiffness, no meshing
/// error, friction, dead time, d-q cross-coupling, reluctance torque, limits
/// or commands). `Held` is the full plant under a sampled controller: the
/// voltage is the one the controller holds, the PI integrals are not
/// states; `LinearPlant` its linear part (no controller at all).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Physics {
    Full,
    Linear,
    Held(Dq),
    LinearPlant,
}

/// The angles whose sines an evaluation needs, each turned by angle
/// addition from its anchor ([`Turning`]): the meshing error's shaft and
/// mesh terms, the electrical angle (the dead time's). A fresh one (no
/// anchor yet) computes every sine afresh, to the bit as
/// [`crate::numeric::sin_cos`] does.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Turns {
    pub(crate) mesh: [Turning; 2],
    pub(crate) electrical: Turning,
}

impl DriveModel {
    /// dx/dt at time t. `Physics::Full` is the model; `Physics::Linear` its
    /// linear time-invariant part.
    #[inline(always)]
    pub fn derivative(&self, x: &State, t: f64, inputs: &Inputs, physics: Physics) -> State {
        self.evaluate(x, t, inputs, physics).0
    }

    /// The model's dx/dt (`Physics::Full`) with the meshing error's and the
    /// dead time's sines turned by angle addition from an anchor the
    /// evaluations share (`turns`, [`Turning`]) instead of computed
    /// afresh: the continuous time loop's, whose evaluations move the
    /// angles little. Equal to [`Self::derivative`] to a few units in the
    /// last place of each sine (tested below).
    #[inline(always)]
    pub(crate) fn derivative_turned(
        &self,
        x: &State,
        t: f64,
        inputs: &Inputs,
        turns: &mut Turns,
    ) -> State {
        self.evaluate_in(x, t, inputs, Physics::Full, turns).0
    }

    /// Physical outputs at a state.
    pub fn observe(&self, x: &State, t: f64, inputs: &Inputs) -> Observed {
        self.evaluate(x, t, inputs, Physics::Full).1
    }

    /// Transmission error, load position and load acceleration only: what
    /// the recorder needs, without the full evaluation.
    #[inline]
    pub fn observe_load(&self, x: &State, t: f64, inputs: &Inputs) -> (f64, f64, f64) {
        use ix::*;
        let m = &self.drive.mechanics;
        let r = self.pitch_radius_m;
        let te = r / m.ratio * (x[LAG] + x[TWIST]) + x[MESH] + x[SUPPORT];
        let v_l = r * (x[OMEGA_M] - x[TWIST_RATE]) / m.ratio - x[MESH_RATE] - x[SUPPORT_RATE];
        let f_s = m.support_stiffness_n_per_m * x[SUPPORT]
            + m.support_damping_n_s_per_m * x[SUPPORT_RATE];
        let f_l =
            inputs.friction_n * (v_l / m.friction_velocity_scale_m_s).tanh() + inputs.load_force(t);
        (
            te,
            r / m.ratio * inputs.speed.angle(t) - te,
            (f_s - f_l) / m.load_mass_kg,
        )
    }

    #[inline(always)]
    fn evaluate(&self, x: &State, t: f64, inputs: &Inputs, physics: Physics) -> (State, Observed) {
        // Fresh turns: every sine afresh.
        self.evaluate_in(x, t, inputs, physics, &mut Turns::default())
    }

    /// [`Self::evaluate`] with the sines turned from `turns`' anchors.
    #[inline(always)]
    fn evaluate_in(
        &self,
        x: &State,
        t: f64,
        inputs: &Inputs,
        physics: Physics,
        turns: &mut Turns,
    ) -> (State, Observed) {
        use ix::*;
        let full = matches!(physics, Physics::Full | Physics::Held(_));
        let d = &self.drive;
        let m = &d.mechanics;
        let motor = &d.motor;
        let (i_ratio, r, ca) = (m.ratio, self.pitch_radius_m, self.cos_alpha_n);

        let (omega_ref, theta_ref, alpha_ref) = if full {
            inputs.speed.at3(t)
        } else {
            (0.0, 0.0, 0.0)
        };
        let omega_m = x[OMEGA_M];
        let theta_m = theta_ref - x[LAG];
        let k = &self.k;
        let theta_g = (theta_m - x[TWIST]) * k.inv_ratio;
        let omega_g = (omega_m - x[TWIST_RATE]) * k.inv_ratio;
        let v_g = r * omega_g - x[MESH_RATE];
        let v_l = v_g - x[SUPPORT_RATE];

        // Mesh: stiffness at the current phase, meshing error along the line of action.
        let (k_n, e, e_rate) = if full {
            let phase = k.phase_per_rad * theta_g;
            let (e, slope) = if inputs.mesh_error {
                self.meshing_error_at(
                    theta_g,
                    #[inline(always)]
                    |m, theta| m.error_and_slope_turned(theta, &mut turns.mesh),
                )
            } else {
                (0.0, 0.0)
            };
            (self.curve.stiffness_at(phase), e, slope * omega_g)
        } else {
            (self.curve.mean_n_per_m, 0.0, 0.0)
        };
        let c_n = self.mesh_damping_n_s_per_m;
        let f_n = k_n * ca * (x[MESH] - e * ca) + c_n * ca * (x[MESH_RATE] - e_rate * ca);
        let t_r = m.reducer_stiffness_n_m_per_rad * x[TWIST]
            + m.reducer_damping_n_m_s_per_rad * x[TWIST_RATE];
        let f_s = m.support_stiffness_n_per_m * x[SUPPORT]
            + m.support_damping_n_s_per_m * x[SUPPORT_RATE];
        let f_l = if full {
            inputs.friction_n * (v_l * k.inv_vs).tanh() + inputs.load_force(t)
        } else {
            0.0
        };

        // Vector control and the motor.
        let current = Dq {
            d: x[I_D],
            q: x[I_Q],
        };
        let (voltage, rates) = if let Physics::Held(u) = physics {
            (u, (0.0, 0.0, 0.0, Dq { d: 0.0, q: 0.0 }))
        } else if physics == Physics::LinearPlant {
            let zero = Dq { d: 0.0, q: 0.0 };
            (zero, (0.0, 0.0, 0.0, zero))
        } else if full {
            let (omega_cmd, current_ff) = match &inputs.position {
                None => (omega_ref, 0.0),
                Some(p) => self.position_command(p, x, omega_ref, alpha_ref),
            };
            let out = self.control.evaluate_with_feedforward(
                omega_cmd,
                current_ff,
                omega_m,
                current,
                &crate::motor::ControlState {
                    speed: x[SPEED_INT],
                    d: x[INT_D],
                    q: x[INT_Q],
                },
            );
            (
                out.voltage,
                (
                    out.state_rate.speed,
                    out.state_rate.d,
                    out.state_rate.q,
                    out.current_ref,
                ),
            )
        } else {
            // Unlimited PIs with no command: outputs are linear in the state.
            let g = &d.gains;
            let iq_ref = g.speed_kp * (-omega_m) + g.speed_ki * x[SPEED_INT];
            let u = Dq {
                d: g.current_kp * (-current.d) + g.current_ki * x[INT_D],
                q: g.current_kp * (iq_ref - current.q) + g.current_ki * x[INT_Q],
            };
            (
                u,
                (
                    -omega_m,
                    -current.d,
                    iq_ref - current.q,
                    Dq { d: 0.0, q: iq_ref },
                ),
            )
        };
        let theta_e = motor.pole_pairs as f64 * theta_m;
        let applied = match (&inputs.dead_time, full) {
            (Some(dt), true) => {
                let err = dt.voltage_error_dq_turned(current, theta_e, &mut turns.electrical);
                Dq {
                    d: voltage.d + err.d,
                    q: voltage.q + err.q,
                }
            }
            _ => voltage,
        };
        let omega_e = motor.pole_pairs as f64 * omega_m;
        let (di_d, di_q, torque) = if full {
            // PmsmParams::current_derivatives with the reciprocal inductances.
            let r_s = motor.resistance_ohm;
            (
                (applied.d - r_s * current.d + omega_e * motor.lq_h * current.q) * k.inv_ld,
                (applied.q
                    - r_s * current.q
                    - omega_e * (motor.ld_h * current.d + motor.flux_linkage_wb))
                    * k.inv_lq,
                motor.torque_n_m(current),
            )
        } else {
            (
                (applied.d - motor.resistance_ohm * current.d) / motor.ld_h,
                (applied.q - motor.resistance_ohm * current.q - omega_e * motor.flux_linkage_wb)
                    / motor.lq_h,
                motor.torque_constant_n_m_per_a() * current.q,
            )
        };

        let omega_m_dot = (torque - t_r) * k.inv_jm;
        let omega_g_dot = (i_ratio * t_r - f_n * r) * k.inv_jg;
        let a_g = (f_n - f_s) * k.inv_mg;
        let a_l = (f_s - f_l) * k.inv_ml;

        let mut dx = State::zeros();
        dx[OMEGA_M] = omega_m_dot;
        dx[LAG] = omega_ref - omega_m;
        dx[SPEED_INT] = rates.0;
        dx[TWIST] = x[TWIST_RATE];
        dx[TWIST_RATE] = omega_m_dot - i_ratio * omega_g_dot;
        dx[MESH] = x[MESH_RATE];
        dx[MESH_RATE] = r * omega_g_dot - a_g;
        dx[SUPPORT] = x[SUPPORT_RATE];
        dx[SUPPORT_RATE] = a_g - a_l;
        dx[I_D] = di_d;
        dx[I_Q] = di_q;
        dx[INT_D] = rates.1;
        dx[INT_Q] = rates.2;

        let te = r / i_ratio * (x[LAG] + x[TWIST]) + x[MESH] + x[SUPPORT];
        let observed = Observed {
            motor_angle_rad: theta_m,
            pinion_angle_rad: theta_g,
            load_position_m: r / i_ratio * theta_ref - te,
            load_velocity_m_s: v_l,
            load_accel_m_s2: a_l,
            transmission_error_m: te,
            mesh_force_n: f_n,
            motor_torque_n_m: torque,
            voltage: applied,
            mesh_stiffness_n_per_m: k_n,
        };
        (dx, observed)
    }

    /// The meshing error along the line of action, m, and its slope per
    /// pinion radian at pinion angle `theta_g`: the pinion's (from
    /// `pinion`, which takes its sines afresh or turned) plus the rack's,
    /// where the drive has one (the contact has travelled r theta_g along
    /// it).
    #[inline(always)]
    pub(crate) fn meshing_error_at(
        &self,
        theta_g: f64,
        pinion: impl FnOnce(&crate::gear::MeshingError, f64) -> (f64, f64),
    ) -> (f64, f64) {
        let (mut e, mut slope) = pinion(&self.meshing_error, theta_g);
        if let Some(rack) = &self.drive.rack {
            let r = self.pitch_radius_m;
            let (er, sr) = rack.error_and_slope(r * theta_g);
            e += er;
            slope += r * sr;
        }
        (e, slope)
    }

    /// The continuous position loop's speed command and current
    /// feed-forward: omega* = k_vff omega_ref + k_v (i / r) e_x, with the
    /// position error e_x = (r / i) p on the motor encoder (semi-closed) or
    /// the transmission error itself on the carriage (full-closed).
    #[inline]
    fn position_command(
        &self,
        p: &PositionLoop,
        x: &State,
        omega_ref: f64,
        alpha_ref: f64,
    ) -> (f64, f64) {
        use ix::*;
        let m = &self.drive.mechanics;
        let error_rad = match p.feedback {
            Feedback::SemiClosed => x[LAG],
            Feedback::FullClosed => {
                let r = self.pitch_radius_m;
                let te = r / m.ratio * (x[LAG] + x[TWIST]) + x[MESH] + x[SUPPORT];
                te * m.ratio / r
            }
        };
        (
            p.velocity_feedforward * omega_ref + p.kv_per_s * error_rad,
            p.acceleration_feedforward * self.accel_current_a_s2() * alpha_ref,
        )
    }

    /// Current per motor acceleration for the rigid drive, J / K_t, A s^2/rad.
    pub fn accel_current_a_s2(&self) -> f64 {
        self.drive.reflected_inertia_kg_m2() / self.drive.motor.torque_constant_n_m_per_a()
    }

    /// The linear part as a matrix: A e_j = f_linear(e_j) (exact, the linear
    /// evaluation is linear by construction).
    pub fn linear_matrix(&self) -> nalgebra::SMatrix<f64, STATES, STATES> {
        self.linear_matrix_of(Physics::Linear)
    }

    /// The linear part of the continuous model (`Physics::Linear`) or of
    /// the plant alone under a sampled controller (`Physics::LinearPlant`).
    pub fn linear_matrix_of(&self, physics: Physics) -> nalgebra::SMatrix<f64, STATES, STATES> {
        let inputs = Inputs::quiet();
        let mut a = nalgebra::SMatrix::<f64, STATES, STATES>::zeros();
        for j in 0..STATES {
            let mut e = State::zeros();
            e[j] = 1.0;
            let col = self.derivative(&e, 0.0, &inputs, physics);
            a.set_column(j, &col);
        }
        a
    }

    /// Mechanical energy stored in the drive: kinetic energy of the four
    /// bodies and the strain energy of reducer, mesh (at stiffness `k_n`) and
    /// support, J (the speeds in the state are absolute).
    pub fn mechanical_energy_j(&self, x: &State, k_n: f64) -> f64 {
        use ix::*;
        let m = &self.drive.mechanics;
        let r = self.pitch_radius_m;
        let omega_m = x[OMEGA_M];
        let omega_g = (omega_m - x[TWIST_RATE]) / m.ratio;
        let v_g = r * omega_g - x[MESH_RATE];
        let v_l = v_g - x[SUPPORT_RATE];
        0.5 * m.motor_inertia_kg_m2 * omega_m * omega_m
            + 0.5 * m.pinion_inertia_kg_m2 * omega_g * omega_g
            + 0.5 * m.pinion_mass_kg * v_g * v_g
            + 0.5 * m.load_mass_kg * v_l * v_l
            + 0.5 * m.reducer_stiffness_n_m_per_rad * x[TWIST].powi(2)
            + 0.5 * k_n * self.cos_alpha_n * x[MESH].powi(2)
            + 0.5 * m.support_stiffness_n_per_m * x[SUPPORT].powi(2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drive::FeedDrive;

    /// The turned evaluation is the model's: along a run's angles (the
    /// command advancing 100 us an evaluation, each sine turned from the
    /// last) and across jumps that renew the anchors, with the meshing
    /// error, dead time, friction and a load, on the paper pinion and the
    /// real rack, every rate equals the fresh evaluation's to 1e-12 of that
    /// rate's size over the run (the sines differ by a few units in the
    /// last place; a wrong angle or term would be of order one).
    #[test]
    fn turned_sines_give_the_models_derivative() {
        for drive in [FeedDrive::paper(), FeedDrive::paper_rack()] {
            let model = drive.model().unwrap();
            let mut sc = crate::drive::CoupledScenario::paper();
            sc.load_steps = vec![(0.05, 120.0)];
            let mut inputs = sc.inputs(&model);
            inputs.dead_time = Some(DeadTime::new(6.2));
            let mut seed = 11u64;
            let mut next = move || {
                seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
                (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
            };
            let scale = [
                80.0, 0.01, 0.0, 1e-4, 0.05, 3e-6, 1e-3, 1e-6, 1e-3, 3.0, 20.0, 0.0, 0.0,
            ];
            let mut turns = Turns::default();
            let (mut fresh, mut turned) = (Vec::new(), Vec::new());
            let (calls, jumps_every, dt) = (3000, 500, 1e-4);
            let mut renewals = 0;
            for k in 0..calls {
                // Every 500th evaluation jumps the lag by up to a radian;
                // else the lag is within 1e-3 rad.
                let jump = if k % jumps_every == jumps_every - 1 {
                    1.0
                } else {
                    1e-3
                };
                let mut x = State::from_fn(|i, _| scale[i] * next());
                x[ix::LAG] *= jump / 1e-2;
                let t = dt * k as f64;
                fresh.push(model.derivative(&x, t, &inputs, Physics::Full));
                let before = turns.electrical.anchor_rad().to_bits();
                turned.push(model.derivative_turned(&x, t, &inputs, &mut turns));
                renewals += usize::from(turns.electrical.anchor_rad().to_bits() != before);
            }
            // The turns are carried, not taken afresh: between jumps the
            // electrical angle p (theta_ref - lag) moves at most
            // p (the command's largest move a call + 2e-3) a call, so an
            // anchor serves at least TURN_MAX_RAD / that many calls; each
            // jump renews at most twice (to the far angle and back). Turns
            // taken afresh would renew at every call.
            let p = model.drive.motor.pole_pairs as f64;
            let command_move = (1..calls)
                .map(|k| {
                    (inputs.speed.angle(dt * k as f64) - inputs.speed.angle(dt * (k - 1) as f64))
                        .abs()
                })
                .fold(0.0, f64::max);
            let per_call = p * (command_move + 2e-3);
            let span = (crate::numeric::TURN_MAX_RAD / per_call).floor() as usize;
            assert!(
                span >= 2,
                "the test's angles move too fast to turn: {per_call} rad a call"
            );
            let bound = calls / span + 1 + 2 * (calls / jumps_every);
            assert!(
                renewals <= bound,
                "{renewals} renewals of the electrical anchor in {calls} calls (at most {bound})"
            );
            // And the turned path is the one taken: a sine turned from an
            // anchor rounds unlike a fresh one somewhere (fresh turns give
            // every rate to the bit).
            assert!(fresh.iter().zip(&turned).any(|(a, b)| a != b));
            for row in 0..STATES {
                let size = fresh.iter().map(|f| f[row].abs()).fold(0.0, f64::max);
                for (k, (a, b)) in fresh.iter().zip(&turned).enumerate() {
                    assert!(
                        (a[row] - b[row]).abs() <= 1e-12 * size,
                        "row {row}, evaluation {k}: {} vs {} (size {size})",
                        a[row],
                        b[row]
                    );
                }
            }
        }
    }
}
