//! The coupled drive and the motor-alone test against the paper (MODEL.md
//! section 7) and against physics that does not come from our own output:
//! hand-computed steady states, the excitation a line comes from, energy
//! conservation, step-size convergence and a 1 us RK4 reference.

use feedopt::analysis::{PeakLabel, Spectrum};
use feedopt::drive::integrate::Etd2;
use feedopt::drive::model::{ix, Inputs, Physics, SpeedProfile, State};
use feedopt::drive::{
    score_coupled, simulate_coupled, simulate_motor_step, CoupledScenario, FeedDrive, Method,
    MotorStepScenario,
};
use feedopt::motor::{DeadTime, MotorAlone, RPM_PER_RAD_S};
use std::f64::consts::{PI, TAU};

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// The amplitude of the line within 0.2 Hz of `hz`.
fn line_at(peaks: &[feedopt::analysis::Peak], hz: f64) -> f64 {
    peaks
        .iter()
        .find(|p| (p.hz - hz).abs() < 0.2)
        .map(|p| p.amplitude)
        .unwrap_or_else(|| panic!("no line at {hz}"))
}

/// Least-squares amplitude of a sine of known frequency (with a mean) over
/// samples at uniform times: the shaft line sits 2.25 bins from DC in a 9 s
/// window, where a windowed FFT reading is least trustworthy.
fn sine_amplitude(t: &[f64], x: &[f64], hz: f64) -> f64 {
    // Normal equations for [1, sin, cos].
    let mut m = [[0.0; 3]; 3];
    let mut v = [0.0; 3];
    for (&t, &y) in t.iter().zip(x) {
        let b = [1.0, (TAU * hz * t).sin(), (TAU * hz * t).cos()];
        for i in 0..3 {
            v[i] += b[i] * y;
            for j in 0..3 {
                m[i][j] += b[i] * b[j];
            }
        }
    }
    let m = nalgebra::Matrix3::from_fn(|i, j| m[i][j]);
    let c = m
        .lu()
        .solve(&nalgebra::Vector3::new(v[0], v[1], v[2]))
        .unwrap();
    c[1].hypot(c[2])
}

fn window(t: &[f64], x: &[f64], from: f64) -> (Vec<f64>, Vec<f64>) {
    t.iter()
        .zip(x)
        .filter(|(t, _)| **t >= from)
        .map(|(t, x)| (*t, *x))
        .unzip()
}

#[test]
fn paper_coupled_run_reproduces_the_papers_motion() {
    let drive = FeedDrive::paper();
    let model = drive.model().unwrap();
    let sc = CoupledScenario::paper();
    let run = simulate_coupled(&model, &sc).unwrap();
    let s = score_coupled(&model, &sc, &run);
    // 750.73 r/min at r = 31.831 mm, i = 50 is 50.05 mm/s: 500.5 mm of
    // command less the lag; MODEL.md: ends near 500.3 mm.
    let commanded_mm = drive.feed_m_s(750.73 / RPM_PER_RAD_S) * 10.0 * 1e3;
    assert!(
        (s.final_displacement_mm - (commanded_mm - s.te_mean_um * 1e-3)).abs() < 0.05,
        "{}",
        s.final_displacement_mm
    );
    assert!(
        (s.final_displacement_mm - 500.3).abs() < 0.1,
        "{}",
        s.final_displacement_mm
    );
    // The lines the paper names: shaft 0.25 Hz and mesh 7.5 Hz dominate the
    // displacement spectrum.
    assert_eq!(s.te_peaks[0].label, PeakLabel::Shaft);
    assert_eq!(s.te_peaks[1].label, PeakLabel::Mesh);
    assert!((s.te_peaks[0].hz - 0.2502).abs() < 0.01 && (s.te_peaks[1].hz - 7.507).abs() < 0.02);
    assert!((s.characteristic.f_motor_hz - 150.15).abs() < 0.01);
    // Fluctuation of order 1e-5 m, as the paper's displacement error.
    assert!(s.te_rms_um > 3.0 && s.te_rms_um < 30.0, "{}", s.te_rms_um);
}

