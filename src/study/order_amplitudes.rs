//! A trial's order amplitudes as every trial stores them: for each of its
//! three signals, each order's kind, number and amplitude, in a few
//! hundred bytes (7 a line). The phases, exact frequencies, periods and
//! the reasons an order is unresolved are in the full order list of the
//! trial's plot data, kept for the trials that lead and recomputed for the
//! rest; the amplitudes are kept for every trial, so that a study's order
//! amplitudes can be read and plotted across its trials without
//! recomputing any.
//!
//! Layout: one version byte (1), then for the TE, acceleration and speed
//! signals in turn a u16 count of lines and per line the label's code
//! (u8, [`LABELS`]), k (u16) and the amplitude as an f32 (NaN when the
//! order is unresolved), all little-endian. An f32 holds 24 bits of the
//! amplitude: 6e-8 of it at most, far below any line's uncertainty.

use super::run::TrialOrders;
use crate::analysis::{OrderLabel, OrderLine};
use serde::{Deserialize, Serialize};

/// The labels by their stored code (a code is never reused).
pub const LABELS: [OrderLabel; 7] = [
    OrderLabel::Shaft,
    OrderLabel::Mesh,
    OrderLabel::SidebandUpper,
    OrderLabel::SidebandLower,
    OrderLabel::Motor6fe,
    OrderLabel::Resonance,
    OrderLabel::SegmentPass,
];

const VERSION: u8 = 1;

/// One order's amplitude: `None` when it is not resolved.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct LineAmplitude {
    pub label: OrderLabel,
    pub k: u32,
    /// In the signal's unit (um, m/s^2, r/min), to f32 precision.
    pub amplitude: Option<f32>,
}

/// The order amplitudes of a trial's three signals: transmission error
/// (um), load acceleration (m/s^2), motor speed (r/min).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, utoipa::ToSchema)]
pub struct OrderAmplitudes {
    pub te: Vec<LineAmplitude>,
    pub accel: Vec<LineAmplitude>,
    pub speed: Vec<LineAmplitude>,
}

fn lines(orders: &[OrderLine]) -> Vec<LineAmplitude> {
    orders
        .iter()
        .map(|o| LineAmplitude {
            label: o.label,
            k: o.k,
            // (An amplitude beyond f32's range, which no drive has, is
            // stored as unresolved rather than as infinite.)
            amplitude: o.amplitude.map(|a| a as f32).filter(|a| a.is_finite()),
        })
        .collect()
}

impl OrderAmplitudes {
    /// The amplitudes of a trial's full order list.
    pub fn of(orders: &TrialOrders) -> Self {
        Self {
            te: lines(&orders.te),
            accel: lines(&orders.accel),
            speed: lines(&orders.speed),
        }
    }

