#!/usr/bin/env python3
"""A compiled (numba) reference of feedopt's coupled feed-drive model.

Reads the numbers `feedopt simulate --scenario paper-coupled --model-json
FILE` writes, integrates the same right-hand side with the classical RK4 at
a fixed step (5 us by default; the 64 kHz mode makes RK4 unstable above
about 6.9 us), records the transmission error as feedopt's recorder does,
and scores it over the analysis window feedopt's --json output names.

    numba_drive.py MODEL_JSON FEEDOPT_JSON [--runs N] [--step-us H]
                   [--feedopt-ms MS,MS,...] [--tolerance-pct P]

It prints the comparison block (feedopt's process times come from
--feedopt-ms, measured by benches/numba.sh) and exits 1 if the TE RMS
differs from feedopt's by more than --tolerance-pct (0.1 %).

Every numba function below names the Rust function it mirrors. The model's
scalars travel as one float64 array indexed by the P_* constants (numba
freezes module-level integers into the compiled code); the state layout is
`drive::model::ix`.
"""

import argparse
import json
import math
import statistics
import sys
import time

import numpy as np
from numba import njit

# --- state layout: drive::model::ix --------------------------------------
OMEGA_M = 0  # motor speed, rad/s
LAG = 1  # theta_ref - theta_m, rad
SPEED_INT = 2  # integral of the speed error, rad
TWIST = 3  # theta_m - i theta_g, rad
TWIST_RATE = 4
MESH = 5  # r theta_g - x_g, m
MESH_RATE = 6
SUPPORT = 7  # x_g - x_l, m
SUPPORT_RATE = 8
I_D = 9
I_Q = 10
INT_D = 11  # current PI integrals, A s
INT_Q = 12
STATES = 13
MECHANICAL = (OMEGA_M, LAG, TWIST, TWIST_RATE, MESH, MESH_RATE, SUPPORT, SUPPORT_RATE)
STATE_NAMES = (
    "omega_m", "lag", "speed_int", "twist", "twist_rate", "mesh", "mesh_rate",
    "support", "support_rate", "i_d", "i_q", "int_d", "int_q",
)

# --- parameter layout (DriveModel, its Constants, the scenario's Inputs) ---
P_RATIO = 0
P_R = 1  # pitch radius, m
P_CA = 2  # cos(normal pressure angle)
P_C_N = 3  # mesh damping, N s/m
P_K_R = 4  # reducer stiffness, N m/rad
P_C_R = 5  # reducer damping, N m s/rad
P_K_S = 6  # support stiffness, N/m
P_C_S = 7  # support damping, N s/m
P_INV_RATIO = 8  # Constants (drive::params::FeedDrive::model)
P_INV_JM = 9
P_INV_JG = 10
P_INV_MG = 11
P_INV_ML = 12
P_INV_VS = 13
P_INV_LD = 14
P_INV_LQ = 15
P_PHASE_PER_RAD = 16  # z / 2 pi
P_LD = 17  # PmsmParams
P_LQ = 18
P_RS = 19
P_POLE_PAIRS = 20
P_PSI = 21
P_SPEED_KP = 22  # VectorControl: three Pi's
P_SPEED_KI = 23
P_SPEED_LIMIT = 24  # inf when the JSON says null (no limit)
P_CUR_D_KP = 25
P_CUR_D_KI = 26
P_CUR_D_LIMIT = 27
P_CUR_Q_KP = 28
P_CUR_Q_KI = 29
P_CUR_Q_LIMIT = 30
P_DEAD_TIME_ON = 31  # Inputs::dead_time is Some
P_DT_VOLTAGE = 32
P_DT_SMOOTHING = 33
P_MESH_ERROR_ON = 34  # Inputs::mesh_error
P_FP = 35  # MeshingError
P_FI = 36
P_TEETH = 37
P_PHASE_SHAFT = 38
P_PHASE_MESH = 39
P_FRICTION = 40  # Inputs::friction_n, N
P_OMEGA_REF = 41  # SpeedProfile::constant, rad/s
N_PARAMS = 42


