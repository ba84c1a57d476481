//! The digital servo: the loops as a drive computes them, at their own
//! sampling rates with a computation delay, and the sensors they read.
//!
//! * [`Control::Continuous`] is the paper's ideal controller (MODEL.md
//!   section 6): every PI integral is a state of the ODE.
//! * [`Control::Sampled`] runs the cascade as discrete-time controllers
//!   ([`Digital`]) at the rates of [`ServoLoops`]; between samples the
//!   voltage command is held (zero-order hold in the d-q frame) and the
//!   ODE sees it as an input.
//!
//! The sampled cascade, one interrupt every current-loop period T_c:
//!   1. position loop (every T_p, when the scenario closes it):
//!      omega* = (i / r) (k_v (x_ref - x_fb) + k_vff v_ref),
//!      i_ff = k_aff J alpha_ref / K_t,
//!      with x_fb the motor encoder through the gear ratio (`semi_closed`)
//!      or the linear scale on the carriage (`full_closed`);
//!      without it omega* is the speed command at the sample;
//!   2. speed loop (every T_s): omega_hat = first-order low-pass of
//!      (theta_enc,k - theta_enc,k-1) / T_s; i_q* = PI(omega* - omega_hat) + i_ff;
//!   3. current loops (every T_c): u = PI(i* - i), i_d* = 0.
//!
//! The outer loops hand their outputs to the inner ones within the same
//! interrupt; the voltage computed at t_k is applied from t_(k+1) (one
//! sample of computation delay) and held for one period. Each discrete PI
//! integrates by backward Euler, I_k = I_(k-1) + T e_k, u_k = k_p e_k + k_i I_k
//! (the continuous gains, so C(z) = k_p + k_i T / (1 - z^-1)), with the
//! same conditional-integration anti-windup as the continuous one.
//!
//! Defaults (a current industrial servo drive): current loop 16 kHz, speed
//! loop 8 kHz (the 62.5 us and 125 us of Moog's MSD Servo Drive at 8 kHz
//! switching, Device Help 02/2018, section 7.1), position loop 4 kHz; a
//! 2^20 counts per revolution motor encoder (20-bit absolute encoders are
//! the servo motors' standard); the differenced speed smoothed by a 1 kHz
//! first-order low-pass; a linear scale of 0.01 um measuring step (the
//! absolute sealed scales machine tools use, e.g. HEIDENHAIN's LC 400
//! series with EnDat), without noise unless asked for.

use crate::motor::control::Pi;
use crate::motor::transforms::Dq;
use crate::range::Range;
use serde::{Deserialize, Serialize};

/// Which controller model a run uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Control {
    /// The paper's ideal continuous cascade.
    #[default]
    Continuous,
    /// Discrete loops at their sampling rates with a computation delay,
    /// a zero-order hold and quantised sensors.
    Sampled,
}

impl Control {
    pub const NAMES: [&'static str; 2] = ["continuous", "sampled"];

    pub fn as_str(self) -> &'static str {
        match self {
            Control::Continuous => "continuous",
            Control::Sampled => "sampled",
        }
    }
}

impl std::fmt::Display for Control {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.as_str())
    }
}

/// Where the position loop reads the position.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Feedback {
    /// The motor encoder through the reducer and pinion: the transmission
    /// error is outside the loop.
    #[default]
    SemiClosed,
    /// A linear scale on the carriage: the loop sees the carriage itself.
    FullClosed,
}

impl Feedback {
    pub const NAMES: [&'static str; 2] = ["semi_closed", "full_closed"];

    pub fn as_str(self) -> &'static str {
        match self {
            Feedback::SemiClosed => "semi_closed",
            Feedback::FullClosed => "full_closed",
        }
    }
}

impl std::fmt::Display for Feedback {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.as_str())
    }
}

/// The P position controller with feed-forward.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PositionLoop {
    /// Position gain k_v: speed command per position error, 1/s.
    pub kv_per_s: f64,
    /// Speed feed-forward, the fraction of the commanded speed (0..=1).
    pub velocity_feedforward: f64,
    /// Acceleration (torque) feed-forward, the fraction of J alpha_ref /
    /// K_t with the drive's reflected inertia (0..=1).
    pub acceleration_feedforward: f64,
    pub feedback: Feedback,
}