/// With the meshing error off the steady transmission error is the sum of
/// static deflections under the friction load F, all by hand:
/// speed-PI integral s = F r / (i K_t k_i) (i_q = k_i s carries the load),
/// reducer twist F r / (i k_r), mesh F / (k cos a_n), support F / k_s:
/// TE = (r/i)(s + twist) + mesh + support.
#[test]
fn steady_lag_equals_the_hand_calculation() {
    let drive = FeedDrive::paper();
    let model = drive.model().unwrap();
    let mut sc = CoupledScenario::paper();
    sc.mesh_error = false;
    sc.duration_s = 4.0;
    let run = simulate_coupled(&model, &sc).unwrap();
    let s = score_coupled(&model, &sc, &run);
    let (f, r, i) = (313.6, model.pitch_radius_m, drive.mechanics.ratio);
    let kt = drive.motor.torque_constant_n_m_per_a();
    let lag = f * r / (i * kt * drive.gains.speed_ki);
    let twist = f * r / (i * drive.mechanics.reducer_stiffness_n_m_per_rad);
    let mesh = f / (model.curve.mean_n_per_m * model.cos_alpha_n);
    let support = f / drive.mechanics.support_stiffness_n_per_m;
    let want_um = (r / i * (lag + twist) + mesh + support) * 1e6;
    // By hand from Tables 1, 3 and 4 alone: the speed integrator's lag,
    // (r/i) F r / (i K_t k_i) = 6.3662e-4 m * 0.298138 rad = 189.80 um, is
    // 99.6 % of the total; the mesh, support and reducer deflections make
    // the rest (0.84 um, the mesh's from feedopt's own PEM mean).
    assert!(
        (r / i * lag * 1e6 - 189.80).abs() < 0.01,
        "lag term {}",
        r / i * lag * 1e6
    );
    // 1/k averaged over the ripple differs from 1/mean(k) by < 2 % of the
    // 0.77 um mesh term: 0.02 um.
    assert!(
        (s.te_mean_um - want_um).abs() < 0.03,
        "{} vs {want_um}",
        s.te_mean_um
    );
    // The integrator state itself: s = F r / (i K_t k_i) = 0.2981 rad.
    assert!(
        rel(run.final_state[ix::SPEED_INT], lag) < 2e-3,
        "{} vs {lag}",
        run.final_state[ix::SPEED_INT]
    );
}

/// The 0.25 Hz line is the cumulative pitch error F_p: far below the speed
/// loop's crossover (about 48 rad/s) the servo holds the pinion and the
/// carriage takes the whole displacement, projected on the feed: 0.5 F_p cos(a_n).
#[test]
fn shaft_line_is_the_cumulative_pitch_error() {
    let model = FeedDrive::paper().model().unwrap();
    let sc = CoupledScenario::paper();
    let run = simulate_coupled(&model, &sc).unwrap();
    let (t, te) = window(&run.record.time_s, &run.record.transmission_error_um, 1.0);
    let f_shaft = sc.motor_speed_rad_s / 50.0 / TAU;
    let amp = sine_amplitude(&t, &te, f_shaft);
    let want = 0.5 * model.meshing_error.fp_m * 1e6 * model.cos_alpha_n;
    assert!((want - 12.216).abs() < 0.01);
    // The loop's sensitivity at 1.57 rad/s is within 0.5 % of 1.
    assert!(rel(amp, want) < 0.005, "{amp} vs {want}");
}

#[test]
fn transmission_error_is_over_20_times_smaller_without_meshing_error() {
    let model = FeedDrive::paper().model().unwrap();
    let mut sc = CoupledScenario::paper();
    sc.duration_s = 5.0;
    let with = score_coupled(&model, &sc, &simulate_coupled(&model, &sc).unwrap());
    sc.mesh_error = false;
    let without = score_coupled(&model, &sc, &simulate_coupled(&model, &sc).unwrap());
    assert!(
        with.te_rms_um > 20.0 * without.te_rms_um,
        "{} vs {}",
        with.te_rms_um,
        without.te_rms_um
    );
}