def pack(model):
    """The model JSON as the float64 parameter array and the stiffness samples.

    The reciprocals are formed as drive::params::FeedDrive::model forms
    them (1.0 / x), so the products round as feedopt's do.
    """
    mech, motor, ctl = model["mechanics"], model["motor"], model["control"]
    me = model["meshing_error"]
    dt = model["dead_time"]
    p = np.zeros(N_PARAMS)
    p[P_RATIO] = mech["ratio"]
    p[P_R] = model["pitch_radius_m"]
    p[P_CA] = model["cos_alpha_n"]
    p[P_C_N] = model["mesh_damping_n_s_per_m"]
    p[P_K_R] = mech["reducer_stiffness_n_m_per_rad"]
    p[P_C_R] = mech["reducer_damping_n_m_s_per_rad"]
    p[P_K_S] = mech["support_stiffness_n_per_m"]
    p[P_C_S] = mech["support_damping_n_s_per_m"]
    p[P_INV_RATIO] = 1.0 / mech["ratio"]
    # J_m is the mechanics' motor inertia (drive::params), not motor.inertia_kg_m2.
    p[P_INV_JM] = 1.0 / mech["motor_inertia_kg_m2"]
    p[P_INV_JG] = 1.0 / mech["pinion_inertia_kg_m2"]
    p[P_INV_MG] = 1.0 / mech["pinion_mass_kg"]
    p[P_INV_ML] = 1.0 / mech["load_mass_kg"]
    p[P_INV_VS] = 1.0 / mech["friction_velocity_scale_m_s"]
    p[P_INV_LD] = 1.0 / motor["ld_h"]
    p[P_INV_LQ] = 1.0 / motor["lq_h"]
    # gear.teeth() and MeshingError::teeth are the same design field.
    p[P_PHASE_PER_RAD] = me["teeth"] / (2.0 * math.pi)
    p[P_LD] = motor["ld_h"]
    p[P_LQ] = motor["lq_h"]
    p[P_RS] = motor["resistance_ohm"]
    p[P_POLE_PAIRS] = motor["pole_pairs"]
    p[P_PSI] = motor["flux_linkage_wb"]

    def limit(pi):
        return math.inf if pi["limit"] is None else pi["limit"]

    p[P_SPEED_KP], p[P_SPEED_KI] = ctl["speed"]["kp"], ctl["speed"]["ki"]
    p[P_SPEED_LIMIT] = limit(ctl["speed"])
    p[P_CUR_D_KP], p[P_CUR_D_KI] = ctl["current_d"]["kp"], ctl["current_d"]["ki"]
    p[P_CUR_D_LIMIT] = limit(ctl["current_d"])
    p[P_CUR_Q_KP], p[P_CUR_Q_KI] = ctl["current_q"]["kp"], ctl["current_q"]["ki"]
    p[P_CUR_Q_LIMIT] = limit(ctl["current_q"])
    if dt is not None:
        p[P_DEAD_TIME_ON] = 1.0
        p[P_DT_VOLTAGE] = dt["voltage_v"]
        p[P_DT_SMOOTHING] = dt["smoothing_current_a"]
    p[P_MESH_ERROR_ON] = 1.0 if model["mesh_error"] else 0.0
    p[P_FP] = me["fp_m"]
    p[P_FI] = me["fi_prime_m"]
    p[P_TEETH] = me["teeth"]
    p[P_PHASE_SHAFT] = me["phase_shaft_rad"]
    p[P_PHASE_MESH] = me["phase_mesh_rad"]
    p[P_FRICTION] = model["friction_n"]
    p[P_OMEGA_REF] = model["motor_speed_rad_s"]
    samples = np.asarray(model["stiffness_samples_n_per_m"], dtype=np.float64)
    return p, samples


# --- the model's pieces ---------------------------------------------------


@njit(cache=False)
def stiffness_at(samples, mesh_phase):
    """gear::stiffness::StiffnessCurve::stiffness_at: linear interpolation
    between sample centres, wrapped to one mesh period."""
    n = samples.shape[0]
    x = (mesh_phase - math.floor(mesh_phase)) * n - 0.5
    xf = math.floor(x)
    t = x - xf
    i = int(xf) % n  # Python's % on ints is rem_euclid for n > 0
    j = 0 if i + 1 == n else i + 1
    return samples[i] * (1.0 - t) + samples[j] * t


