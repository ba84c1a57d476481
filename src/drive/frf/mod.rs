//! Frequency responses of the feed drive linearised about a steady motion,
//! with its loops as they run under [`Control::Sampled`] or
//! [`Control::Continuous`] (MODEL.md sections 5, 6 and 10; the sampled
//! cascade of [`super::servo`]).
//!
//! The plant is the linear part of the ODE with no controller
//! (`Physics::LinearPlant`: mean mesh stiffness, no meshing error, no dead
//! time) plus what a steady motion at motor speed omega_0 adds to it:
//! * the Coulomb friction's slope F_c / v_s sech^2(v_0 / v_s) on the
//!   carriage speed (essentially 0 at a feed of tens of mm/s);
//! * the d-q cross-coupling linearised about omega_0 and the steady q
//!   current i_q0 = F_c tanh(v_0 / v_s) (r / i) / K_t that carries the
//!   friction (i_d0 = 0).
//!
//! The latter's terms, beyond the linear part's:
//!   L_d di_d' = ... + p omega_0 L_q di_q + p L_q i_q0 domega_m,
//!   L_q di_q' = ... - p omega_0 L_d di_d,
//!   dT_e      = K_t di_q + 3/2 p (L_d - L_q) i_q0 di_d.
//!
//! With a zero reference the relative states are absolute deflections:
//! theta_m = -LAG and the carriage is x_l = -((r/i)(LAG + TWIST) + MESH +
//! SUPPORT). Inputs are the voltages u_d, u_q and a force f on the carriage
//! (positive along +x).
//!
//! The controller, each block at z = e^{j w T} of its loop's own period
//! (T_c current, T_s speed, T_p position), signals as phasors at w (the
//! fundamental of every sampled sequence; aliasing and quantisation are
//! ignored, valid well below each loop's Nyquist frequency):
//!   omega*  = (i/r) (k_v (x_ref - x_fb) + k_vff j w x_ref),          (T_p)
//!   i_ff    = k_aff (J / K_t) (i/r) (j w)^2 x_ref,                   (T_p)
//!   i_q*    = C_s(z_s) (H_ps omega* - omega_hat) + H_ps i_ff,        (T_s)
//!   omega_hat = (1 - z_s^-1) / T_s (1 - a) / (1 - a z_s^-1) theta_m,
//!   u_q     = C_c(z_c) (H_sc i_q* - i_q),  u_d = -C_c(z_c) i_d,      (T_c)
//!   applied = z_c^-1 ZOH_c u,
//! with C(z) = k_p + k_i T / (1 - z^-1) (backward Euler),
//! ZOH_T = (1 - e^{-j w T}) / (j w T), and H_ps = ZOH_p / ZOH_s, H_sc =
//! ZOH_s / ZOH_c the holds of a slower loop's output read by a faster one
//! (exactly the discrete hold (1/N) sum_{k<N} z^-k of N fast samples).
//! Under continuous control all of these factors are 1, the PIs are
//! k_p + k_i / (j w) and omega_hat is the true motor speed.
//!
//! At each frequency the plant's 13 states and the four controller outputs
//! (omega*, i_q*, u_d, u_q) solve one 17 x 17 complex linear system (through
//! the plant's resolvent and a 4 x 4 Schur complement: [`resolvent`]). A loop
//! is broken at its controller's output: the output is replaced by an
//! injected phasor v, the outer loops are open (their outputs held at 0),
//! the inner ones closed, and L = -(what the controller would output) / v.
//!
//! Checked against stepped sines on the sampled simulation (tests): the
//! position response within 0.06 dB and 0.1 deg from 2 to 400 Hz.

use super::model::{ix, Inputs, Physics, State, STATES};
use super::params::DriveModel;
use super::servo::{Control, Feedback};
use crate::motor::transforms::Dq;
use nalgebra::{Complex, DMatrix, SMatrix, SVector};
use std::f64::consts::TAU;

mod blocks;
mod plant;
mod resolvent;
mod scan;

use blocks::*;
use plant::*;
use resolvent::{solve_structured, Resolvent};
use scan::*;

type Cx = Complex<f64>;
type Mat = SMatrix<f64, STATES, STATES>;
type Vect = SVector<f64, STATES>;

/// The unknowns at one frequency: the plant's states, then the controller outputs.
const UNKNOWNS: usize = STATES + 4;
type System = SMatrix<Cx, UNKNOWNS, UNKNOWNS>;
type Unknowns = SVector<Cx, UNKNOWNS>;

/// Indices of the controller outputs among the unknowns.
mod sig {
    use super::STATES;
    /// Speed command omega*, rad/s (the position controller's output).
    pub const OMEGA_CMD: usize = STATES;
    /// q-current command i_q*, A (the speed controller's output).
    pub const IQ_REF: usize = STATES + 1;
    /// Computed voltages, V (the current controllers' outputs).
    pub const U_D: usize = STATES + 2;
    pub const U_Q: usize = STATES + 3;
}

/// The steady motion the drive is linearised about.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OperatingPoint {
    pub motor_speed_rad_s: f64,
    /// Coulomb friction on the carriage, N.
    pub friction_n: f64,
}

impl OperatingPoint {
    /// A steady feed of the carriage, m/s, against Coulomb friction, N.
    pub fn at_feed(model: &DriveModel, feed_m_s: f64, friction_n: f64) -> Self {
        Self {
            motor_speed_rad_s: feed_m_s * model.drive.mechanics.ratio / model.pitch_radius_m,
            friction_n,
        }
    }
}

/// Margins of one loop, broken at its controller's output, scanned from
/// 0.1 Hz to the loop's Nyquist frequency (under continuous control too,
/// so that the two compare).
#[derive(Debug, Clone, PartialEq, serde::Serialize, utoipa::ToSchema)]
pub struct LoopMargins {
    /// "current", "speed" or "position".
    pub name: String,
    /// The critical |L| = 1 crossing from above: the one with the smallest
    /// phase margin. (The paper drive's current loop crosses first at
    /// 501 Hz, in the notch the drive-train mode cuts into i_q / u_q
    /// through the back-EMF, and critically near 1.2 kHz; its speed loop
    /// crosses at 11.7 Hz and again, harmlessly, on the resonance's peak.)
    pub crossover_hz: Option<f64>,
    /// The smallest -20 log10 |L| at a -180 deg crossing above the first
    /// crossover (None: none below the loop's Nyquist frequency).
    pub gain_margin_db: Option<f64>,
    /// 180 + arg L at the critical crossover: the smallest over the
    /// crossings from above, in (-180, 180].
    pub phase_margin_deg: Option<f64>,
}

