//! The servo motor and its vector control (MODEL.md section 6): Clarke and
//! Park transforms, the PMSM d-q model, PI controllers with anti-windup, the
//! cascaded speed/current control, and the inverter dead time. Pure
//! functions of parameter structs; the coupled drive and its integrator use
//! them.
//!
//! [`MotorAlone`] is the motor on its own shaft (J = J_m) under the cascade,
//! the paper's first scenario, as a right-hand side.

pub mod control;
pub mod pmsm;
pub mod transforms;

pub use control::{ControlGains, ControlState, Pi, VectorControl};
pub use pmsm::{DeadTime, PmsmParams};
pub use transforms::{Abc, AlphaBeta, Dq};

/// rpm per rad/s.
pub const RPM_PER_RAD_S: f64 = 60.0 / (2.0 * std::f64::consts::PI);

/// State of the motor alone: mechanical angle and speed, d-q currents, and
/// the three PI integrals.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MotorState {
    pub angle_rad: f64,
    pub speed_rad_s: f64,
    pub current: Dq,
    pub control: ControlState,
}

/// The motor driving only its own rotor inertia against a load torque.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorAlone {
    pub motor: PmsmParams,
    pub control: VectorControl,
    pub dead_time: Option<DeadTime>,
}

impl MotorAlone {
    pub fn paper() -> Self {
        Self {
            motor: PmsmParams::paper(),
            control: VectorControl::paper(),
            dead_time: None,
        }
    }

    /// Applied voltage: the controller's command plus the dead-time error.
    #[inline]
    fn applied_voltage(&self, x: &MotorState, command: Dq) -> Dq {
        match &self.dead_time {
            Some(dt) => {
                let theta_e = self.motor.pole_pairs as f64 * x.angle_rad;
                let err = dt.voltage_error_dq(x.current, theta_e);
                Dq {
                    d: command.d + err.d,
                    q: command.q + err.q,
                }
            }
            None => command,
        }
    }

    /// Time derivative of the state for a speed command (rad/s) and load torque (N m).
    #[inline]
    pub fn derivative(&self, x: &MotorState, speed_ref_rad_s: f64, load_n_m: f64) -> MotorState {
        let out = self
            .control
            .evaluate(speed_ref_rad_s, x.speed_rad_s, x.current, &x.control);
        let u = self.applied_voltage(x, out.voltage);
        let torque = self.motor.torque_n_m(x.current);
        MotorState {
            angle_rad: x.speed_rad_s,
            speed_rad_s: (torque - load_n_m) / self.motor.inertia_kg_m2,
            current: self.motor.current_derivatives(x.current, u, x.speed_rad_s),
            control: out.state_rate,
        }
    }

    /// One classical RK4 step of length `h` at constant command and load.
    /// The motor alone is mildly stiff (current loop near 8e3 1/s): steps
    /// up to about 20 us are stable and accurate.
    pub fn rk4_step(
        &self,
        x: &MotorState,
        h: f64,
        speed_ref_rad_s: f64,
        load_n_m: f64,
    ) -> MotorState {
        rk4(x, h, |x| self.derivative(x, speed_ref_rad_s, load_n_m))
    }

    /// Time derivative of the motor alone under a voltage command held by
    /// a digital drive (plus the dead-time error) and a load torque: the
    /// continuous controller's states do not move.
    #[inline]
    pub fn held_derivative(&self, x: &MotorState, command: Dq, load_n_m: f64) -> MotorState {
        let u = self.applied_voltage(x, command);
        let torque = self.motor.torque_n_m(x.current);
        MotorState {
            angle_rad: x.speed_rad_s,
            speed_rad_s: (torque - load_n_m) / self.motor.inertia_kg_m2,
            current: self.motor.current_derivatives(x.current, u, x.speed_rad_s),
            control: ControlState::default(),
        }
    }

    /// [`Self::rk4_step`] under a held voltage command.
    pub fn rk4_held_step(&self, x: &MotorState, h: f64, command: Dq, load_n_m: f64) -> MotorState {
        rk4(x, h, |x| self.held_derivative(x, command, load_n_m))
    }

    /// Electrical input power at a state, W (for energy checks).
    pub fn electrical_power_w(&self, x: &MotorState, speed_ref_rad_s: f64) -> f64 {
        let out = self
            .control
            .evaluate(speed_ref_rad_s, x.speed_rad_s, x.current, &x.control);
        self.motor
            .electrical_power_w(x.current, self.applied_voltage(x, out.voltage))
    }
}

/// One classical RK4 step of length `h` of x' = f(x).
#[inline]
fn rk4(x: &MotorState, h: f64, f: impl Fn(&MotorState) -> MotorState) -> MotorState {
    let k1 = f(x);
    let k2 = f(&x.axpy(0.5 * h, &k1));
    let k3 = f(&x.axpy(0.5 * h, &k2));
    let k4 = f(&x.axpy(h, &k3));
    x.axpy(h / 6.0, &k1)
        .axpy(h / 3.0, &k2)
        .axpy(h / 3.0, &k3)
        .axpy(h / 6.0, &k4)
}