impl Default for PositionLoop {
    fn default() -> Self {
        Self {
            kv_per_s: DEFAULT_KV_PER_S,
            velocity_feedforward: 1.0,
            acceleration_feedforward: 1.0,
            feedback: Feedback::SemiClosed,
        }
    }
}

/// The position gain when none is given, 1/s (1.2 (m/min)/mm, a
/// conservative machine-tool setting that the paper's slow speed loop,
/// closed near 10 Hz, carries with M_s below 1.4).
pub const DEFAULT_KV_PER_S: f64 = 20.0;

/// Sampling rates and sensors of the digital drive.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ServoLoops {
    pub current_loop_hz: f64,
    pub speed_loop_hz: f64,
    pub position_loop_hz: f64,
    /// Motor encoder resolution, counts per revolution.
    pub encoder_counts_per_rev: f64,
    /// Corner of the first-order low-pass on the differenced speed, Hz
    /// (0: unfiltered).
    pub speed_filter_hz: f64,
    /// Linear scale measuring step, um.
    pub scale_resolution_um: f64,
    /// Standard deviation of white noise on the scale reading, um (0: none).
    pub scale_noise_um: f64,
    /// Seed of the scale noise.
    pub seed: u64,
}

impl Default for ServoLoops {
    fn default() -> Self {
        Self {
            current_loop_hz: 16_000.0,
            speed_loop_hz: 8_000.0,
            position_loop_hz: 4_000.0,
            encoder_counts_per_rev: (1u64 << 20) as f64,
            speed_filter_hz: 1_000.0,
            scale_resolution_um: 0.01,
            scale_noise_um: 0.0,
            seed: 0,
        }
    }
}

/// Ranges of the servo's settings (see [`crate::range`]).
pub mod limits {
    use super::Range;
    pub const CURRENT_LOOP_HZ: Range = Range::closed(1_000.0, 100_000.0, "Hz");
    pub const SPEED_LOOP_HZ: Range = Range::closed(100.0, 100_000.0, "Hz");
    pub const POSITION_LOOP_HZ: Range = Range::closed(10.0, 100_000.0, "Hz");
    pub const ENCODER_COUNTS_PER_REV: Range = Range::closed(64.0, 4.294_967_296e9, "");
    pub const SPEED_FILTER_HZ: Range = Range::closed(0.0, 50_000.0, "Hz");
    pub const SCALE_RESOLUTION_UM: Range = Range::closed(1e-4, 100.0, "um");
    pub const SCALE_NOISE_UM: Range = Range::closed(0.0, 100.0, "um");
    pub const KV_PER_S: Range = Range::closed(0.0, 1_000.0, "1/s");
    pub const FEEDFORWARD: Range = Range::closed(0.0, 1.0, "");
}

impl ServoLoops {
    /// Current-loop periods per speed-loop and per position-loop period.
    /// The rates must divide the current loop's: a drive runs its outer
    /// loops every n-th interrupt.
    pub fn ratios(&self) -> Result<(usize, usize), String> {
        let ratio = |name: &str, hz: f64| -> Result<usize, String> {
            let n = self.current_loop_hz / hz;
            let k = n.round();
            if k < 1.0 || (n - k).abs() > 1e-9 * n {
                return Err(format!(
                    "{name}: {} Hz does not divide the current loop's {} Hz",
                    crate::range::num(hz),
                    crate::range::num(self.current_loop_hz)
                ));
            }
            Ok(k as usize)
        };
        let ns = ratio("speed_loop_hz", self.speed_loop_hz)?;
        let np = ratio("position_loop_hz", self.position_loop_hz)?;
        if np % ns != 0 {
            return Err(format!(
                "position_loop_hz: {} Hz does not divide the speed loop's {} Hz",
                crate::range::num(self.position_loop_hz),
                crate::range::num(self.speed_loop_hz)
            ));
        }
        Ok((ns, np))
    }