#[test]
fn six_fe_line_only_with_dead_time() {
    let sys = MotorAlone::paper();
    let mut sc = MotorStepScenario::paper();
    let amp_at = |r: &feedopt::drive::MotorStepResult, hz: f64| {
        let (t, w) = window(
            &r.record.time_s,
            &r.record.motor_speed_rpm,
            sc.spectrum_start_s,
        );
        let s = Spectrum::of(&w, 1.0 / (t[1] - t[0]));
        let k = (hz / s.resolution_hz).round() as usize;
        (k - 1..=k + 1).map(|j| s.amplitudes[j]).fold(0.0, f64::max)
    };
    let f6 = 6.0 * 2.0 * 750.73 / RPM_PER_RAD_S / TAU;
    let ideal = simulate_motor_step(&sys, &sc).unwrap();
    sc.dead_time_v = Some(6.2);
    let real = simulate_motor_step(&sys, &sc).unwrap();
    let (a0, a1) = (amp_at(&ideal, f6), amp_at(&real, f6));
    assert!(a1 > 0.1, "6 f_e line with dead time: {a1} r/min");
    assert!(a1 > 1000.0 * a0, "without dead time {a0}, with {a1}");
    let top = &real.speed_peaks[0];
    assert_eq!(top.label, PeakLabel::Motor6fe);
    assert!((top.hz - f6).abs() < 1.0, "{}", top.hz);
    // And the coupled drive shows it in the load acceleration.
    let model = FeedDrive::paper().model().unwrap();
    let mut c = CoupledScenario::paper();
    c.duration_s = 3.0;
    c.dead_time_v = Some(6.2);
    let s = score_coupled(&model, &c, &simulate_coupled(&model, &c).unwrap());
    assert!(s
        .accel_peaks
        .iter()
        .any(|p| p.label == PeakLabel::Motor6fe && (p.hz - f6).abs() < 0.5));
    c.dead_time_v = None;
    let s = score_coupled(&model, &c, &simulate_coupled(&model, &c).unwrap());
    assert!(!s.accel_peaks.iter().any(|p| p.label == PeakLabel::Motor6fe));
}

#[test]
fn motor_step_through_the_scenario_api() {
    let r = simulate_motor_step(&MotorAlone::paper(), &MotorStepScenario::paper()).unwrap();
    assert!((r.overshoot_pct - 3.2).abs() < 0.3, "{}", r.overshoot_pct);
    assert!((r.settling_ms - 23.0).abs() < 3.0, "{}", r.settling_ms);
}

/// ETD2 against the classical RK4 at 1 us (the reference) on the same
/// model, with dead time: MODEL.md's accuracy targets. At 100 mm/s a
/// revolution takes 2 s, so 3 s hold the start-up and one whole one.
#[test]
fn etd2_matches_a_1_us_rk4_reference() {
    let drive = FeedDrive::paper();
    let model = drive.model().unwrap();
    let mut sc = CoupledScenario::paper();
    sc.motor_speed_rad_s = drive.motor_rad_s(0.1);
    sc.duration_s = 3.0;
    sc.dead_time_v = Some(6.2);
    let fast = score_coupled(&model, &sc, &simulate_coupled(&model, &sc).unwrap());
    sc.method = Method::Rk4 { step_s: 1e-6 };
    let reference = score_coupled(&model, &sc, &simulate_coupled(&model, &sc).unwrap());
    assert!(
        rel(fast.te_rms_um, reference.te_rms_um) < 0.005,
        "{} vs {}",
        fast.te_rms_um,
        reference.te_rms_um
    );
    assert!((fast.te_mean_um - reference.te_mean_um).abs() < 1e-3);
    let find = line_at;
    assert_eq!(fast.window_revolutions, 1);
    let mesh = fast.characteristic.f_mesh_hz;
    assert!(rel(find(&fast.te_peaks, mesh), find(&reference.te_peaks, mesh)) < 0.01);
    for p in reference
        .accel_peaks
        .iter()
        .filter(|p| p.hz < 1000.0 && p.amplitude > 0.05 * reference.accel_peaks[0].amplitude)
    {
        let got = find(&fast.accel_peaks, p.hz);
        assert!(
            rel(got, p.amplitude) < 0.05,
            "accel line {} Hz: {got} vs {}",
            p.hz,
            p.amplitude
        );
    }
}

/// Second order: halving the step cuts the difference to the next finer
/// run by about four.
#[test]
fn etd2_converges_as_the_step_shrinks() {
    let model = FeedDrive::paper().model().unwrap();
    let mut sc = CoupledScenario::paper();
    sc.duration_s = 2.0;
    let te = |h: f64, sc: &mut CoupledScenario| {
        sc.method = Method::Etd2 { step_s: h };
        sc.record_hz = 2500.0;
        simulate_coupled(&model, sc)
            .unwrap()
            .record
            .transmission_error_um
    };
    let runs: Vec<Vec<f64>> = [400e-6, 200e-6, 100e-6, 50e-6]
        .iter()
        .map(|&h| te(h, &mut sc))
        .collect();
    let diff = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    };
    let d: Vec<f64> = runs.windows(2).map(|w| diff(&w[0], &w[1])).collect();
    assert!(d[2] < d[1] && d[1] < d[0], "{d:?}");
    assert!(d[1] / d[2] > 2.5, "order below 2: {d:?}");
    assert!(d[2] < 0.01, "{d:?} um");
}