impl MotorState {
    #[inline]
    /// self + h k, component-wise (for explicit integrators).
    pub fn axpy(&self, h: f64, k: &MotorState) -> MotorState {
        MotorState {
            angle_rad: self.angle_rad + h * k.angle_rad,
            speed_rad_s: self.speed_rad_s + h * k.speed_rad_s,
            current: Dq {
                d: self.current.d + h * k.current.d,
                q: self.current.q + h * k.current.q,
            },
            control: ControlState {
                speed: self.control.speed + h * k.control.speed,
                d: self.control.d + h * k.control.d,
                q: self.control.q + h * k.control.q,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Classical RK4 at a fixed step: the electrical and current-loop poles
    /// are below 1e4 rad/s, so 5 us is deep inside stability and accuracy.
    fn rk4(sys: &MotorAlone, x: &MotorState, h: f64, w_ref: f64, load: f64) -> MotorState {
        sys.rk4_step(x, h, w_ref, load)
    }

    struct StepResult {
        overshoot_pct: f64,
        settling_ms: f64,
        speed_after_load_rpm: f64,
        steady_iq_a: f64,
    }

    /// MODEL.md section 7, motor alone: 500 r/min with 0.2 N m, speed step to
    /// 750.73 r/min at 0.4 s, load step to 0.64 N m at 0.6 s.
    fn motor_step(sys: &MotorAlone, h: f64) -> StepResult {
        let final_rpm = 750.73;
        let mut x = MotorState::default();
        let (mut t, mut peak, mut last_outside) = (0.0, 0.0_f64, 0.4);
        let mut steady_iq = 0.0;
        let n = (0.8 / h).round() as usize;
        for _ in 0..n {
            let w_ref = if t < 0.4 { 500.0 } else { final_rpm } / RPM_PER_RAD_S;
            let load = if t < 0.6 { 0.2 } else { 0.64 };
            x = rk4(sys, &x, h, w_ref, load);
            t += h;
            let rpm = x.speed_rad_s * RPM_PER_RAD_S;
            if (0.4..0.6).contains(&t) {
                peak = peak.max(rpm);
                if (rpm - final_rpm).abs() > 0.02 * final_rpm {
                    last_outside = t;
                }
            }
            if t < 0.4 {
                steady_iq = x.current.q;
            }
        }
        StepResult {
            overshoot_pct: (peak - final_rpm) / final_rpm * 100.0,
            settling_ms: (last_outside - 0.4) * 1e3,
            speed_after_load_rpm: x.speed_rad_s * RPM_PER_RAD_S,
            steady_iq_a: steady_iq,
        }
    }

    /// MODEL.md: the continuous-time model gives about 3.2 % overshoot and
    /// about 23 ms settling (2 % band around the final speed, timed from the
    /// step); the paper measured 2.6 % and about 20 ms on its Simulink model.
    #[test]
    fn motor_step_reproduces_the_papers_overshoot_and_settling() {
        let r = motor_step(&MotorAlone::paper(), 5e-6);
        eprintln!(
            "motor step: overshoot {:.3} %, settling {:.2} ms",
            r.overshoot_pct, r.settling_ms
        );
        assert!(
            (r.overshoot_pct - 3.2).abs() < 0.3,
            "overshoot {}",
            r.overshoot_pct
        );
        assert!(
            (r.settling_ms - 23.0).abs() < 3.0,
            "settling {}",
            r.settling_ms
        );
        // The speed integrator removes the load step's offset by 0.8 s.
        assert!(
            (r.speed_after_load_rpm - 750.73).abs() < 0.5,
            "{}",
            r.speed_after_load_rpm
        );
        // Steady state before the step: i_q = T_L / K_t exactly.
        assert!(
            (r.steady_iq_a - 0.2 / 0.5151).abs() < 1e-4,
            "{}",
            r.steady_iq_a
        );
    }

    #[test]
    fn motor_step_converges_as_the_step_shrinks() {
        let sys = MotorAlone::paper();
        let a = motor_step(&sys, 20e-6);
        let b = motor_step(&sys, 10e-6);
        let c = motor_step(&sys, 5e-6);
        assert!((a.overshoot_pct - c.overshoot_pct).abs() < 1e-3);
        assert!((b.overshoot_pct - c.overshoot_pct).abs() < 1e-4);
    }

    /// Energy over a run: integral of electrical power = integral of copper
    /// loss + change of kinetic and magnetic energy + work done on the load.
    #[test]
    fn energy_balance_over_a_run() {
        let sys = MotorAlone {
            dead_time: Some(DeadTime::new(6.2)),
            ..MotorAlone::paper()
        };
        let (h, w_ref, load) = (2e-6, 600.0 / RPM_PER_RAD_S, 0.3);
        let mut x = MotorState::default();
        let energy = |x: &MotorState| {
            0.5 * sys.motor.inertia_kg_m2 * x.speed_rad_s.powi(2)
                + sys.motor.magnetic_energy_j(x.current)
        };
        let e0 = energy(&x);
        let (mut input, mut loss, mut work) = (0.0, 0.0, 0.0);
        let power = |x: &MotorState| {
            (
                sys.electrical_power_w(x, w_ref),
                sys.motor.copper_loss_w(x.current),
                load * x.speed_rad_s,
            )
        };
        let mut p_prev = power(&x);
        for _ in 0..50_000 {
            x = rk4(&sys, &x, h, w_ref, load);
            let p = power(&x);
            input += 0.5 * h * (p.0 + p_prev.0);
            loss += 0.5 * h * (p.1 + p_prev.1);
            work += 0.5 * h * (p.2 + p_prev.2);
            p_prev = p;
        }
        let stored = energy(&x) - e0;
        let imbalance = input - loss - stored - work;
        assert!(input > 1.0, "{input}");
        assert!(
            imbalance.abs() < 1e-4 * input,
            "in {input} loss {loss} stored {stored} work {work}"
        );
    }
}