@njit(cache=False)
def meshing_error_and_slope(p, pinion_angle_rad):
    """gear::excitation::MeshingError::error_and_slope: e(theta) and de/dtheta,
    e = 0.5 F_p sin(theta + phi_a) + 0.5 f' sin(z theta + phi_n)."""
    z = p[P_TEETH]
    a = pinion_angle_rad + p[P_PHASE_SHAFT]
    b = z * pinion_angle_rad + p[P_PHASE_MESH]
    e = 0.5 * (p[P_FP] * math.sin(a) + p[P_FI] * math.sin(b))
    slope = 0.5 * (p[P_FP] * math.cos(a) + p[P_FI] * z * math.cos(b))
    return e, slope


@njit(cache=False)
def smooth_sign(x, half_width):
    """motor::pmsm::smooth_sign: the C2 quintic (15 u - 10 u^3 + 3 u^5) / 8
    inside |u| < 1, exact sign outside."""
    u = x / half_width
    if u >= 1.0:
        return 1.0
    elif u <= -1.0:
        return -1.0
    u2 = u * u
    return u * (15.0 - u2 * (10.0 - 3.0 * u2)) * 0.125


@njit(cache=False)
def dead_time_voltage_error_dq(p, i_d, i_q, theta_e):
    """motor::pmsm::DeadTime::voltage_error_dq: each of the three phases loses
    U_dt smooth_sign(i_phase); Clarke (2/3) and Park back to d-q."""
    c120 = -0.5
    s120 = 0.8660254037844386
    s = math.sin(theta_e)
    c = math.cos(theta_e)
    inv_width = 1.0 / p[P_DT_SMOOTHING]
    u = p[P_DT_VOLTAGE]
    out_d = 0.0
    out_q = 0.0
    # Unit vectors of the phase axes a, b, c in the rotor frame.
    for k in range(3):
        if k == 0:
            ad, aq = c, -s
        elif k == 1:
            ad, aq = c * c120 + s * s120, -(s * c120 - c * s120)
        else:
            ad, aq = c * c120 - s * s120, -(s * c120 + c * s120)
        phase = ad * i_d + aq * i_q
        drop = -u * smooth_sign(phase * inv_width, 1.0)
        out_d += 2.0 / 3.0 * drop * ad
        out_q += 2.0 / 3.0 * drop * aq
    return out_d, out_q


@njit(cache=False)
def pi_evaluate(kp, ki, limit, error, integral):
    """motor::control::Pi::evaluate: output clamped to |limit| (inf: none);
    conditional-integration anti-windup. Returns (output, integral rate)."""
    raw = kp * error + ki * integral
    if abs(raw) > limit:
        output = math.copysign(limit, raw)
        winding_up = error * raw > 0.0
        return output, (0.0 if winding_up else error)
    return raw, error


@njit(cache=False)
def vector_control(p, speed_ref, speed, i_d, i_q, int_speed, int_d, int_q):
    """motor::control::VectorControl::evaluate: speed PI -> i_q*, i_d* = 0,
    d and q current PIs -> u_d, u_q. Returns (u_d, u_q, rates of the three
    integrals)."""
    iq_ref, r_speed = pi_evaluate(
        p[P_SPEED_KP], p[P_SPEED_KI], p[P_SPEED_LIMIT], speed_ref - speed, int_speed
    )
    u_d, r_d = pi_evaluate(p[P_CUR_D_KP], p[P_CUR_D_KI], p[P_CUR_D_LIMIT], 0.0 - i_d, int_d)
    u_q, r_q = pi_evaluate(p[P_CUR_Q_KP], p[P_CUR_Q_KI], p[P_CUR_Q_LIMIT], iq_ref - i_q, int_q)
    return u_d, u_q, r_speed, r_d, r_q


@njit(cache=False)
def torque_n_m(p, i_d, i_q):
    """motor::pmsm::PmsmParams::torque_n_m: 3/2 p_n i_q (i_d (L_d - L_q) + psi_f)."""
    return 1.5 * p[P_POLE_PAIRS] * i_q * (i_d * (p[P_LD] - p[P_LQ]) + p[P_PSI])