/// Energy over a run, two balances:
/// motor: int P_electrical = int copper loss + int T_e omega_m + delta magnetic energy;
/// mechanics: int T_e omega_m = delta(kinetic + strain) + int damping + int friction v
///            - int 0.5 q_n^2 cos(a) dk_n (the work of the time-varying mesh stiffness).
#[test]
fn power_balance_over_a_run() {
    let drive = FeedDrive::paper();
    let model = drive.model().unwrap();
    let inputs = Inputs {
        speed: SpeedProfile::constant(750.73 / RPM_PER_RAD_S).into(),
        friction_n: 313.6,
        load_steps: vec![],
        mesh_error: true,
        dead_time: Some(DeadTime::new(6.2)),
        position: None,
    };
    let h = 10e-6;
    let etd = Etd2::new(&model, h);
    let m = &drive.mechanics;
    let ca = model.cos_alpha_n;
    let mut x = State::zeros();
    let power = |x: &State, t: f64| {
        let o = model.observe(x, t, &inputs);
        let i = feedopt::motor::Dq {
            d: x[ix::I_D],
            q: x[ix::I_Q],
        };
        let omega_g = (x[ix::OMEGA_M] - x[ix::TWIST_RATE]) / m.ratio;
        let (_, slope) = model.meshing_error.error_and_slope(o.pinion_angle_rad);
        let e_rate = slope * omega_g;
        let damping = m.reducer_damping_n_m_s_per_rad * x[ix::TWIST_RATE].powi(2)
            + model.mesh_damping_n_s_per_m
                * ca
                * x[ix::MESH_RATE]
                * (x[ix::MESH_RATE] - e_rate * ca)
            + m.support_damping_n_s_per_m * x[ix::SUPPORT_RATE].powi(2);
        let (e, _) = model.meshing_error.error_and_slope(o.pinion_angle_rad);
        // The mesh spring acts on (q_n - e cos a): its static-error part does work too.
        let error_work = -o.mesh_stiffness_n_per_m * ca * e * ca * x[ix::MESH_RATE];
        let friction = 313.6
            * (o.load_velocity_m_s / m.friction_velocity_scale_m_s).tanh()
            * o.load_velocity_m_s;
        (
            drive.motor.electrical_power_w(i, o.voltage),
            drive.motor.copper_loss_w(i),
            o.motor_torque_n_m * x[ix::OMEGA_M],
            damping + friction + error_work,
            o.mesh_stiffness_n_per_m,
        )
    };
    let (mut elec, mut cu, mut air, mut lost, mut param) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut p0 = power(&x, 0.0);
    let e_mag0 = drive
        .motor
        .magnetic_energy_j(feedopt::motor::Dq { d: 0.0, q: 0.0 });
    let n = 150_000; // 1.5 s: the start and the steady run
    let mut q_prev = x[ix::MESH];
    for k in 0..n {
        let t = k as f64 * h;
        x = etd.step(&model, &x, t, &inputs);
        let p1 = power(&x, t + h);
        elec += 0.5 * h * (p0.0 + p1.0);
        cu += 0.5 * h * (p0.1 + p1.1);
        air += 0.5 * h * (p0.2 + p1.2);
        lost += 0.5 * h * (p0.3 + p1.3);
        let q_mid = 0.5 * (q_prev + x[ix::MESH]);
        param += 0.5 * q_mid * q_mid * ca * (p1.4 - p0.4);
        q_prev = x[ix::MESH];
        p0 = p1;
    }
    let e_mag = drive.motor.magnetic_energy_j(feedopt::motor::Dq {
        d: x[ix::I_D],
        q: x[ix::I_Q],
    }) - e_mag0;
    let motor_gap = elec - cu - air - e_mag;
    assert!(elec > 10.0, "{elec} J");
    assert!(
        motor_gap.abs() < 1e-4 * elec,
        "motor: in {elec} loss {cu} gap {air} magnetic {e_mag}"
    );
    let stored = model.mechanical_energy_j(&x, p0.4);
    let mech_gap = air - stored - lost + param;
    assert!(
        mech_gap.abs() < 1e-3 * air,
        "mechanics: air gap {air} stored {stored} lost {lost} parametric {param}"
    );
    let _ = Physics::Full;
    let _ = PI;
}