/// One frequency of the three responses; dB = 20 log10 |.|, the phases
/// unwrapped along the frequencies asked for.
#[derive(Debug, Clone, PartialEq, serde::Serialize, utoipa::ToSchema)]
pub struct FrfPoint {
    pub hz: f64,
    /// Commanded -> actual carriage position, all loops closed.
    pub position_db: f64,
    pub position_deg: f64,
    /// Speed command -> motor speed, position loop open.
    pub speed_db: f64,
    pub speed_deg: f64,
    /// Force on the carriage -> carriage displacement, all loops closed.
    pub compliance_um_per_n: f64,
    pub compliance_deg: f64,
}

/// The frequency responses of a drive about an operating point, and what
/// they say about it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, utoipa::ToSchema)]
pub struct Frf {
    pub control: Control,
    pub feedback: Feedback,
    pub operating_speed_rad_s: f64,
    /// First frequency where |position| is 3 dB below its value at 1 Hz
    /// (None: not below 2 kHz).
    pub bandwidth_hz: Option<f64>,
    /// The lowest lightly damped (zeta < 0.2) mode of the mechanics above
    /// 1 Hz: the eight mechanical states, the motor free of its windings.
    pub first_resonance_hz: Option<f64>,
    /// max |compliance| from 1 Hz to 2 kHz, and where.
    pub compliance_peak_um_per_n: f64,
    pub compliance_peak_hz: f64,
    /// 1 / compliance_peak, N/um.
    pub dynamic_stiffness_n_per_um: f64,
    /// current, speed, position.
    pub loops: Vec<LoopMargins>,
    pub points: Vec<FrfPoint>,
}

/// The numbers [`SpeedLoopPlant::fingerprint`] holds: two flags, A, the
/// four input and output columns and the feedback row, and fifteen
/// controller and position-loop numbers.
const FINGERPRINT_LEN: usize = 2 + STATES * STATES + 5 * STATES + 15;

/// The loops of the cascade, inner to outer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Loop {
    Current,
    Speed,
    Position,
}

impl Loop {
    const ALL: [Loop; 3] = [Loop::Current, Loop::Speed, Loop::Position];

    fn name(self) -> &'static str {
        match self {
            Loop::Current => "current",
            Loop::Speed => "speed",
            Loop::Position => "position",
        }
    }

    /// The controller output where the loop is broken.
    fn output(self) -> usize {
        match self {
            Loop::Current => sig::U_Q,
            Loop::Speed => sig::IQ_REF,
            Loop::Position => sig::OMEGA_CMD,
        }
    }
}

/// Where the margin scans start, and every scan's density (points a decade).
const MARGIN_FROM_HZ: f64 = 0.1;
const SCAN_PER_DECADE: usize = 200;
/// The band of the bandwidth and the compliance peak.
const BAND_FROM_HZ: f64 = 1.0;
const BAND_TO_HZ: f64 = 2000.0;
/// A mode counts as a resonance below this damping ratio.
const LIGHT_DAMPING: f64 = 0.2;

/// `per_decade` points a decade from `from_hz` to `to_hz`, both included,
/// evenly spaced in log frequency (empty for a bad range).
pub fn log_frequencies(from_hz: f64, to_hz: f64, per_decade: usize) -> Vec<f64> {
    if !(from_hz > 0.0 && to_hz >= from_hz && to_hz.is_finite() && per_decade > 0) {
        return Vec::new();
    }
    let decades = (to_hz / from_hz).log10();
    let n = ((decades * per_decade as f64).ceil() as usize).max(1);
    (0..=n)
        .map(|k| from_hz * 10f64.powf(decades * k as f64 / n as f64))
        .collect()
}

/// Everything the frequency-domain model of a drive needs.
#[derive(Debug, Clone)]
struct Linearised {
    plant: LinearisedPlant,
    /// The plant's A reduced once for the solves at every frequency.
    resolvent: Resolvent,
    /// Solve by a dense 17 x 17 LU instead (the method the resolvent
    /// replaced, kept for the tune bench to print beside it).
    dense: bool,
    controller: Controller,
    position: PositionGains,
}

impl Linearised {
    fn new(model: &DriveModel, op: &OperatingPoint, control: Control, feedback: Feedback) -> Self {
        let plant = linearised_plant(model, op);
        let rad_per_m = model.drive.mechanics.ratio / model.pitch_radius_m;
        let feedback_row = match feedback {
            // The encoder through the gear ratio: theta_m / (i/r) = -LAG r/i.
            Feedback::SemiClosed => {
                let mut row = Vect::zeros();
                row[ix::LAG] = -1.0 / rad_per_m;
                row
            }
            Feedback::FullClosed => plant.carriage,
        };
        let p = &model.drive.position;
        Self {
            controller: Controller::of(model, control),
            resolvent: Resolvent::new(&plant.a),
            dense: false,
            position: PositionGains {
                kv_per_s: p.kv_per_s,
                velocity_ff: p.velocity_feedforward,
                acceleration_ff: p.acceleration_feedforward,
                rad_per_m,
                accel_current_a_s2: model.accel_current_a_s2(),
                feedback_row,
            },
            plant,
        }
    }

    /// Every field, destructured so that a field added to any of these
    /// structs fails to compile here until it is pushed too. The
    /// resolvent is left out: it is computed from `plant.a` alone
    /// ([`Resolvent::new`]).
    fn push_bits(&self, out: &mut Vec<u64>) {
        let Linearised {
            plant,
            resolvent: _,
            dense,
            controller,
            position,
        } = self;
        let LinearisedPlant {
            a,
            b_ud,
            b_uq,
            b_force,
            carriage,
        } = plant;
        let Controller {
            control,
            current_period_s,
            speed_period_s,
            position_period_s,
            filter_pole,
            speed,
            current_d,
            current_q,
        } = controller;
        let PositionGains {
            kv_per_s,
            velocity_ff,
            acceleration_ff,
            rad_per_m,
            accel_current_a_s2,
            feedback_row,
        } = position;
        out.push(u64::from(*dense));
        out.push(match control {
            Control::Continuous => 0,
            Control::Sampled => 1,
        });
        let numbers = a
            .iter()
            .chain(b_ud.iter())
            .chain(b_uq.iter())
            .chain(b_force.iter())
            .chain(carriage.iter())
            .chain(feedback_row.iter())
            .chain([
                current_period_s,
                speed_period_s,
                position_period_s,
                filter_pole,
                &speed.0,
                &speed.1,
                &current_d.0,
                &current_d.1,
                &current_q.0,
                &current_q.1,
                kv_per_s,
                velocity_ff,
                acceleration_ff,
                rad_per_m,
                accel_current_a_s2,
            ]);
        out.extend(numbers.map(|v| v.to_bits()));
    }