@njit(cache=False)
def evaluate(x, t, p, samples, dx):
    """drive::model::DriveModel::evaluate with Physics::Full (the derivative
    half): writes dx/dt at (x, t) into dx. Constant speed command, no load
    steps (the paper-coupled scenario)."""
    i_ratio = p[P_RATIO]
    r = p[P_R]
    ca = p[P_CA]
    # SpeedProfile::constant(w).at(t) = (w, w t).
    omega_ref = p[P_OMEGA_REF]
    theta_ref = omega_ref * t
    omega_m = x[OMEGA_M]
    theta_m = theta_ref - x[LAG]
    theta_g = (theta_m - x[TWIST]) * p[P_INV_RATIO]
    omega_g = (omega_m - x[TWIST_RATE]) * p[P_INV_RATIO]
    v_g = r * omega_g - x[MESH_RATE]
    v_l = v_g - x[SUPPORT_RATE]

    # Mesh: stiffness at the current phase, meshing error along the line of action.
    if p[P_MESH_ERROR_ON] != 0.0:
        e, slope = meshing_error_and_slope(p, theta_g)
    else:
        e, slope = 0.0, 0.0
    k_n = stiffness_at(samples, p[P_PHASE_PER_RAD] * theta_g)
    e_rate = slope * omega_g
    c_n = p[P_C_N]
    f_n = k_n * ca * (x[MESH] - e * ca) + c_n * ca * (x[MESH_RATE] - e_rate * ca)
    t_r = p[P_K_R] * x[TWIST] + p[P_C_R] * x[TWIST_RATE]
    f_s = p[P_K_S] * x[SUPPORT] + p[P_C_S] * x[SUPPORT_RATE]
    f_l = p[P_FRICTION] * math.tanh(v_l * p[P_INV_VS])  # + load_force(t) = 0

    # Vector control and the motor.
    i_d = x[I_D]
    i_q = x[I_Q]
    u_d, u_q, r_speed, r_d, r_q = vector_control(
        p, omega_ref, omega_m, i_d, i_q, x[SPEED_INT], x[INT_D], x[INT_Q]
    )
    theta_e = p[P_POLE_PAIRS] * theta_m
    if p[P_DEAD_TIME_ON] != 0.0:
        err_d, err_q = dead_time_voltage_error_dq(p, i_d, i_q, theta_e)
        u_d = u_d + err_d
        u_q = u_q + err_q
    omega_e = p[P_POLE_PAIRS] * omega_m
    # PmsmParams::current_derivatives with the reciprocal inductances.
    r_s = p[P_RS]
    di_d = (u_d - r_s * i_d + omega_e * p[P_LQ] * i_q) * p[P_INV_LD]
    di_q = (u_q - r_s * i_q - omega_e * (p[P_LD] * i_d + p[P_PSI])) * p[P_INV_LQ]
    torque = torque_n_m(p, i_d, i_q)

    omega_m_dot = (torque - t_r) * p[P_INV_JM]
    omega_g_dot = (i_ratio * t_r - f_n * r) * p[P_INV_JG]
    a_g = (f_n - f_s) * p[P_INV_MG]
    a_l = (f_s - f_l) * p[P_INV_ML]

    dx[OMEGA_M] = omega_m_dot
    dx[LAG] = omega_ref - omega_m
    dx[SPEED_INT] = r_speed
    dx[TWIST] = x[TWIST_RATE]
    dx[TWIST_RATE] = omega_m_dot - i_ratio * omega_g_dot
    dx[MESH] = x[MESH_RATE]
    dx[MESH_RATE] = r * omega_g_dot - a_g
    dx[SUPPORT] = x[SUPPORT_RATE]
    dx[SUPPORT_RATE] = a_g - a_l
    dx[I_D] = di_d
    dx[I_Q] = di_q
    dx[INT_D] = r_d
    dx[INT_Q] = r_q


@njit(cache=False)
def transmission_error_m(x, p):
    """drive::model::DriveModel::observe_load, its first output:
    TE = x_ref - x_l = (r/i)(p + q_r) + q_n + q_s, m."""
    return p[P_R] / p[P_RATIO] * (x[LAG] + x[TWIST]) + x[MESH] + x[SUPPORT]