    /// Check every setting against its range; the error names the field.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        use limits::*;
        let checks: [(&'static str, &Range, f64); 7] = [
            ("current_loop_hz", &CURRENT_LOOP_HZ, self.current_loop_hz),
            ("speed_loop_hz", &SPEED_LOOP_HZ, self.speed_loop_hz),
            ("position_loop_hz", &POSITION_LOOP_HZ, self.position_loop_hz),
            (
                "encoder_counts_per_rev",
                &ENCODER_COUNTS_PER_REV,
                self.encoder_counts_per_rev,
            ),
            ("speed_filter_hz", &SPEED_FILTER_HZ, self.speed_filter_hz),
            (
                "scale_resolution_um",
                &SCALE_RESOLUTION_UM,
                self.scale_resolution_um,
            ),
            ("scale_noise_um", &SCALE_NOISE_UM, self.scale_noise_um),
        ];
        for (field, range, v) in checks {
            range.check(v).map_err(|e| (field, e.to_string()))?;
        }
        self.ratios().map_err(|e| ("loop rates", e))?;
        Ok(())
    }

    /// The speed filter's pole a: y_k = a y_(k-1) + (1 - a) x_k.
    pub fn speed_filter_pole(&self) -> f64 {
        if self.speed_filter_hz <= 0.0 {
            0.0
        } else {
            (-std::f64::consts::TAU * self.speed_filter_hz / self.speed_loop_hz).exp()
        }
    }

    /// The speed loop's delay as the tuner sees it, s: half a speed
    /// period for the differenced speed, the filter's group delay
    /// a T_s / (1 - a), and (T_s - T_c) / 2 for the current command held
    /// over a speed period and re-sampled by the current loop. The current
    /// loop's own delay acts inside a loop an order faster and costs the
    /// speed loop a few microseconds; the backward-Euler PI's phase lead
    /// (about 40 us at the paper drive's crossover) is left out, to the
    /// safe side. 199 us with the defaults; the frequency response of the
    /// sampled loops puts the paper drive's at 166 us (tested).
    pub fn speed_loop_delay_s(&self) -> f64 {
        let t_s = 1.0 / self.speed_loop_hz;
        let t_c = 1.0 / self.current_loop_hz;
        let a = self.speed_filter_pole();
        0.5 * t_s + a * t_s / (1.0 - a) + 0.5 * (t_s - t_c)
    }

    /// Encoder quantum, rad.
    pub fn encoder_quantum_rad(&self) -> f64 {
        std::f64::consts::TAU / self.encoder_counts_per_rev
    }
}

impl PositionLoop {
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        use limits::*;
        KV_PER_S
            .check(self.kv_per_s)
            .map_err(|e| ("kv_per_s", e.to_string()))?;
        FEEDFORWARD
            .check(self.velocity_feedforward)
            .map_err(|e| ("velocity_feedforward", e.to_string()))?;
        FEEDFORWARD
            .check(self.acceleration_feedforward)
            .map_err(|e| ("acceleration_feedforward", e.to_string()))?;
        Ok(())
    }
}

/// An encoder reading: the angle floored to whole counts, rad.
#[inline]
pub fn quantise(value: f64, quantum: f64) -> f64 {
    // Not f64::floor: a libm call on x86-64's baseline (the same numbers,
    // but for -0.0, which reads as +0.0).
    crate::numeric::floor(value / quantum) * quantum
}

/// A discrete PI by backward Euler with conditional-integration
/// anti-windup: I_k = I_(k-1) + T e_k unless the output is clamped and the
/// error pushes it further.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiscretePi {
    pub pi: Pi,
    pub period_s: f64,
    pub integral: f64,
}

impl DiscretePi {
    pub fn new(pi: Pi, period_s: f64) -> Self {
        Self {
            pi,
            period_s,
            integral: 0.0,
        }
    }

    /// One sample: the output for error `e` (with `extra` added before the limit).
    #[inline]
    pub fn sample(&mut self, e: f64, extra: f64) -> f64 {
        let integral = self.integral + self.period_s * e;
        let raw = self.pi.kp * e + self.pi.ki * integral + extra;
        match self.pi.limit {
            Some(limit) if raw.abs() > limit => {
                if e * raw <= 0.0 {
                    self.integral = integral;
                }
                limit.copysign(raw)
            }
            _ => {
                self.integral = integral;
                raw
            }
        }
    }
}

/// A small deterministic generator of normal deviates (SplitMix64 and the
/// Box-Muller transform): the scale noise of a seed is the same on every
/// machine.
#[derive(Debug, Clone, Copy)]
pub struct Noise {
    state: u64,
    spare: Option<f64>,
}

impl Noise {
    pub fn new(seed: u64) -> Self {
        Self {
            state: seed ^ 0x9E37_79B9_7F4A_7C15,
            spare: None,
        }
    }

    fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform on (0, 1].
    fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 1.0) * (1.0 / (1u64 << 53) as f64)
    }

    /// A standard normal deviate.
    pub fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let (u1, u2) = (self.uniform(), self.uniform());
        let r = (-2.0 * u1.ln()).sqrt();
        let phi = std::f64::consts::TAU * u2;
        self.spare = Some(r * phi.sin());
        r * phi.cos()
    }
}

/// What the digital controller measures at a sample instant (true values;
/// the controller quantises them as its sensors do).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measured {
    /// Absolute motor angle, rad.
    pub motor_angle_rad: f64,
    /// Absolute carriage position, m.
    pub carriage_m: f64,
    pub current: Dq,
}

/// What the command asks for at a sample instant, on the motor side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    pub speed_rad_s: f64,
    /// Absolute commanded motor angle, rad.
    pub angle_rad: f64,
    pub accel_rad_s2: f64,
}

/// The running digital cascade of one run.
#[derive(Debug, Clone)]
pub struct Digital {
    pub loops: ServoLoops,
    pub position: Option<PositionLoop>,
    speed_due: Every,
    position_due: Every,
    speed_pi: DiscretePi,
    current_d: DiscretePi,
    current_q: DiscretePi,
    /// Motor rad per carriage m, i / r.
    rad_per_m: f64,
    /// J / K_t: A per rad/s^2 of motor acceleration.
    accel_current_a_s2: f64,
    quantum_rad: f64,
    filter_pole: f64,
    /// The encoder at the previous speed sample (None before the first).
    encoder_prev: Option<f64>,
    speed_hat: f64,
    speed_cmd: f64,
    current_ff: f64,
    iq_ref: f64,
    /// Voltage applied over the current interval, and the one computed for the next.
    applied: Dq,
    noise: Noise,
    pub samples: usize,
}

/// A loop that runs every `every`-th sample from the first: `n % every ==
/// 0` for samples taken in turn, counted down (the modulo was an integer
/// division a sample).
#[derive(Debug, Clone, Copy)]
struct Every {
    every: usize,
    due_in: usize,
}

impl Every {
    fn new(every: usize) -> Self {
        debug_assert!(every >= 1);
        Self { every, due_in: 0 }
    }

    /// Whether the loop runs at this sample.
    #[inline]
    fn tick(&mut self) -> bool {
        let due = self.due_in == 0;
        self.due_in = if due { self.every } else { self.due_in } - 1;
        due
    }
}

/// The fixed numbers a [`Digital`] cascade is built from.
#[derive(Debug, Clone, Copy)]
pub struct Plant {
    pub speed: Pi,
    pub current: Pi,
    /// i / r, motor rad per carriage m.
    pub rad_per_m: f64,
    /// Reflected inertia over the torque constant, A s^2/rad.
    pub accel_current_a_s2: f64,
}

impl Digital {
    pub fn new(
        loops: ServoLoops,
        position: Option<PositionLoop>,
        plant: Plant,
    ) -> Result<Self, String> {
        let (ns, np) = loops.ratios()?;
        let tc = 1.0 / loops.current_loop_hz;
        Ok(Self {
            speed_due: Every::new(ns),
            position_due: Every::new(np),
            speed_pi: DiscretePi::new(plant.speed, ns as f64 * tc),
            current_d: DiscretePi::new(plant.current, tc),
            current_q: DiscretePi::new(plant.current, tc),
            rad_per_m: plant.rad_per_m,
            accel_current_a_s2: plant.accel_current_a_s2,
            quantum_rad: loops.encoder_quantum_rad(),
            filter_pole: loops.speed_filter_pole(),
            encoder_prev: None,
            speed_hat: 0.0,
            speed_cmd: 0.0,
            current_ff: 0.0,
            iq_ref: 0.0,
            applied: Dq { d: 0.0, q: 0.0 },
            noise: Noise::new(loops.seed),
            samples: 0,
            loops,
            position,
        })
    }

    /// The current-loop period, s: the step the ODE takes.
    pub fn period_s(&self) -> f64 {
        1.0 / self.loops.current_loop_hz
    }

    /// The speed the controller estimates, rad/s.
    pub fn speed_estimate_rad_s(&self) -> f64 {
        self.speed_hat
    }