    /// The system M z = rhs at w with the loops up to `outermost` closed
    /// (the outer ones' outputs are inputs: their rows read z_s = rhs_s).
    /// Each controller row reads z_s + sum_j c_j z_j = rhs_s.
    fn system(&self, w: f64, b: &Blocks, outermost: Loop) -> System {
        use sig::*;
        let jw = Cx::new(0.0, w);
        let pl = &self.plant;
        let mut m = System::zeros();
        for i in 0..STATES {
            for j in 0..STATES {
                m[(i, j)] = Cx::new(-pl.a[(i, j)], 0.0);
            }
            m[(i, i)] += jw;
            m[(i, U_D)] = -b.voltage * pl.b_ud[i];
            m[(i, U_Q)] = -b.voltage * pl.b_uq[i];
        }
        for s in [OMEGA_CMD, IQ_REF, U_D, U_Q] {
            m[(s, s)] = Cx::new(1.0, 0.0);
        }
        if outermost == Loop::Position {
            let p = &self.position;
            for j in 0..STATES {
                m[(OMEGA_CMD, j)] = Cx::new(p.rad_per_m * p.kv_per_s * p.feedback_row[j], 0.0);
            }
        }
        if outermost != Loop::Current {
            m[(IQ_REF, OMEGA_CMD)] = -b.speed_pi * b.speed_ref_hold;
            match b.speed_per_angle {
                None => m[(IQ_REF, ix::OMEGA_M)] += b.speed_pi,
                // theta_m = -LAG.
                Some(d) => m[(IQ_REF, ix::LAG)] -= b.speed_pi * d,
            }
        }
        m[(U_D, ix::I_D)] = b.current_pi_d;
        m[(U_Q, IQ_REF)] = -b.current_pi_q * b.current_ref_hold;
        m[(U_Q, ix::I_Q)] = b.current_pi_q;
        m
    }

    /// M z = rhs at w for a system of [`Self::system`] (NaN where it is
    /// singular, e.g. at w = 0).
    fn solve(&self, w: f64, m: System, rhs: Unknowns) -> Unknowns {
        if self.dense {
            return solve_dense(m, rhs);
        }
        solve_structured(&self.resolvent, w, &m, &rhs)
    }

    fn carriage(&self, z: &Unknowns) -> Cx {
        (0..STATES).map(|j| z[j] * self.plant.carriage[j]).sum()
    }

    /// Commanded -> actual carriage position, all loops closed, with the
    /// velocity and acceleration feed-forward.
    fn position_response(&self, w: f64) -> Cx {
        let b = self.controller.blocks(w);
        let p = &self.position;
        let jw = Cx::new(0.0, w);
        let mut rhs = Unknowns::zeros();
        rhs[sig::OMEGA_CMD] = p.rad_per_m * (Cx::new(p.kv_per_s, 0.0) + jw * p.velocity_ff);
        rhs[sig::IQ_REF] =
            b.speed_ref_hold * (p.acceleration_ff * p.accel_current_a_s2 * p.rad_per_m) * jw * jw;
        let z = self.solve(w, self.system(w, &b, Loop::Position), rhs);
        self.carriage(&z)
    }

    /// Speed command -> motor speed with the position loop open.
    fn speed_response(&self, w: f64) -> Cx {
        let b = self.controller.blocks(w);
        let mut rhs = Unknowns::zeros();
        rhs[sig::OMEGA_CMD] = Cx::new(1.0, 0.0);
        self.solve(w, self.system(w, &b, Loop::Speed), rhs)[ix::OMEGA_M]
    }

    /// Force on the carriage (+x) -> carriage displacement, m/N.
    fn compliance(&self, w: f64) -> Cx {
        let b = self.controller.blocks(w);
        let mut rhs = Unknowns::zeros();
        for i in 0..STATES {
            rhs[i] = Cx::new(self.plant.b_force[i], 0.0);
        }
        let z = self.solve(w, self.system(w, &b, Loop::Position), rhs);
        self.carriage(&z)
    }

    /// The loop gain L(j w) broken at the loop's controller output.
    fn loop_gain(&self, w: f64, lp: Loop) -> Cx {
        let b = self.controller.blocks(w);
        let s = lp.output();
        let mut m = self.system(w, &b, lp);
        let row: SMatrix<Cx, 1, UNKNOWNS> = m.row(s).into_owned();
        m.row_mut(s).fill(Cx::new(0.0, 0.0));
        m[(s, s)] = Cx::new(1.0, 0.0);
        let mut rhs = Unknowns::zeros();
        rhs[s] = Cx::new(1.0, 0.0);
        let z = self.solve(w, m, rhs);
        (0..UNKNOWNS)
            .filter(|&j| j != s)
            .map(|j| row[j] * z[j])
            .sum()
    }
}

/// M z = rhs by a dense LU (NaN where M is singular, e.g. at w = 0): the
/// reference the structured solve is tested against and benched beside.
fn solve_dense(m: System, rhs: Unknowns) -> Unknowns {
    m.lu()
        .solve(&rhs)
        .unwrap_or_else(|| Unknowns::repeat(Cx::new(f64::NAN, f64::NAN)))
}

/// Commanded -> actual carriage position at `hz`, all loops closed (one
/// complex point, for tests and the stepped-sine check).
pub fn position_response(
    model: &DriveModel,
    op: &OperatingPoint,
    control: Control,
    feedback: Feedback,
    hz: f64,
) -> Complex<f64> {
    Linearised::new(model, op, control, feedback).position_response(TAU * hz)
}

/// Speed command -> motor speed at `hz` with the position loop open.
pub fn speed_response(
    model: &DriveModel,
    op: &OperatingPoint,
    control: Control,
    hz: f64,
) -> Complex<f64> {
    Linearised::new(model, op, control, Feedback::SemiClosed).speed_response(TAU * hz)
}

/// Force on the carriage (+x) -> carriage displacement at `hz`, m/N.
pub fn compliance_response(
    model: &DriveModel,
    op: &OperatingPoint,
    control: Control,
    feedback: Feedback,
    hz: f64,
) -> Complex<f64> {
    Linearised::new(model, op, control, feedback).compliance(TAU * hz)
}

/// The speed loop's margins on the linearised drive (the speed loop broken
/// at the current command, the current loop closed): what a sampled drive
/// does with gains tuned on a simpler plant.
pub fn speed_loop_margins(
    model: &DriveModel,
    op: &OperatingPoint,
    control: Control,
) -> LoopMargins {
    loop_margins(
        &Linearised::new(model, op, control, Feedback::SemiClosed),
        Loop::Speed,
    )
}

/// The position loop per unit gain, L_p / k_v, broken at the speed
/// command with the inner loops closed: what the position tuner shapes.
pub struct PositionLoopPlant {
    lin: Linearised,
}

impl PositionLoopPlant {
    pub fn new(
        model: &DriveModel,
        op: &OperatingPoint,
        control: Control,
        feedback: Feedback,
    ) -> Self {
        let mut unit = model.clone();
        unit.drive.position.kv_per_s = 1.0;
        Self {
            lin: Linearised::new(&unit, op, control, feedback),
        }
    }

    /// L_p / k_v at `hz`.
    pub fn per_kv(&self, hz: f64) -> Complex<f64> {
        self.lin.loop_gain(TAU * hz, Loop::Position)
    }