@njit(cache=False)
def rk4(x, t, h, p, samples, k1, k2, k3, k4, tmp):
    """drive::integrate::rk4: one classical RK4 step, x updated in place
    (k1..k4 and tmp are scratch)."""
    n = x.shape[0]
    evaluate(x, t, p, samples, k1)
    for j in range(n):
        tmp[j] = x[j] + k1[j] * (0.5 * h)
    evaluate(tmp, t + 0.5 * h, p, samples, k2)
    for j in range(n):
        tmp[j] = x[j] + k2[j] * (0.5 * h)
    evaluate(tmp, t + 0.5 * h, p, samples, k3)
    for j in range(n):
        tmp[j] = x[j] + k3[j] * h
    evaluate(tmp, t + h, p, samples, k4)
    for j in range(n):
        x[j] = x[j] + (k1[j] + k2[j] * 2.0 + k3[j] * 2.0 + k4[j]) * (h / 6.0)


@njit(cache=False)
def simulate(p, samples, h, steps, every, time_s, te_um):
    """drive::simulate::simulate_coupled_within with Method::Rk4: the state
    from zeros, t = n h from the step count, a record at t = 0 and after
    every `every`-th step and the last; fills time_s and te_um (TE in um,
    as Record::transmission_error_um) and returns the final state."""
    x = np.zeros(STATES)
    k1 = np.empty(STATES)
    k2 = np.empty(STATES)
    k3 = np.empty(STATES)
    k4 = np.empty(STATES)
    tmp = np.empty(STATES)
    time_s[0] = 0.0
    te_um[0] = transmission_error_m(x, p) * 1e6
    m = 1
    for n in range(steps):
        t = n * h
        rk4(x, t, h, p, samples, k1, k2, k3, k4, tmp)
        if (n + 1) % every == 0 or n + 1 == steps:
            time_s[m] = (n + 1) * h
            te_um[m] = transmission_error_m(x, p) * 1e6
            m += 1
    return x


def record_length(steps, every):
    """Samples simulate() records: t = 0, each `every`-th step, and the last."""
    return 1 + steps // every + (0 if steps % every == 0 else 1)


def run(p, samples, h, steps, every):
    n = record_length(steps, every)
    time_s = np.empty(n)
    te_um = np.empty(n)
    x = simulate(p, samples, h, steps, every, time_s, te_um)
    return time_s, te_um, x


# --- scoring --------------------------------------------------------------


def rate_hz(time_s):
    """drive::simulate::Record::rate_hz."""
    return (len(time_s) - 1) / (time_s[-1] - time_s[0])


def analysis_window(time_s, rate, start_s, f_base_hz):
    """drive::score::analysis_window: (first index, samples) of the largest
    whole number of f_base periods from the first sample at or after start_s."""
    first = int(np.searchsorted(time_s, start_s - 0.5 / rate, side="left"))
    available = max(len(time_s) - first, 0)
    per_period = rate / f_base_hz
    periods = math.floor((available + 0.5) / per_period) if per_period > 0 else 0.0
    if periods >= 1.0:
        return first, min(int(round(periods * per_period)), available)
    return first, available


def error_stats(values):
    """analysis::metrics::error_stats over a cut window: (mean, rms of the
    fluctuation, peak to peak)."""
    v = np.asarray(values)
    mean = float(np.sum(v) / len(v))
    rms = math.sqrt(float(np.sum((v - mean) ** 2)) / len(v))
    return mean, rms, float(v.max() - v.min())


def feedopt_window(time_s, rate, feedopt):
    """The samples feedopt scored, from its --json window_start_s and window_s."""
    first = int(np.searchsorted(time_s, feedopt["window_start_s"] - 0.5 / rate, side="left"))
    return first, int(round(feedopt["window_s"] * rate))


# --- main -----------------------------------------------------------------