#[test]
fn runs_are_bit_identical_and_thread_independent() {
    let model = FeedDrive::paper().model().unwrap();
    let mut sc = CoupledScenario::paper();
    sc.duration_s = 1.5;
    sc.dead_time_v = Some(6.2);
    let a = simulate_coupled(&model, &sc).unwrap();
    let b = std::thread::spawn({
        let (model, sc) = (model.clone(), sc.clone());
        move || simulate_coupled(&model, &sc).unwrap()
    })
    .join()
    .unwrap();
    assert_eq!(a.record, b.record);
    assert_eq!(a.final_state, b.final_state);
}

/// The time loop compiled for AVX2 (where the processor has it) gives the
/// baseline build's numbers to the bit (every recorded number and the
/// final state compared by their bits, -0 against +0 included): every
/// stepper, continuous and sampled, with dead time, and a reversal through
/// zero speed under the position loop.
#[test]
fn the_wide_loops_are_the_baseline_to_the_bit() {
    use feedopt::budget::Budget;
    use feedopt::drive::motion::{MotionKind, MotionSpec};
    use feedopt::drive::servo::Control;
    use feedopt::drive::{simulate_motion, without_wide_loops, CoupledRun, PlantStep};
    #[cfg(target_arch = "x86_64")]
    if !feedopt::numeric::has_avx2() {
        eprintln!("no AVX2 here: both runs take the baseline loop");
    }
    let bits = |r: &CoupledRun| {
        let c = &r.record;
        let columns = [
            &c.time_s,
            &c.motor_speed_rpm,
            &c.i_d_a,
            &c.i_q_a,
            &c.load_position_mm,
            &c.transmission_error_um,
            &c.load_accel_m_s2,
        ];
        let mut v: Vec<u64> = columns
            .iter()
            .flat_map(|col| col.iter().map(|x| x.to_bits()))
            .collect();
        v.extend(r.final_state.iter().map(|x| x.to_bits()));
        v
    };
    let model = FeedDrive::paper().model().unwrap();
    let cases = [
        (
            Control::Continuous,
            Method::Etd2 { step_s: 100e-6 },
            PlantStep::Forcing,
        ),
        (
            Control::Continuous,
            Method::EtdAb2 { step_s: 100e-6 },
            PlantStep::Forcing,
        ),
        (Control::Sampled, Method::default(), PlantStep::Forcing),
        (Control::Sampled, Method::default(), PlantStep::Dense),
        (
            Control::Sampled,
            Method::Rk4 { step_s: 5e-6 },
            PlantStep::Forcing,
        ),
    ];
    for (control, method, plant_step) in cases {
        let mut sc = CoupledScenario::paper();
        sc.duration_s = 1.5;
        sc.dead_time_v = Some(6.2);
        sc.control = control;
        sc.method = method;
        sc.plant_step = plant_step;
        let wide = simulate_coupled(&model, &sc).unwrap();
        let base = without_wide_loops(|| simulate_coupled(&model, &sc).unwrap());
        assert!(
            bits(&wide) == bits(&base),
            "{control:?} {method:?} {plant_step:?}"
        );
    }
    let spec = MotionSpec::of(MotionKind::Reversal);
    let base = CoupledScenario {
        control: Control::Sampled,
        ..CoupledScenario::paper()
    };
    let budget = Budget::unlimited();
    let wide = simulate_motion(&model, &spec, &base, &budget).unwrap();
    let narrow = without_wide_loops(|| simulate_motion(&model, &spec, &base, &budget).unwrap());
    assert!(bits(&wide.run) == bits(&narrow.run), "the reversal");
}

#[test]
fn a_diverging_drive_is_an_error_not_a_panic() {
    let mut drive = FeedDrive::paper();
    drive.gains.speed_kp = -0.05; // positive feedback
    let model = drive.model().unwrap();
    let mut sc = CoupledScenario::paper();
    sc.duration_s = 3.0;
    let err = simulate_coupled(&model, &sc).unwrap_err();
    assert!(err.to_string().contains("diverged"), "{err}");
    sc.duration_s = -1.0;
    assert!(simulate_coupled(&model, &sc).is_err());
}

#[test]
fn other_feeds_scale_the_lines() {
    let drive = FeedDrive::paper();
    let model = drive.model().unwrap();
    for feed in [30.0, 70.0] {
        let mut sc = CoupledScenario::paper();
        sc.motor_speed_rad_s = drive.motor_rad_s(feed * 1e-3);
        // The start-up and two whole revolutions of the 200 mm pinion.
        sc.duration_s = 1.0 + 2.0 * 0.2 / (feed * 1e-3) + 0.01;
        let s = score_coupled(&model, &sc, &simulate_coupled(&model, &sc).unwrap());
        let f_shaft = feed * 1e-3 / model.drive.gear.geometry().pitch_circumference_m;
        assert!(rel(s.characteristic.f_shaft_hz, f_shaft) < 1e-9);
        let mesh = s
            .te_peaks
            .iter()
            .find(|p| p.label == PeakLabel::Mesh)
            .expect("mesh line");
        assert!(
            (mesh.hz - 30.0 * f_shaft).abs() < 0.05,
            "{feed}: {}",
            mesh.hz
        );
    }
}