    /// The position loop's Nyquist frequency (its scan's top), Hz.
    pub fn nyquist_hz(&self) -> f64 {
        self.lin.controller.nyquist_hz(Loop::Position)
    }
}

/// The speed loop per unit PI, broken at the q-current command with the
/// current loop closed and the position loop open: L_s = g (k_p + k_i h),
/// g the loop at k_p = 1, k_i = 0 and h the PI's integral part per k_i,
/// T_s / (1 - z_s^-1) sampled (backward Euler) or 1 / (j w) continuous.
/// What the speed tuner shapes when it tunes on the drive itself (its
/// drive-train mode, its current loop, and the sampled loops' delays,
/// filter and holds as the drive runs them).
pub struct SpeedLoopPlant {
    lin: Linearised,
}

impl SpeedLoopPlant {
    pub fn new(model: &DriveModel, op: &OperatingPoint, control: Control) -> Self {
        let mut unit = model.clone();
        unit.control.speed.kp = 1.0;
        unit.control.speed.ki = 0.0;
        Self {
            lin: Linearised::new(&unit, op, control, Feedback::SemiClosed),
        }
    }

    /// The same plant solved at each frequency by the dense 17 x 17 LU the
    /// structured solve replaced (for the tune bench; same numbers to 1e-8).
    #[doc(hidden)]
    pub fn with_dense_solve(mut self) -> Self {
        self.lin.dense = true;
        self
    }

    /// Every number this plant's responses are computed from, as bits in
    /// a fixed order: two plants with equal fingerprints answer every
    /// frequency with the same bits (the tuner reuses a tune on that).
    pub(crate) fn fingerprint(&self) -> Vec<u64> {
        let mut out = Vec::with_capacity(FINGERPRINT_LEN);
        self.lin.push_bits(&mut out);
        debug_assert_eq!(out.len(), FINGERPRINT_LEN);
        out
    }

    /// g(j w): the loop at unit proportional gain, w in rad/s.
    pub fn unit_loop(&self, w: f64) -> Complex<f64> {
        self.lin.loop_gain(w, Loop::Speed)
    }

    /// h(w), the integral part per unit k_i: None for the continuous
    /// 1 / (j w) (the tuner keeps that in closed form).
    pub fn integral(&self, w: f64) -> Option<Complex<f64>> {
        match self.lin.controller.control {
            Control::Continuous => None,
            Control::Sampled => {
                let ts = self.lin.controller.speed_period_s;
                Some(Cx::new(ts, 0.0) / one_minus_delay(w * ts))
            }
        }
    }

    /// The speed loop's Nyquist frequency, rad/s (the top of its scans).
    pub fn nyquist_rad_s(&self) -> f64 {
        TAU * self.lin.controller.nyquist_hz(Loop::Speed)
    }

    /// The current loop's margins (its stability is the speed loop's
    /// premise), on a scan of 50 points a decade: its crossovers are
    /// bisected, and the phase margin it is judged by is tens of degrees
    /// (a quarter of the cost of the frequency responses' 200).
    pub fn current_loop_margins(&self) -> LoopMargins {
        loop_margins_at(&self.lin, Loop::Current, 50)
    }
}

fn loop_margins(lin: &Linearised, lp: Loop) -> LoopMargins {
    loop_margins_at(lin, lp, SCAN_PER_DECADE)
}

fn loop_margins_at(lin: &Linearised, lp: Loop, per_decade: usize) -> LoopMargins {
    let grid = log_frequencies(MARGIN_FROM_HZ, lin.controller.nyquist_hz(lp), per_decade);
    margins_of(lp.name(), |f| lin.loop_gain(TAU * f, lp), &grid)
}