    fn signals(&self) -> [(&'static str, &[LineAmplitude]); 3] {
        [
            ("te", &self.te),
            ("accel", &self.accel),
            ("speed", &self.speed),
        ]
    }

    /// The stored form. Orders beyond what the layout holds (k or a count
    /// above 65 535) are not stored: no trial has them.
    pub fn encode(&self) -> Vec<u8> {
        let mut out =
            Vec::with_capacity(7 + 7 * (self.te.len() + self.accel.len() + self.speed.len()));
        out.push(VERSION);
        for (_, lines) in self.signals() {
            let kept: Vec<&LineAmplitude> = lines
                .iter()
                .filter(|l| l.k <= u16::MAX as u32)
                .take(u16::MAX as usize)
                .collect();
            out.extend((kept.len() as u16).to_le_bytes());
            for l in kept {
                let code = LABELS
                    .iter()
                    .position(|x| *x == l.label)
                    .expect("every label has a code");
                out.push(code as u8);
                out.extend((l.k as u16).to_le_bytes());
                out.extend(l.amplitude.unwrap_or(f32::NAN).to_le_bytes());
            }
        }
        out
    }

    /// Read the stored form back.
    pub fn decode(bytes: &[u8]) -> Result<Self, String> {
        let mut at = 0usize;
        let mut take = |n: usize| -> Result<&[u8], String> {
            let s = bytes
                .get(at..at + n)
                .ok_or_else(|| format!("order amplitudes end early ({} bytes)", bytes.len()))?;
            at += n;
            Ok(s)
        };
        let version = take(1)?[0];
        if version != VERSION {
            return Err(format!("order amplitudes of unknown version {version}"));
        }
        let mut signals: [Vec<LineAmplitude>; 3] = Default::default();
        for lines in &mut signals {
            let n = u16::from_le_bytes(take(2)?.try_into().expect("2 bytes")) as usize;
            for _ in 0..n {
                let code = take(1)?[0] as usize;
                let label = *LABELS
                    .get(code)
                    .ok_or_else(|| format!("order amplitudes: unknown label code {code}"))?;
                let k = u16::from_le_bytes(take(2)?.try_into().expect("2 bytes")) as u32;
                let a = f32::from_le_bytes(take(4)?.try_into().expect("4 bytes"));
                lines.push(LineAmplitude {
                    label,
                    k,
                    amplitude: (!a.is_nan()).then_some(a),
                });
            }
        }
        if at != bytes.len() {
            return Err(format!(
                "order amplitudes: {} bytes after the last line",
                bytes.len() - at
            ));
        }
        let [te, accel, speed] = signals;
        Ok(Self { te, accel, speed })
    }

    /// Whether a full order list (recomputed, say) has these amplitudes:
    /// the same orders in the same order, each amplitude the same to f32.
    /// The first difference otherwise.
    pub fn check(&self, orders: &TrialOrders) -> Result<(), String> {
        let other = Self::of(orders);
        for ((name, want), (_, got)) in self.signals().into_iter().zip(other.signals()) {
            if want.len() != got.len() {
                return Err(format!(
                    "{name}: {} orders stored, {} now",
                    want.len(),
                    got.len()
                ));
            }
            if let Some((w, g)) = want.iter().zip(got).find(|(w, g)| w != g) {
                return Err(format!(
                    "{name} {} k={}: {:?} stored, {:?} now",
                    w.label.as_str(),
                    w.k,
                    w.amplitude,
                    g.amplitude
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(label: OrderLabel, k: u32, amplitude: Option<f64>) -> OrderLine {
        OrderLine {
            label,
            k,
            hz: 12.5 * k as f64,
            amplitude,
            phase_deg: amplitude.map(|_| 30.0),
            periods: 40.0,
            resolved: amplitude.is_some(),
            reason: amplitude.is_none().then(|| "too few periods".into()),
        }
    }

    #[test]
    fn amplitudes_round_trip_in_seven_bytes_a_line() {
        let orders = TrialOrders {
            te: LABELS
                .iter()
                .enumerate()
                .map(|(i, l)| line(*l, i as u32 + 1, Some(0.1 + i as f64 / 3.0)))
                .collect(),
            accel: vec![
                line(OrderLabel::Mesh, 2, None),
                line(OrderLabel::Resonance, 1, Some(f64::NAN)),
                line(OrderLabel::Motor6fe, 300, Some(1.0e-9)),
            ],
            speed: vec![],
        };
        let a = OrderAmplitudes::of(&orders);
        let bytes = a.encode();
        assert_eq!(bytes.len(), 1 + 3 * 2 + 7 * 10);
        let back = OrderAmplitudes::decode(&bytes).unwrap();
        assert_eq!(back, a);
        // Each amplitude is the f64's nearest f32; unresolved and NaN read
        // back as none.
        assert_eq!(back.te[2].amplitude, Some((0.1 + 2.0 / 3.0) as f32));
        assert!((back.te[2].amplitude.unwrap() as f64 - (0.1 + 2.0 / 3.0)).abs() < 1e-7);
        assert_eq!(back.accel[0].amplitude, None);
        assert_eq!(back.accel[1].amplitude, None);
        assert_eq!(back.accel[2].k, 300);
        assert!(a.check(&orders).is_ok());
        // A recomputation that differs says where.
        let mut other = orders.clone();
        other.te[3].amplitude = Some(5.0);
        let e = a.check(&other).unwrap_err();
        assert!(e.starts_with("te sideband_lower k=4"), "{e}");
        other.te.pop();
        assert_eq!(a.check(&other).unwrap_err(), "te: 7 orders stored, 6 now");
    }

    #[test]
    fn damaged_bytes_are_an_error_not_a_panic() {
        let bytes = OrderAmplitudes::of(&TrialOrders {
            te: vec![line(OrderLabel::Mesh, 1, Some(2.0))],
            ..Default::default()
        })
        .encode();
        for cut in 0..bytes.len() {
            assert!(
                OrderAmplitudes::decode(&bytes[..cut]).is_err(),
                "cut at {cut}"
            );
        }
        let mut extra = bytes.clone();
        extra.push(0);
        assert!(OrderAmplitudes::decode(&extra).is_err());
        let mut version = bytes.clone();
        version[0] = 9;
        assert!(OrderAmplitudes::decode(&version)
            .unwrap_err()
            .contains("version 9"));
        let mut label = bytes;
        label[3] = 200;
        assert!(OrderAmplitudes::decode(&label)
            .unwrap_err()
            .contains("label code 200"));
    }
}