/// MODEL.md section 9: the linearised mechanics have modes near 543 Hz,
/// 13.9 kHz and 64 kHz at the paper's mean mesh stiffness 5.0925e8 N/m.
/// The mechanics alone: motor shaft free (no torque from the loops); the
/// closed loops move the 543 Hz mode to about 555 Hz.
#[test]
fn linearised_modes_are_those_of_model_md() {
    use feedopt::drive::model::ix::*;
    let mut model = FeedDrive::paper().model().unwrap();
    model.curve.mean_n_per_m = 5.0925e8;
    let a = model.linear_matrix();
    let mech = [
        OMEGA_M,
        TWIST,
        TWIST_RATE,
        MESH,
        MESH_RATE,
        SUPPORT,
        SUPPORT_RATE,
    ];
    let m = nalgebra::DMatrix::from_fn(mech.len(), mech.len(), |i, j| a[(mech[i], mech[j])]);
    let mut f: Vec<f64> = m
        .complex_eigenvalues()
        .iter()
        .filter(|l| l.im > 0.0)
        .map(|l| l.norm() / TAU)
        .collect();
    f.sort_by(|a, b| a.total_cmp(b));
    assert_eq!(f.len(), 3, "{f:?}");
    assert!((f[0] - 543.0).abs() < 0.005 * 543.0, "{f:?}");
    assert!((f[1] - 13_900.0).abs() < 0.005 * 13_900.0, "{f:?}");
    assert!((f[2] - 64_000.0).abs() < 0.005 * 64_000.0, "{f:?}");
    // RK4 is stable while |1 + z + z^2/2 + z^3/6 + z^4/24| <= 1 at z = h lambda
    // for every eigenvalue of the whole linear part: MODEL.md's 6.9 us.
    let eig = a.complex_eigenvalues();
    let stable = |h: f64| {
        eig.iter().all(|l| {
            let z = l * h;
            let r = nalgebra::Complex::new(1.0, 0.0)
                + z
                + z * z / 2.0
                + z * z * z / 6.0
                + z * z * z * z / 24.0;
            r.norm() <= 1.0 + 1e-12
        })
    };
    let (mut lo, mut hi) = (1e-7, 1e-4);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if stable(mid) {
            lo = mid
        } else {
            hi = mid
        }
    }
    assert!((lo * 1e6 - 6.9).abs() < 0.1, "RK4 limit {} us", lo * 1e6);
}