/// The drive's frequency responses about `op` on `freqs_hz`, with its
/// loop margins, bandwidth, first resonance and dynamic stiffness. The
/// position gains come from `model.drive.position`, the feedback from
/// `feedback`; rates and the speed filter from `model.drive.servo`; the
/// PIs from `model.control`.
pub fn frequency_response(
    model: &DriveModel,
    op: &OperatingPoint,
    control: Control,
    feedback: Feedback,
    freqs_hz: &[f64],
) -> Frf {
    let lin = Linearised::new(model, op, control, feedback);
    let position: Vec<Cx> = freqs_hz
        .iter()
        .map(|&f| lin.position_response(TAU * f))
        .collect();
    let speed: Vec<Cx> = freqs_hz
        .iter()
        .map(|&f| lin.speed_response(TAU * f))
        .collect();
    let compliance: Vec<Cx> = freqs_hz.iter().map(|&f| lin.compliance(TAU * f)).collect();
    let (pp, sp, cp) = (
        unwrapped_phases(&position),
        unwrapped_phases(&speed),
        unwrapped_phases(&compliance),
    );
    let points = (0..freqs_hz.len())
        .map(|k| FrfPoint {
            hz: freqs_hz[k],
            position_db: db(position[k]),
            position_deg: pp[k].to_degrees(),
            speed_db: db(speed[k]),
            speed_deg: sp[k].to_degrees(),
            compliance_um_per_n: compliance[k].norm() * 1e6,
            compliance_deg: cp[k].to_degrees(),
        })
        .collect();
    let (peak_hz, peak_m_per_n) = peak_of(|f| lin.compliance(TAU * f).norm());
    let peak_um_per_n = peak_m_per_n * 1e6;
    Frf {
        control,
        feedback,
        operating_speed_rad_s: op.motor_speed_rad_s,
        bandwidth_hz: bandwidth_hz(|f| lin.position_response(TAU * f).norm()),
        first_resonance_hz: first_resonance_hz(&lin.plant),
        compliance_peak_um_per_n: peak_um_per_n,
        compliance_peak_hz: peak_hz,
        dynamic_stiffness_n_per_um: 1.0 / peak_um_per_n,
        loops: Loop::ALL.iter().map(|&lp| loop_margins(&lin, lp)).collect(),
        points,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drive::model::SpeedProfile;
    use crate::drive::motion::Motion;
    use crate::drive::simulate::{simulate_coupled, CoupledScenario};
    use crate::drive::FeedDrive;
    use crate::tuning::{PlantModel, SpeedPlant};

    /// The paper's feed, 50 mm/s, against its 313.6 N of friction.
    const FEED_M_S: f64 = 0.05;
    const FRICTION_N: f64 = 313.6;

    fn paper_model(feedback: Feedback) -> DriveModel {
        let mut drive = FeedDrive::paper();
        drive.position.feedback = feedback;
        drive.model().unwrap()
    }

    fn paper_op(model: &DriveModel) -> OperatingPoint {
        OperatingPoint::at_feed(model, FEED_M_S, FRICTION_N)
    }

    /// The Hessenberg-and-Schur-complement solve is the dense LU's answer,
    /// unknown by unknown to 1e-8 of itself (or of 1e-9 of the whole
    /// answer, for the unknowns near zero): every loop broken, both controls and
    /// feedbacks, 0.01 Hz to 20 kHz (past every loop's Nyquist frequency
    /// and the 13.9 kHz mode), with the force on the carriage as the
    /// right-hand side too.
    #[test]
    fn structured_solve_is_the_dense_lu() {
        let mut worst: f64 = 0.0;
        for feedback in [Feedback::SemiClosed, Feedback::FullClosed] {
            let model = paper_model(feedback);
            for control in [Control::Continuous, Control::Sampled] {
                let lin = Linearised::new(&model, &paper_op(&model), control, feedback);
                for hz in log_frequencies(0.01, 20_000.0, 15) {
                    let w = TAU * hz;
                    let b = lin.controller.blocks(w);
                    for lp in Loop::ALL {
                        let mut rhs = Unknowns::zeros();
                        for i in 0..STATES {
                            rhs[i] = Cx::new(lin.plant.b_force[i], 0.3 * i as f64);
                        }
                        rhs[sig::OMEGA_CMD] = Cx::new(1.0, -0.5);
                        rhs[sig::IQ_REF] = Cx::new(0.2, 0.1);
                        rhs[sig::U_Q] = Cx::new(-0.7, 0.0);
                        let m = lin.system(w, &b, lp);
                        let dense = solve_dense(m, rhs);
                        let fast = lin.solve(w, m, rhs);
                        let scale = dense.norm();
                        for k in 0..UNKNOWNS {
                            let err =
                                (fast[k] - dense[k]).norm() / dense[k].norm().max(1e-9 * scale);
                            worst = worst.max(err);
                            // Measured: 1.9e-10 at worst (0.01 Hz, where
                            // both solves meet the plant's free integrals).
                            assert!(err < 1e-8, "{hz} Hz {lp:?} unknown {k}: {err:e}");
                        }
                    }
                }
            }
        }
        assert!(worst > 0.0, "the two solves are different arithmetic");
    }

    #[test]
    fn log_frequencies_span_the_range_evenly_in_log() {
        let f = log_frequencies(1.0, 1000.0, 10);
        assert_eq!(f.len(), 31);
        assert_eq!(f[0], 1.0);
        assert!((f[30] - 1000.0).abs() < 1e-9);
        assert!((f[10] - 10.0).abs() < 1e-12);
        assert!(log_frequencies(0.0, 10.0, 10).is_empty());
        assert!(log_frequencies(10.0, 1.0, 10).is_empty());
    }

    /// The inputs' columns are the model's: 1/L_d and 1/L_q on the
    /// currents, -1/m_l on the support rate for a force along +x.
    #[test]
    fn input_columns_are_the_windings_and_the_carriage() {
        let model = paper_model(Feedback::SemiClosed);
        let (b_ud, b_uq, b_f) = input_columns(&model);
        let motor = &model.drive.motor;
        let mut want = Vect::zeros();
        want[ix::I_D] = 1.0 / motor.ld_h;
        assert!((b_ud - want).norm() < 1e-12 * want.norm(), "{b_ud}");
        want = Vect::zeros();
        want[ix::I_Q] = 1.0 / motor.lq_h;
        assert!((b_uq - want).norm() < 1e-12 * want.norm(), "{b_uq}");
        want = Vect::zeros();
        want[ix::SUPPORT_RATE] = -1.0 / model.drive.mechanics.load_mass_kg;
        assert!((b_f - want).norm() < 1e-12 * want.norm(), "{b_f}");
    }

    /// What the operating point adds (d-q cross-coupling, the steady q
    /// current's terms, the friction slope) is the Jacobian of the model's
    /// own derivative there: central differences of `Physics::Held` at a
    /// slow feed (0.5 mm/s, where the friction's slope is 25 % of its
    /// peak) in every column the mesh stiffness's phase does not enter.
    #[test]
    fn operating_point_terms_are_the_models_jacobian() {
        let model = paper_model(Feedback::SemiClosed);
        let op = OperatingPoint::at_feed(&model, 0.5e-3, FRICTION_N);
        assert!(friction_slope_n_s_per_m(&model, &op) > 0.2 * FRICTION_N / 1e-3);
        let plant = linearised_plant(&model, &op);
        let inputs = Inputs {
            speed: SpeedProfile::constant(op.motor_speed_rad_s).into(),
            friction_n: op.friction_n,
            ..Inputs::quiet()
        };
        let mut x0 = State::zeros();
        x0[ix::OMEGA_M] = op.motor_speed_rad_s;
        x0[ix::I_Q] = steady_q_current_a(&model, &op);
        let held = Physics::Held(Dq { d: 3.0, q: 40.0 });
        for (j, h) in [
            (ix::OMEGA_M, 1e-4),
            (ix::TWIST_RATE, 1e-4),
            (ix::MESH_RATE, 1e-7),
            (ix::SUPPORT_RATE, 1e-7),
            (ix::I_D, 1e-4),
            (ix::I_Q, 1e-4),
        ] {
            let (mut up, mut down) = (x0, x0);
            up[j] += h;
            down[j] -= h;
            let numeric = (model.derivative(&up, 0.0, &inputs, held)
                - model.derivative(&down, 0.0, &inputs, held))
                / (2.0 * h);
            let ours = plant.a.column(j).into_owned();
            let scale = ours.amax().max(numeric.amax());
            assert!(
                (numeric - ours).amax() < 1e-6 * scale,
                "column {j}: numeric {numeric} ours {ours}"
            );
        }
    }

    /// Continuous control, at rest (no cross-coupling): the speed loop's
    /// open loop L_s = C_s omega_m / i_q* must be the tuner's two-mass plant
    /// closed by the same PI, K_t M C_i / (L s + R + C_i + K_e K_t M) (k_p +
    /// k_i / s), wherever the mesh and support compliance (rigid in the
    /// two-mass model) do not matter. The carriage on that compliance has
    /// an apparent inertia J_c / (1 - w^2 / w_a^2), w_a = sqrt(k_eq / m_l),
    /// so the motor's admittance, and L_s with it, moves by about
    /// (J_c / J) (w / w_a)^2: 0.27 % at 10 Hz (w_a / 2 pi = 178 Hz). The
    /// tolerance is 1.5 times that (the back-EMF term of the current loop
    /// only shrinks it) plus 1e-9.
    #[test]
    fn continuous_speed_loop_is_the_two_mass_plant_at_low_frequency() {
        let drive = FeedDrive::paper();
        let model = drive.model().unwrap();
        let rest = OperatingPoint {
            motor_speed_rad_s: 0.0,
            friction_n: 0.0,
        };
        let lin = Linearised::new(&model, &rest, Control::Continuous, Feedback::SemiClosed);
        let plant = SpeedPlant::from_drive(&drive, PlantModel::TwoMass, 0.0);
        let (kp, ki) = (model.control.speed.kp, model.control.speed.ki);
        let m = &drive.mechanics;
        let r_over_i = model.pitch_radius_m / m.ratio;
        let k_eq = 1.0
            / (1.0 / (model.curve.mean_n_per_m * model.cos_alpha_n)
                + 1.0 / m.support_stiffness_n_per_m);
        let w_a = (k_eq / m.load_mass_kg).sqrt();
        let share = m.load_mass_kg * r_over_i * r_over_i / drive.reflected_inertia_kg_m2();
        eprintln!("w_a = {:.1} Hz, carriage share of J {share:.3}", w_a / TAU);
        for hz in [0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0] {
            let w = TAU * hz;
            let ours = lin.loop_gain(w, Loop::Speed);
            let two_mass = plant.response(w) * continuous_pi(kp, ki, w);
            let deviation = (ours / two_mass - 1.0).norm();
            let bound = 1.5 * share * (w / w_a).powi(2) + 1e-9;
            eprintln!(
                "{hz:5.1} Hz: |L| {:.5} vs {:.5}, {:8.3} vs {:8.3} deg, deviation {deviation:.2e} (bound {bound:.2e})",
                ours.norm(),
                two_mass.norm(),
                ours.arg().to_degrees(),
                two_mass.arg().to_degrees()
            );
            assert!(deviation < bound, "{hz} Hz: {ours} vs {two_mass}");
        }
    }

    /// The loop's crossovers from above below `top_hz` (every one, not only
    /// the first).
    fn crossovers_hz(l: impl Fn(f64) -> Cx, top_hz: f64) -> Vec<f64> {
        let grid = log_frequencies(MARGIN_FROM_HZ, top_hz, SCAN_PER_DECADE);
        (1..grid.len())
            .filter(|&k| l(grid[k - 1]).norm() >= 1.0 && l(grid[k]).norm() < 1.0)
            .map(|k| bisect_log(|f| l(f).norm().ln(), grid[k - 1], grid[k]))
            .collect()
    }

    /// The check: a sampled loop's phase lag at crossover is the
    /// delay's omega T. For the current loop, sampled against continuous at
    /// the same w, L_sampled / L_continuous = [C(z) / C(j w)] z^-1 ZOH(w)
    /// (the plant i_q / u_q is the same; the d loop's own sampling reaches
    /// it only through the cross-coupling, second order). z^-1 is the
    /// computation delay, -w T; the ZOH's phase is -w T / 2 (its magnitude
    /// sinc(w T / 2) has none). The backward-Euler PI is not the continuous
    /// one: k_i T / (1 - e^{-j w T}) = (k_i / (j w)) (x / sin x) e^{j x},
    /// x = w T / 2, a lead of x on the integral part. So
    ///   arg L_s - arg L_c - arg[C(z) / C(j w)] = -(w T + w T / 2),
    /// with arg[C(z) / C(j w)] from that closed form (not from the code
    /// under test). Checked at every crossover of the sampled current loop:
    /// the first (501 Hz, in the notch the drive-train resonance cuts into
    /// i_q / u_q through the back-EMF) and the last (1.18 kHz).
    #[test]
    fn sampled_current_loop_lags_by_the_delay_and_half_a_hold_at_crossover() {
        let model = paper_model(Feedback::SemiClosed);
        let op = paper_op(&model);
        let sampled = Linearised::new(&model, &op, Control::Sampled, Feedback::SemiClosed);
        let continuous = Linearised::new(&model, &op, Control::Continuous, Feedback::SemiClosed);
        let tc = 1.0 / model.drive.servo.current_loop_hz;
        let (kp, ki) = (model.control.current_q.kp, model.control.current_q.ki);
        let margins = loop_margins(&sampled, Loop::Current);
        let crossings = crossovers_hz(
            |f| sampled.loop_gain(TAU * f, Loop::Current),
            sampled.controller.nyquist_hz(Loop::Current),
        );
        assert!(crossings.len() >= 2, "{crossings:?}");
        // The reported crossover is the critical one, here the last.
        let last = *crossings.last().unwrap();
        assert!((last - margins.crossover_hz.unwrap()).abs() < 1e-6 * last);
        for fc in crossings {
            let w = TAU * fc;
            let ratio =
                sampled.loop_gain(w, Loop::Current) / continuous.loop_gain(w, Loop::Current);
            let x = 0.5 * w * tc;
            let c_continuous = Cx::new(kp, -ki / w);
            let c_discrete =
                Cx::new(kp, 0.0) + Cx::new(0.0, -ki / w) * (x / x.sin()) * Cx::from_polar(1.0, x);
            let pi_deg = (c_discrete / c_continuous).arg().to_degrees();
            let lag_deg = ratio.arg().to_degrees() - pi_deg;
            let delay_deg = -(1.5 * w * tc).to_degrees();
            eprintln!(
                "crossover {fc:.1} Hz: sampled / continuous {:.3} deg, PI {pi_deg:.3} deg, \
                 lag {lag_deg:.3} deg, -1.5 w T_c {delay_deg:.3} deg",
                ratio.arg().to_degrees()
            );
            assert!(
                (lag_deg - delay_deg).abs() < 1.0,
                "{fc} Hz: {lag_deg} vs {delay_deg}"
            );
        }
    }

    /// Velocity amplitude of the stepped sine, m/s: 8 % of the feed, so the
    /// carriage never slows to where the friction bends (v_s = 1 mm/s).
    const SINE_SPEED_M_S: f64 = 4e-3;
    /// The start from rest has decayed below 0.1 um by then (the speed
    /// loop's 10 Hz mode, zeta 0.34).
    const SETTLE_S: f64 = 1.5;
    /// At least this long a fit, in whole periods.
    const FIT_S: f64 = 2.0;

    /// The phasor a - j b of y = c_0 + c_1 (t - t_mid) + a cos(w t) + b
    /// sin(w t), least squares over the samples in [from, to).
    fn phasor_fit(t: &[f64], y: &[f64], w: f64, from_s: f64, to_s: f64) -> Cx {
        let mid = 0.5 * (from_s + to_s);
        let mut normal = nalgebra::Matrix4::<f64>::zeros();
        let mut rhs = nalgebra::Vector4::<f64>::zeros();
        for (&tk, &yk) in t.iter().zip(y) {
            if tk < from_s || tk >= to_s {
                continue;
            }
            let (s, c) = (w * tk).sin_cos();
            let basis = nalgebra::Vector4::new(1.0, tk - mid, c, s);
            normal += basis * basis.transpose();
            rhs += basis * yk;
        }
        let coef = normal.lu().solve(&rhs).unwrap();
        Cx::new(coef[2], -coef[3])
    }

    /// One stepped-sine measurement on the sampled simulation: x_ref = feed
    /// t + amp (1 - cos w t) on the motor side, the carriage's x_l = x_ref -
    /// TE fitted at w over whole periods after the start, against the FRF.
    /// With the reference's phasor -amp, x_l / x_ref = 1 + TE / amp.
    /// Returns (measured, predicted).
    fn stepped_sine(model: &DriveModel, feedback: Feedback, hz: f64) -> (Cx, Cx) {
        let w = TAU * hz;
        let amp_m = (SINE_SPEED_M_S / w).min(0.2e-3);
        let to_s = SETTLE_S + (FIT_S * hz).ceil() / hz;
        let rad_per_m = model.drive.mechanics.ratio / model.pitch_radius_m;
        let scenario = CoupledScenario {
            control: Control::Sampled,
            motion: Some(
                Motion::feed_with_cosine(FEED_M_S, amp_m, w, to_s + 1.0).scaled(rad_per_m),
            ),
            mesh_error: false,
            dead_time_v: None,
            friction_n: FRICTION_N,
            duration_s: to_s + 1e-3,
            record_hz: model.drive.servo.current_loop_hz,
            window_start_s: 0.0,
            ..CoupledScenario::paper()
        };
        let run = simulate_coupled(model, &scenario).unwrap();
        let te_m = phasor_fit(
            &run.record.time_s,
            &run.record.transmission_error_um,
            w,
            SETTLE_S,
            to_s,
        ) * 1e-6;
        let measured = 1.0 + te_m / amp_m;
        let predicted = position_response(model, &paper_op(model), Control::Sampled, feedback, hz);
        (measured, predicted)
    }

    const STEPPED_SINE_HZ: [f64; 8] = [2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 400.0];

    /// The deliverable: the sampled FRF against stepped sines on the
    /// simulation, within 0.5 dB and 3 deg from 2 Hz to 400 Hz. Also
    /// printed: the following error's response 1 - x_l / x_ref, the part
    /// the feed-forward leaves (a stricter look at the same numbers).
    /// Measured: within 0.06 dB and 0.1 deg, the following error too. The
    /// residual grows toward the drive-train mode (0.05 dB at 400 Hz, 0.14
    /// dB and 0.6 deg at 450 Hz); it does not change with the amplitude and
    /// is the same under continuous control (simulated at 5 us), so it is
    /// neither a nonlinearity nor the sampling: it is the mesh stiffness's
    /// ripple (+-9 % about the mean along the mesh phase, which the
    /// simulation keeps and the FRF averages), as if the mean were 0.5 to
    /// 1 % softer.
    fn stepped_sine_agrees(feedback: Feedback) {
        let model = paper_model(feedback);
        eprintln!("stepped sine, sampled, {feedback}:");
        eprintln!("    Hz   FRF dB  FRF deg   sim dB  sim deg | error: FRF dB deg   sim dB deg");
        let mut worst = (0.0f64, 0.0f64);
        for hz in STEPPED_SINE_HZ {
            let (sim, frf) = stepped_sine(&model, feedback, hz);
            let (e_sim, e_frf) = (1.0 - sim, 1.0 - frf);
            eprintln!(
                "{hz:6.0} {:8.3} {:8.2} {:8.3} {:8.2} | {:8.2} {:7.1} {:8.2} {:7.1}",
                db(frf),
                frf.arg().to_degrees(),
                db(sim),
                sim.arg().to_degrees(),
                db(e_frf),
                e_frf.arg().to_degrees(),
                db(e_sim),
                e_sim.arg().to_degrees()
            );
            let d_db = (db(sim) - db(frf)).abs();
            let d_deg = (sim / frf).arg().to_degrees().abs();
            worst = (worst.0.max(d_db), worst.1.max(d_deg));
            assert!(d_db < 0.5 && d_deg < 3.0, "{hz} Hz: sim {sim} vs FRF {frf}");
        }
        eprintln!("worst: {:.3} dB, {:.2} deg", worst.0, worst.1);
    }

    #[test]
    fn sampled_frf_matches_stepped_sines_semi_closed() {
        stepped_sine_agrees(Feedback::SemiClosed);
    }

    #[test]
    fn sampled_frf_matches_stepped_sines_full_closed() {
        stepped_sine_agrees(Feedback::FullClosed);
    }

    /// Static and peak compliance. Full-closed, the speed PI's integral
    /// drives the scale's error to zero: |x_l / f| falls with w (10 times a
    /// decade). Semi-closed, the loop holds the motor and the carriage
    /// still gives by the transmission outside it: (r/i)^2 / k_r + 1 /
    /// (k_n cos a_n) + 1 / k_s, 2.67e-3 um/N. The peak, by hand: a rigid
    /// drive with an ideal current loop, J s^2 theta = K_t i_q + (r/i) f,
    /// i_q = -C_s(s) (s + k_v) theta, so x_l / f = (r/i)^2 / |J s^2 + K_t
    /// C_s(s) (s + k_v)|, smallest where J w^2 meets the loop's stiffness
    /// K_t (k_i + k_p k_v): 1.34 um/N at 11 Hz for the paper's gains (the
    /// current loop delivering 89 % of i_q* at low frequency makes it
    /// 1.7 um/N at 10.6 Hz). Model and hand estimate within 30 %, the
    /// frequencies within 15 %.
    #[test]
    fn compliance_vanishes_statically_full_closed_and_peaks_where_the_speed_loop_is_soft() {
        let model = paper_model(Feedback::FullClosed);
        let op = paper_op(&model);
        let full = Linearised::new(&model, &op, Control::Sampled, Feedback::FullClosed);
        let semi = Linearised::new(&model, &op, Control::Sampled, Feedback::SemiClosed);
        let c = |lin: &Linearised, hz: f64| lin.compliance(TAU * hz).norm() * 1e6;
        let lows = [1e-5, 1e-4, 1e-3, 1e-2];
        let full_lows: Vec<f64> = lows.iter().map(|&f| c(&full, f)).collect();
        let semi_lows: Vec<f64> = lows.iter().map(|&f| c(&semi, f)).collect();
        eprintln!("compliance at {lows:?} Hz: full {full_lows:?} semi {semi_lows:?} um/N");
        for k in 1..lows.len() {
            let ratio = full_lows[k] / full_lows[k - 1];
            assert!((ratio - 10.0).abs() < 0.2, "full-closed: {full_lows:?}");
        }
        let m = &model.drive.mechanics;
        let r_over_i = model.pitch_radius_m / m.ratio;
        let static_um_per_n = 1e6
            * (r_over_i * r_over_i / m.reducer_stiffness_n_m_per_rad
                + 1.0 / (model.curve.mean_n_per_m * model.cos_alpha_n)
                + 1.0 / m.support_stiffness_n_per_m);
        eprintln!("transmission's static compliance {static_um_per_n:.4e} um/N");
        assert!(
            (semi_lows[0] / static_um_per_n - 1.0).abs() < 1e-3,
            "{semi_lows:?}"
        );

        let (j, kt) = (
            model.drive.reflected_inertia_kg_m2(),
            model.drive.motor.torque_constant_n_m_per_a(),
        );
        let (kp, ki) = (model.control.speed.kp, model.control.speed.ki);
        let kv = model.drive.position.kv_per_s;
        let hand = |hz: f64| {
            let s = Cx::new(0.0, TAU * hz);
            1e6 * r_over_i * r_over_i
                / (s * s * j + kt * continuous_pi(kp, ki, TAU * hz) * (s + kv)).norm()
        };
        let (hand_hz, hand_peak) = peak_of(hand);
        for (name, lin) in [("full", &full), ("semi", &semi)] {
            let (hz, peak) = peak_of(|f| c(lin, f));
            eprintln!(
                "{name}-closed peak {peak:.3} um/N at {hz:.2} Hz ({:.3} N/um); hand {hand_peak:.3} um/N at {hand_hz:.2} Hz",
                1.0 / peak
            );
            assert!(
                (peak / hand_peak - 1.0).abs() < 0.3,
                "{name}: {peak} vs {hand_peak}"
            );
            assert!(
                (hz / hand_hz - 1.0).abs() < 0.15,
                "{name}: {hz} vs {hand_hz}"
            );
        }
    }

    /// The paper drive's margins and bandwidth in the four combinations
    /// (printed for the record), with what must hold whatever the tuning:
    /// unit gain at low frequency, positive margins, sampling costing phase.
    #[test]
    fn paper_drive_margins_and_bandwidth() {
        let freqs = log_frequencies(1.0, 2000.0, 20);
        let mut pm: Vec<(Control, Feedback, String, f64)> = Vec::new();
        for feedback in [Feedback::SemiClosed, Feedback::FullClosed] {
            let model = paper_model(feedback);
            let op = paper_op(&model);
            for control in [Control::Continuous, Control::Sampled] {
                let started = std::time::Instant::now();
                let frf = frequency_response(&model, &op, control, feedback, &freqs);
                eprintln!(
                    "{control} {feedback} ({:.0} ms): bandwidth {:?} Hz, first resonance {:?} Hz, \
                     compliance peak {:.3} um/N at {:.2} Hz ({:.3} N/um)",
                    started.elapsed().as_secs_f64() * 1e3,
                    frf.bandwidth_hz,
                    frf.first_resonance_hz,
                    frf.compliance_peak_um_per_n,
                    frf.compliance_peak_hz,
                    frf.dynamic_stiffness_n_per_um
                );
                for l in &frf.loops {
                    eprintln!(
                        "  {:8}: crossover {:?} Hz, PM {:?} deg, GM {:?} dB",
                        l.name, l.crossover_hz, l.phase_margin_deg, l.gain_margin_db
                    );
                    assert!(l.phase_margin_deg.unwrap() > 30.0, "{l:?}");
                    assert!(l.gain_margin_db.is_none_or(|g| g > 6.0), "{l:?}");
                    pm.push((
                        control,
                        feedback,
                        l.name.clone(),
                        l.phase_margin_deg.unwrap(),
                    ));
                }
                let first = &frf.points[0];
                assert!(first.position_db.abs() < 0.05 && first.position_deg.abs() < 1.0);
                assert!(first.speed_db.abs() < 0.2 && first.speed_deg.abs() < 1.0);
                let res = frf.first_resonance_hz.unwrap();
                assert!((480.0..560.0).contains(&res), "{res}");
                assert_eq!(frf.points.len(), freqs.len());
                // Unwrapped: no jump of more than 180 deg between neighbours.
                for p in frf.points.windows(2) {
                    assert!((p[1].position_deg - p[0].position_deg).abs() <= 180.0);
                }
            }
            for name in ["current", "speed"] {
                let of = |control: Control| {
                    pm.iter()
                        .find(|p| p.0 == control && p.1 == feedback && p.2 == name)
                        .map(|p| p.3)
                        .unwrap()
                };
                let (c, s) = (of(Control::Continuous), of(Control::Sampled));
                assert!(s < c, "{name}: sampled {s} vs continuous {c}");
            }
        }
        // For the record: the current loop's last crossover (the first is
        // in the drive-train mode's notch), and the phase the sampling costs
        // the speed loop at its crossover as a delay.
        let model = paper_model(Feedback::SemiClosed);
        let op = paper_op(&model);
        let sampled = Linearised::new(&model, &op, Control::Sampled, Feedback::SemiClosed);
        let continuous = Linearised::new(&model, &op, Control::Continuous, Feedback::SemiClosed);
        for (name, lin) in [("continuous", &continuous), ("sampled", &sampled)] {
            let l = |f: f64| lin.loop_gain(TAU * f, Loop::Current);
            let crossings = crossovers_hz(l, sampled.controller.nyquist_hz(Loop::Current));
            let last = *crossings.last().unwrap();
            eprintln!(
                "current loop {name}: crossovers {crossings:.1?} Hz, PM at the last {:.1} deg",
                wrap_deg(180.0 + l(last).arg().to_degrees())
            );
        }
        let fc = loop_margins(&sampled, Loop::Speed).crossover_hz.unwrap();
        let w = TAU * fc;
        let lag = (sampled.loop_gain(w, Loop::Speed) / continuous.loop_gain(w, Loop::Speed)).arg();
        let delay = -lag / w;
        let tuner = model.drive.servo.speed_loop_delay_s();
        eprintln!(
            "speed loop at {fc:.2} Hz: sampling costs {:.3} deg, a delay of {:.0} us; the tuner assumes {:.0} us",
            lag.to_degrees(),
            delay * 1e6,
            tuner * 1e6
        );
        // The tuner's lumped delay errs to the safe side, by less than the
        // backward-Euler lead it leaves out (about 40 us here) and a margin.
        assert!(fc < 20.0, "the speed loop's crossover is {fc} Hz");
        assert!(
            delay > 0.0 && tuner >= delay && tuner - delay < 60e-6,
            "{delay} vs {tuner}"
        );
    }

    /// The README's modes of the mechanics: 543.4 Hz at the paper's mean
    /// mesh stiffness of 5.0925e8 N/m; with feedopt's own mean (4.35e8 N/m)
    /// the mode is lower, nearly as the square root of the stiffness (the
    /// support spring in series).
    #[test]
    fn first_resonance_is_the_readmes_drive_train_mode() {
        let mut model = paper_model(Feedback::SemiClosed);
        let op = paper_op(&model);
        let ours = first_resonance_hz(&linearised_plant(&model, &op)).unwrap();
        let own_mean = model.curve.mean_n_per_m;
        model.curve.mean_n_per_m = 5.0925e8;
        let papers = first_resonance_hz(&linearised_plant(&model, &op)).unwrap();
        eprintln!(
            "first resonance {ours:.2} Hz at {own_mean:.4e} N/m, {papers:.2} Hz at 5.0925e8 N/m"
        );
        assert!((papers - 543.4).abs() < 0.5, "{papers}");
        let sqrt_scaled = papers * (own_mean / 5.0925e8).sqrt();
        assert!(
            ours < papers && (ours / sqrt_scaled - 1.0).abs() < 0.02,
            "{ours}"
        );
    }
}
