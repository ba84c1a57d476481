//! Sines and cosines for the simulation's inner loop: [`sin_cos`] of any
//! angle, and [`Turning`] for an angle that moves a little between calls
//! (a shaft's angle, evaluated once an integration step).

/// sin and cos together, for the simulation's inner loop (three calls per
/// evaluation; libm's sincos was 28 % of a run in the profile).
///
/// Cody-Waite reduction by pi/2 with a three-part constant (33, 33 and 53
/// bits: k * part is exact for |k| < 2^20), then Taylor polynomials on
/// |r| <= pi/4 to r^17 and r^18, whose truncation error is below 1e-19.
/// Agrees with the standard library to 1e-15 for |x| < 1e5 rad (tested);
/// larger arguments fall back to it.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    // NaN falls through to the standard library too.
    if x.abs() >= 1e5 || x.is_nan() {
        return x.sin_cos();
    }
    const TWO_OVER_PI: f64 = std::f64::consts::FRAC_2_PI;
    const PIO2_1: f64 = 1.570_796_326_734_125_6; // first 33 bits of pi/2
    const PIO2_2: f64 = 6.077_100_506_303_966e-11; // next 33 bits
    const PIO2_3: f64 = 2.022_266_248_795_950_6e-21; // the rest
                                                     // Round to nearest by the 1.5 * 2^52 trick (|x| < 1e5 keeps it exact):
                                                     // f64::round was a libm call in the profile.
    const SHIFTER: f64 = 6_755_399_441_055_744.0;
    let k = (x * TWO_OVER_PI + SHIFTER) - SHIFTER;
    let r = ((x - k * PIO2_1) - k * PIO2_2) - k * PIO2_3;
    let r2 = r * r;
    // sin r = r (1 - r^2/3! + r^4/5! - ...), cos r = 1 - r^2/2! + r^4/4! - ...
    let s = r
        * (1.0
            + r2 * (-1.0 / 6.0
                + r2 * (1.0 / 120.0
                    + r2 * (-1.0 / 5040.0
                        + r2 * (1.0 / 362_880.0
                            + r2 * (-1.0 / 39_916_800.0
                                + r2 * (1.0 / 6_227_020_800.0
                                    + r2 * (-1.0 / 1_307_674_368_000.0
                                        + r2 * (1.0 / 355_687_428_096_000.0)))))))));
    let c = 1.0
        + r2 * (-0.5
            + r2 * (1.0 / 24.0
                + r2 * (-1.0 / 720.0
                    + r2 * (1.0 / 40_320.0
                        + r2 * (-1.0 / 3_628_800.0
                            + r2 * (1.0 / 479_001_600.0
                                + r2 * (-1.0 / 87_178_291_200.0
                                    + r2 * (1.0 / 20_922_789_888_000.0
                                        + r2 * (-1.0 / 6_402_373_705_728_000.0)))))))));
    match (k as i64).rem_euclid(4) {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// How far an angle may move from its [`Turning`] anchor before the anchor
/// is taken afresh, rad. The polynomials below are Taylor's to d^11 and
/// d^12, whose truncation error at this bound is below 3e-17
/// (0.25^13 / 13! and 0.25^14 / 14!).
pub const TURN_MAX_RAD: f64 = 0.25;

/// sin and cos of an angle that moves a little between calls, by angle
/// addition from an anchor: sin(a + d) = sin a cos d + cos a sin d, with
/// short polynomials in d for |d| <= [`TURN_MAX_RAD`] and a fresh
/// [`sin_cos`] as the new anchor past it.
///
/// The anchor stays fixed until it is renewed (no rotation compounds on
/// the last), so the error is that of one [`sin_cos`] and one rotation,
/// a few units in the last place, however many calls it serves (tested).
/// In the sampled paper run (one call a 62.5 us step) the mesh angle
/// moves about 2.9e-3 rad a call at 50 mm/s, so one fresh evaluation
/// serves about 85 calls, and the electrical angle about 25; at the
/// model's top motor speed, about 7 and 2. The continuous run's ETD2
/// turns them too: two calls a step, at t_n and at t_n + h (the predicted
/// state), whose angle the next step's first call nearly repeats.
///
/// Measured on the sampled 10 s paper run (cargo bench --bench servo):
/// see the README's bench section for the step it is part of. On the
/// continuous paper run with dead time (`feedopt simulate --scenario
/// paper-coupled --dead-time-v 6.2`, 2-core AMD EPYC): the run's own
/// `wall_ms` 41.1 ms with every sine afresh, 37.4 turned.
#[derive(Debug, Clone, Copy)]
pub struct Turning {
    anchor: f64,
    sin: f64,
    cos: f64,
}

impl Default for Turning {
    fn default() -> Self {
        Self::new()
    }
}

impl Turning {
    /// The angle the sines are turned from (NaN before the first call),
    /// for the tests of its users.
    #[cfg(test)]
    pub(crate) fn anchor_rad(&self) -> f64 {
        self.anchor
    }

    /// No anchor yet: the first call takes one.
    pub const fn new() -> Self {
        Self {
            anchor: f64::NAN,
            sin: 0.0,
            cos: 1.0,
        }
    }

    /// sin x and cos x.
    #[inline(always)]
    pub fn sin_cos(&mut self, x: f64) -> (f64, f64) {
        let d = x - self.anchor;
        // NaN (no anchor, or x itself) takes the fresh path.
        if !(d.abs() <= TURN_MAX_RAD) {
            let (s, c) = sin_cos(x);
            *self = Self {
                anchor: x,
                sin: s,
                cos: c,
            };
            return (s, c);
        }
        let d2 = d * d;
        let sd = d
            * (1.0
                + d2 * (-1.0 / 6.0
                    + d2 * (1.0 / 120.0
                        + d2 * (-1.0 / 5040.0
                            + d2 * (1.0 / 362_880.0 + d2 * (-1.0 / 39_916_800.0))))));
        let cd = 1.0
            + d2 * (-0.5
                + d2 * (1.0 / 24.0
                    + d2 * (-1.0 / 720.0
                        + d2 * (1.0 / 40_320.0
                            + d2 * (-1.0 / 3_628_800.0 + d2 * (1.0 / 479_001_600.0))))));
        (self.sin * cd + self.cos * sd, self.cos * cd - self.sin * sd)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_sin_cos_agrees_with_the_standard_library() {
        let mut worst: f64 = 0.0;
        let mut x = -1.0e5;
        while x < 1.0e5 {
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            worst = worst.max((s - s0).abs()).max((c - c0).abs());
            x += 0.618_033_988_7;
        }
        for k in -200..200 {
            // Near the reduction's quadrant boundaries.
            let x = k as f64 * std::f64::consts::FRAC_PI_4;
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            worst = worst.max((s - s0).abs()).max((c - c0).abs());
        }
        assert!(worst < 1e-15, "{worst}");
        assert_eq!(sin_cos(1e6), 1e6f64.sin_cos());
        assert!(sin_cos(f64::NAN).0.is_nan());
    }

    /// A shaft's angle sampled as the integrator does (small steps, then a
    /// jump, backwards, NaN), against the standard library: within 1e-15
    /// at every call, and the anchor renewed only past its bound.
    #[test]
    fn turning_agrees_with_the_standard_library_at_every_call() {
        let mut turn = Turning::new();
        let mut worst: f64 = 0.0;
        let mut fresh = 0;
        let mut x = 317.0;
        let mut last_anchor = f64::NAN;
        for k in 0..200_000 {
            // 30 teeth at 2 rad/s, 31.25 us an evaluation, with a wobble.
            x += 30.0 * 2.0 * 31.25e-6 * (1.0 + 0.3 * (k as f64 * 1e-3).sin());
            if k == 150_000 {
                x = -42.0; // a jump far from the anchor
            }
            let (s, c) = turn.sin_cos(x);
            let (s0, c0) = x.sin_cos();
            worst = worst.max((s - s0).abs()).max((c - c0).abs());
            if turn.anchor.to_bits() != last_anchor.to_bits() {
                // Renewed only past the bound (or the first time).
                assert!(
                    last_anchor.is_nan() || (x - last_anchor).abs() > TURN_MAX_RAD,
                    "renewed at {x} from {last_anchor}"
                );
                fresh += 1;
                last_anchor = turn.anchor;
            }
        }
        assert!(worst < 1e-15, "{worst}");
        // About 375 rad in all: one anchor per 0.25 rad, not one a call.
        assert!(fresh < 2000, "{fresh} anchors");
        // Backwards, by the largest step it turns.
        let (s, c) = turn.sin_cos(last_anchor - TURN_MAX_RAD);
        let (s0, c0) = (last_anchor - TURN_MAX_RAD).sin_cos();
        assert!((s - s0).abs() < 1e-15 && (c - c0).abs() < 1e-15);
        assert!(turn.sin_cos(f64::NAN).0.is_nan());
        // And it recovers after NaN.
        assert!((turn.sin_cos(1.0).0 - 1f64.sin()).abs() < 1e-16);
    }
}