/// The case: at 30 mm/s the pinion turns at 0.150 Hz (6.67 s a
/// revolution). Over whole revolutions the shaft line is found at exactly
/// that frequency with the same amplitude in a run of one revolution as in
/// one of three (the start-up's 10.5 Hz mode, zeta 0.34, has decayed by
/// e^-22 after the 1 s start-up); in a window shorter than a revolution
/// the order is unresolved and no line is labelled shaft.
#[test]
fn the_shaft_line_at_30_mm_s_comes_from_whole_revolutions_or_not_at_all() {
    use feedopt::study::ScenarioSpec;
    let drive = FeedDrive::paper();
    let model = drive.model().unwrap();
    let c = drive.gear.geometry().pitch_circumference_m;
    let score = |spec: ScenarioSpec| {
        let sc = spec.to_coupled(&drive, 30.0).unwrap();
        score_coupled(&model, &sc, &simulate_coupled(&model, &sc).unwrap())
    };
    let revs = |n: u32| ScenarioSpec {
        revolutions: Some(n),
        ..ScenarioSpec::fixed(30.0, 0.0)
    };
    let shaft = |s: &feedopt::drive::CoupledScores| {
        s.te_orders
            .iter()
            .find(|o| o.label == feedopt::analysis::OrderLabel::Shaft && o.k == 1)
            .unwrap()
            .clone()
    };
    let (one, three) = (
        score(ScenarioSpec {
            duration_s: None,
            ..revs(1)
        }),
        score(ScenarioSpec {
            duration_s: None,
            ..revs(3)
        }),
    );
    assert_eq!((one.window_revolutions, three.window_revolutions), (1, 3));
    let (a1, a3) = (shaft(&one), shaft(&three));
    assert!(
        rel(a1.hz, 0.030 / c) < 1e-12 && (a1.hz - 0.150).abs() < 1e-4,
        "{}",
        a1.hz
    );
    assert!(
        rel(a1.amplitude.unwrap(), a3.amplitude.unwrap()) < 1e-5,
        "{a1:?} vs {a3:?}"
    );
    assert!(rel(a1.amplitude.unwrap(), 12.216) < 0.001);
    assert!(
        rel(one.te_rms_um, three.te_rms_um) < 1e-5,
        "{} vs {}",
        one.te_rms_um,
        three.te_rms_um
    );
    assert_eq!(one.te_peaks[0].label, PeakLabel::Shaft);
    assert_eq!(one.te_peaks[0].hz, a1.hz);
    // 5 s: 4 s after the start-up, 0.6 of a revolution.
    let short = score(ScenarioSpec::fixed(30.0, 5.0));
    assert_eq!(short.window_revolutions, 0);
    let s = shaft(&short);
    assert!(!s.resolved && s.amplitude.is_none(), "{s:?}");
    assert!(
        s.reason.as_deref().unwrap().contains("of its periods"),
        "{s:?}"
    );
    assert!(!short.te_peaks.iter().any(|p| p.label == PeakLabel::Shaft));
    // Every line that carries a label sits on its order's frequency.
    for p in short
        .te_peaks
        .iter()
        .chain(&one.te_peaks)
        .filter(|p| p.label != PeakLabel::Unlabelled)
    {
        let o = one
            .te_orders
            .iter()
            .chain(&short.te_orders)
            .find(|o| o.hz == p.hz)
            .unwrap_or_else(|| panic!("{p:?} is not on any order's frequency"));
        assert!(
            o.amplitude.is_some(),
            "{p:?} from an unresolved order {o:?}"
        );
    }
}

/// The sampled drive's plant steps against RK4 steps of about 1 us inside
/// each current-loop period (the same held voltages), with dead time, at
/// 100 mm/s for the start-up and one whole revolution: the forcing form
/// (the default) within issue 3's bounds of the reference (TE RMS 0.5 %,
/// the mesh line 1 %, every acceleration line below 1 kHz that carries 5 %
/// of the largest 2 %), and within 1e-4 of the dense ETD2RK step (one
/// evaluation a step against two: both second order; measured 5e-7 in TE
/// RMS and 2e-6 in the mesh line).
#[test]
fn the_sampled_plant_steps_match_a_fine_rk4_reference() {
    use feedopt::drive::servo::Control;
    use feedopt::drive::PlantStep;
    let drive = FeedDrive::paper();
    let model = drive.model().unwrap();
    let mut sc = CoupledScenario::paper();
    sc.control = Control::Sampled;
    sc.motor_speed_rad_s = drive.motor_rad_s(0.1);
    sc.duration_s = 3.0;
    sc.dead_time_v = Some(6.2);
    let score =
        |sc: &CoupledScenario| score_coupled(&model, sc, &simulate_coupled(&model, sc).unwrap());
    let forcing = score(&sc);
    sc.plant_step = PlantStep::Dense;
    let dense = score(&sc);
    sc.method = Method::Rk4 { step_s: 1e-6 };
    let reference = score(&sc);
    let find = line_at;
    let mesh = forcing.characteristic.f_mesh_hz;
    // Both steps within issue 3's bounds of the reference, and of each other.
    for step in [&forcing, &dense] {
        assert!(rel(step.te_rms_um, reference.te_rms_um) < 0.005);
        assert!(rel(find(&step.te_peaks, mesh), find(&reference.te_peaks, mesh)) < 0.01);
    }
    assert!(rel(forcing.te_rms_um, dense.te_rms_um) < 1e-4);
    assert!(rel(find(&forcing.te_peaks, mesh), find(&dense.te_peaks, mesh)) < 1e-4);
    let mut worst: f64 = 0.0;
    for p in reference
        .accel_peaks
        .iter()
        .filter(|p| p.hz < 1000.0 && p.amplitude > 0.05 * reference.accel_peaks[0].amplitude)
    {
        worst = worst.max(rel(find(&forcing.accel_peaks, p.hz), p.amplitude));
    }
    assert!(
        worst < 0.02,
        "worst acceleration line {:.2} %",
        worst * 100.0
    );
}