def fmt_ms(values):
    return "median %.1f ms, fastest %.1f ms" % (statistics.median(values), min(values))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("model_json")
    ap.add_argument("feedopt_json")
    ap.add_argument("--runs", type=int, default=5, help="timed runs after the warm-up")
    ap.add_argument("--step-us", type=float, default=5.0)
    ap.add_argument("--feedopt-ms", default="", help="feedopt process wall times, ms, comma-separated")
    ap.add_argument("--tolerance-pct", type=float, default=0.1)
    args = ap.parse_args()

    with open(args.model_json) as f:
        model = json.load(f)
    with open(args.feedopt_json) as f:
        feedopt = json.load(f)
    p, samples = pack(model)

    # Cross-check the exported mesh damping against its derivation
    # (drive::params::FeedDrive::model: c_n = 2 zeta sqrt(k_mean m_g)).
    mech = model["mechanics"]
    c_n = 2.0 * mech["mesh_damping_ratio"] * math.sqrt(
        model["stiffness_mean_n_per_m"] * mech["pinion_mass_kg"]
    )
    if abs(c_n - model["mesh_damping_n_s_per_m"]) > 1e-9 * c_n:
        print("numba_drive: mesh damping %r differs from 2 zeta sqrt(k m) = %r"
              % (model["mesh_damping_n_s_per_m"], c_n), file=sys.stderr)
    mean_k = float(np.sum(samples) / len(samples))
    if abs(mean_k - model["stiffness_mean_n_per_m"]) > 1e-12 * mean_k:
        print("numba_drive: the stiffness samples' mean differs from stiffness_mean_n_per_m",
              file=sys.stderr)

    # The time grid as simulate_coupled_within builds it.
    h = args.step_us * 1e-6
    steps = int(round(model["duration_s"] / h))
    every = max(int(round((1.0 / model["record_hz"]) / h)), 1)

    # Warm-up: a few steps compile every function (timed, not counted).
    t0 = time.perf_counter()
    run(p, samples, h, 2 * every, every)
    jit_s = time.perf_counter() - t0

    times = []
    for _ in range(max(args.runs, 1)):
        t0 = time.perf_counter()
        time_s, te_um, x = run(p, samples, h, steps, every)
        times.append((time.perf_counter() - t0) * 1e3)
    if not np.all(np.isfinite(x)):
        print("numba_drive: the RK4 run diverged (step %.3g s)" % h, file=sys.stderr)
        return 1

    # Cut feedopt's window, and check it is the one analysis_window gives.
    rate = rate_hz(time_s)
    first, n = feedopt_window(time_s, rate, feedopt)
    f_shaft = model["motor_speed_rad_s"] / mech["ratio"] / (2.0 * math.pi)
    own = analysis_window(time_s, rate, model["window_start_s"], f_shaft)
    if own != (first, n):
        print("numba_drive: feedopt's window (first %d, %d samples) is not analysis_window's %r"
              % (first, n, own), file=sys.stderr)
    mean, rms, pp = error_stats(te_um[first:first + n])
    ref_rms = feedopt["te_rms_um"]
    diff_pct = (rms - ref_rms) / ref_rms * 100.0

    # Final state against feedopt's (ETD2 at its own step).
    ref_x = np.asarray(model["final_state"])
    rel = np.abs(x - ref_x) / np.maximum(np.abs(ref_x), 1e-300)
    worst = max(MECHANICAL, key=lambda k: rel[k])

    lines = []
    if args.feedopt_ms:
        fo = [float(v) for v in args.feedopt_ms.split(",") if v]
        step_us = feedopt.get("step_us", float("nan"))
        lines.append("feedopt simulate, whole process (ETD2 %g us, incl. scoring): %s"
                     % (step_us, fmt_ms(fo)))
    lines.append("numba RK4 at %g us, same model, after JIT: %s (JIT compile %.1f s, not counted)"
                 % (args.step_us, fmt_ms(times), jit_s))
    if args.feedopt_ms:
        lines.append("ratio: numba / feedopt = %.1f (fastest against fastest)" % (min(times) / min(fo)))
    lines.append("TE RMS over feedopt's window: numba %.6f um, feedopt %.6f um (difference %+.5f %%)"
                 % (rms, ref_rms, diff_pct))
    lines.append("TE mean over it: numba %.4f um, feedopt %.4f um; window %d samples from t = %g s"
                 % (mean, feedopt["te_mean_um"], n, time_s[first]))
    lines.append("final state against feedopt's (ETD2 %g us), mechanical: largest relative "
                 "difference %.2e (%s: numba %.6e, feedopt %.6e)"
                 % (feedopt.get("step_us", float("nan")), rel[worst], STATE_NAMES[worst],
                    x[worst], ref_x[worst]))
    lines.append("final state, all 13: " + ", ".join(
        "%s %.1e" % (STATE_NAMES[k], rel[k]) for k in range(STATES)))
    print("\n".join(lines))
    if not abs(diff_pct) <= args.tolerance_pct:
        print("numba_drive: TE RMS differs by %.2g %%, more than %g %%"
              % (diff_pct, args.tolerance_pct), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