    /// One interrupt at sample `n`: run the loops due, and return the
    /// voltage to hold over [t_n, t_(n+1)) (the one computed a sample ago).
    /// Always inlined: the time loop's AVX2 build compiles it for AVX2.
    #[inline(always)]
    pub fn sample(&mut self, n: usize, m: &Measured, c: &Command) -> Dq {
        debug_assert_eq!(n, self.samples, "samples are taken in turn from 0");
        let position_due = self.position_due.tick();
        let speed_due = self.speed_due.tick();
        // Read only when a loop that uses it runs (its division was 5 % of
        // a sampled study's time in the profile, at every current sample).
        let encoder = if position_due || speed_due {
            quantise(m.motor_angle_rad, self.quantum_rad)
        } else {
            0.0
        };
        if position_due {
            match &self.position {
                Some(p) => {
                    let x_ref = c.angle_rad / self.rad_per_m;
                    let x_fb = match p.feedback {
                        Feedback::SemiClosed => encoder / self.rad_per_m,
                        Feedback::FullClosed => {
                            let res = self.loops.scale_resolution_um * 1e-6;
                            let noise = if self.loops.scale_noise_um > 0.0 {
                                self.loops.scale_noise_um * 1e-6 * self.noise.normal()
                            } else {
                                0.0
                            };
                            quantise(m.carriage_m + noise, res)
                        }
                    };
                    self.speed_cmd = self.rad_per_m * (p.kv_per_s * (x_ref - x_fb))
                        + p.velocity_feedforward * c.speed_rad_s;
                    self.current_ff =
                        p.acceleration_feedforward * self.accel_current_a_s2 * c.accel_rad_s2;
                }
                None => {
                    self.speed_cmd = c.speed_rad_s;
                    self.current_ff = 0.0;
                }
            }
        }
        if speed_due {
            let t_s = self.speed_pi.period_s;
            let raw = match self.encoder_prev {
                Some(prev) => (encoder - prev) / t_s,
                None => 0.0,
            };
            self.encoder_prev = Some(encoder);
            self.speed_hat = self.filter_pole * self.speed_hat + (1.0 - self.filter_pole) * raw;
            self.iq_ref = self
                .speed_pi
                .sample(self.speed_cmd - self.speed_hat, self.current_ff);
        }
        let next = Dq {
            d: self.current_d.sample(-m.current.d, 0.0),
            q: self.current_q.sample(self.iq_ref - m.current.q, 0.0),
        };
        self.samples += 1;
        std::mem::replace(&mut self.applied, next)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_loop_every_kth_sample_runs_where_n_mod_k_is_zero() {
        for every in 1..6 {
            let mut due = Every::new(every);
            for n in 0..100 {
                assert_eq!(due.tick(), n % every == 0, "every {every}, sample {n}");
            }
        }
    }

    #[test]
    fn rates_must_divide_the_current_loop() {
        let ok = ServoLoops::default();
        assert_eq!(ok.ratios().unwrap(), (2, 4));
        assert!(ok.validate().is_ok());
        let bad = ServoLoops {
            speed_loop_hz: 6_000.0,
            ..ok
        };
        assert!(bad.ratios().unwrap_err().contains("speed_loop_hz"));
        let bad = ServoLoops {
            position_loop_hz: 3_200.0,
            speed_loop_hz: 8_000.0,
            ..ok
        };
        // 16 000 / 3200 = 5 periods, not a whole number of speed periods.
        assert!(bad.ratios().unwrap_err().contains("position_loop_hz"));
        let e = ServoLoops {
            encoder_counts_per_rev: 2.0,
            ..ok
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.0, "encoder_counts_per_rev");
    }

    #[test]
    fn the_discrete_pi_integrates_by_backward_euler_and_stops_winding_up() {
        let mut pi = DiscretePi::new(Pi::new(2.0, 100.0).with_limit(10.0), 1e-3);
        // I = 1e-3 * 1.5; u = 2 * 1.5 + 100 * 1.5e-3.
        assert!((pi.sample(1.5, 0.0) - (3.0 + 0.15)).abs() < 1e-15);
        assert!((pi.integral - 1.5e-3).abs() < 1e-18);
        // Pushing into the limit: clamped, the integral held.
        assert_eq!(pi.sample(8.0, 0.0), 10.0);
        assert!((pi.integral - 1.5e-3).abs() < 1e-18);
        // An error that pulls back integrates even while clamped.
        assert_eq!(pi.sample(-1.0, 20.0), 10.0);
        assert!((pi.integral - 0.5e-3).abs() < 1e-18);
    }

    /// The speed the cascade estimates from an angle sequence, at each
    /// speed sample, with an encoder of `counts` per revolution.
    fn speed_estimates(loops: ServoLoops, counts: f64, angles: &[f64]) -> Vec<f64> {
        let loops = ServoLoops {
            encoder_counts_per_rev: counts,
            ..loops
        };
        let (ns, _) = loops.ratios().unwrap();
        let mut d = Digital::new(
            loops,
            None,
            Plant {
                speed: Pi::new(0.0, 0.0),
                current: Pi::new(0.0, 0.0),
                rad_per_m: 1.0,
                accel_current_a_s2: 0.0,
            },
        )
        .unwrap();
        let zero = Dq { d: 0.0, q: 0.0 };
        let mut out = Vec::new();
        for (k, &angle) in angles.iter().enumerate() {
            for j in 0..ns {
                let c = Command {
                    speed_rad_s: 0.0,
                    angle_rad: 0.0,
                    accel_rad_s2: 0.0,
                };
                let m = Measured {
                    motor_angle_rad: angle,
                    carriage_m: 0.0,
                    current: zero,
                };
                d.sample(k * ns + j, &m, &c);
            }
            out.push(d.speed_estimate_rad_s());
        }
        out
    }

    /// Quantisation error e_k of a 2^20-count encoder, independent and
    /// uniform on one count q (the angle jitters by tens of counts between
    /// samples): the differenced speed carries (e_k - e_(k-1)) / T_s, of
    /// variance 2 (q^2 / 12) / T_s^2, and after the low-pass
    /// y_k = a y_(k-1) + (1 - a) x_k, whose response to the differenced
    /// error has the squared sum (1 - a)^2 2 / (1 + a) / T_s^2,
    /// (q^2 / 12) (1 - a)^2 2 / (1 + a) / T_s^2.
    #[test]
    fn encoder_noise_on_the_differenced_speed_has_its_analytic_variance() {
        let mut jitter = Noise::new(3);
        let t_s = 1.0 / 8_000.0;
        let counts = (1u64 << 20) as f64;
        let q = std::f64::consts::TAU / counts;
        // 78.5 rad/s (750 r/min) with 50 counts of white jitter.
        let angles: Vec<f64> = (0..200_000)
            .map(|k| 78.5 * k as f64 * t_s + 50.0 * q * jitter.normal())
            .collect();
        for filter_hz in [0.0, 1_000.0] {
            let loops = ServoLoops {
                speed_filter_hz: filter_hz,
                ..ServoLoops::default()
            };
            let a = loops.speed_filter_pole();
            // An encoder of 2^50 counts: the same estimate without quantisation.
            let exact = speed_estimates(loops, 2f64.powi(50), &angles);
            let measured = speed_estimates(loops, counts, &angles);
            let noise: Vec<f64> = measured[100..]
                .iter()
                .zip(&exact[100..])
                .map(|(m, e)| m - e)
                .collect();
            let n = noise.len() as f64;
            let mean = noise.iter().sum::<f64>() / n;
            let var = noise.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
            let want = q * q / 12.0 * (1.0 - a).powi(2) * 2.0 / (1.0 + a) / (t_s * t_s);
            // 2e5 samples of a correlated (MA) sequence: a few per cent.
            assert!(
                (var / want - 1.0).abs() < 0.03,
                "filter {filter_hz} Hz: variance {var:.4e} against {want:.4e}"
            );
        }
    }

    #[test]
    fn the_noise_is_standard_normal_and_repeatable() {
        let draw = |seed| {
            let mut n = Noise::new(seed);
            (0..20_000).map(|_| n.normal()).collect::<Vec<f64>>()
        };
        let a = draw(7);
        assert_eq!(a, draw(7));
        assert_ne!(a, draw(8));
        let mean = a.iter().sum::<f64>() / a.len() as f64;
        let var = a.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / a.len() as f64;
        // 20 000 draws: the mean within 4 standard errors (0.028), the
        // variance within 4 of its standard errors (sqrt(2/n) = 0.01).
        assert!(mean.abs() < 0.03, "{mean}");
        assert!((var - 1.0).abs() < 0.04, "{var}");
    }
}