/// Across the design space's helix (12 deg has the deepest stiffness
/// ripple, the forcing the step treats explicitly) and grades, at a slow
/// and a fast feed: the forcing step within 0.5 % of the RK4 reference in
/// TE RMS and 1 % in the mesh line, as on the paper gear (measured: 1.6e-6
/// and 1e-4 at most).
#[test]
fn the_forcing_plant_step_holds_across_helix_grade_and_feed() {
    use feedopt::drive::servo::Control;
    use feedopt::gear::GearDesign;
    for (helix_deg, grade, feed_m_s) in [(12.0, 9, 0.1), (28.0, 4, 0.1), (12.0, 4, 0.3)] {
        let mut spec = GearDesign::paper().spec();
        spec.helix_deg = helix_deg;
        let mut drive = FeedDrive::with_gear(GearDesign::new(&spec).unwrap());
        drive.grade = grade;
        let model = drive.model().unwrap();
        let mut sc = CoupledScenario::paper();
        sc.control = Control::Sampled;
        sc.motor_speed_rad_s = drive.motor_rad_s(feed_m_s);
        sc.duration_s = 1.0 + 0.2 / feed_m_s;
        sc.dead_time_v = Some(6.2);
        let score = |sc: &CoupledScenario| {
            score_coupled(&model, sc, &simulate_coupled(&model, sc).unwrap())
        };
        let forcing = score(&sc);
        sc.method = Method::Rk4 { step_s: 1e-6 };
        let reference = score(&sc);
        let what = format!("helix {helix_deg}, grade {grade}, {feed_m_s} m/s");
        assert!(
            rel(forcing.te_rms_um, reference.te_rms_um) < 0.005,
            "{what}: {} vs {}",
            forcing.te_rms_um,
            reference.te_rms_um
        );
        let mesh =
            |s: &feedopt::drive::CoupledScores| line_at(&s.te_peaks, s.characteristic.f_mesh_hz);
        assert!(
            rel(mesh(&forcing), mesh(&reference)) < 0.01,
            "{what}: mesh line {} vs {}",
            mesh(&forcing),
            mesh(&reference)
        );
    }
}

/// The position-loop motions under the forcing plant step against RK4
/// inside each period, with dead time: a reversal passes through zero
/// speed, where friction (a tanh over 1 mm/s) and the dead time (its sign
/// smoothed over 0.04 A) are steepest, and the step treats both
/// explicitly. The following error's RMS, peak and value at rest within
/// 0.5 % of the reference, the reversal's spike within 1 % (measured: 3e-5,
/// 4e-5, 6e-4 and 1e-5 at most).
#[test]
fn the_forcing_plant_step_follows_the_motions_as_rk4_does() {
    use feedopt::budget::Budget;
    use feedopt::drive::motion::{MotionKind, MotionSpec};
    use feedopt::drive::servo::Control;
    use feedopt::drive::simulate_motion;
    let model = FeedDrive::paper().model().unwrap();
    for kind in [MotionKind::Reversal, MotionKind::Move] {
        let spec = MotionSpec::of(kind);
        let mut base = CoupledScenario {
            control: Control::Sampled,
            dead_time_v: Some(6.2),
            ..CoupledScenario::paper()
        };
        let run = |base: &CoupledScenario| {
            simulate_motion(&model, &spec, base, &Budget::unlimited())
                .unwrap()
                .scores
        };
        let forcing = run(&base);
        base.method = Method::Rk4 { step_s: 1e-6 };
        let reference = run(&base);
        let what = kind.as_str();
        assert!(
            rel(
                forcing.following_error_rms_um,
                reference.following_error_rms_um
            ) < 0.005,
            "{what}: RMS {} vs {}",
            forcing.following_error_rms_um,
            reference.following_error_rms_um
        );
        assert!(
            rel(
                forcing.following_error_max_um,
                reference.following_error_max_um
            ) < 0.005,
            "{what}: peak {} vs {}",
            forcing.following_error_max_um,
            reference.following_error_max_um
        );
        assert!(
            rel(forcing.final_error_um, reference.final_error_um) < 0.005,
            "{what}: at rest {} vs {}",
            forcing.final_error_um,
            reference.final_error_um
        );
        if let (Some(a), Some(b)) = (forcing.reversal_spike_um, reference.reversal_spike_um) {
            assert!(rel(a, b) < 0.01, "{what}: reversal spike {a} vs {b}");
        }
        assert_eq!(
            forcing.reversal_spike_um.is_some(),
            kind == MotionKind::Reversal
        );
    }
}
