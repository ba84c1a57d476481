//! Density views for studies too large to draw point by point: trials
//! counted into a fixed grid of bins as they stream past, drawn as one dot
//! per occupied bin, shaded by how many trials it holds. A plot's size is
//! bounded by its grid, whatever the number of trials.

use super::plot::Series;

/// Bins across and up a density plot.
pub const BINS_X: usize = 48;
pub const BINS_Y: usize = 32;

/// Shades from sparse to dense, with the count each starts at as a
/// fraction of the densest bin.
const SHADES: [(&str, f64); 4] = [
    ("#c6dbef", 0.0),
    ("#6baed6", 0.05),
    ("#2171b5", 0.25),
    ("#08306b", 0.6),
];

/// One shade's dots: its legend name, its colour and the bins' centres.
pub type Shade = (String, &'static str, Vec<(f64, f64)>);

/// Counts of trials in a grid over fixed axis extents (a log axis bins
/// its log10). Values outside the extent or not finite are counted as
/// outside, not drawn.
#[derive(Debug, Clone)]
pub struct Grid {
    x: (f64, f64),
    y: (f64, f64),
    log_x: bool,
    counts: Vec<u64>,
    pub inside: u64,
    pub outside: u64,
}

impl Grid {
    /// A grid over x in `x` and y in `y` (log10 of x when `log_x`, which
    /// needs x > 0).
    pub fn new(x: (f64, f64), y: (f64, f64), log_x: bool) -> Self {
        let t = |v: f64| if log_x { v.log10() } else { v };
        let widen = |(lo, hi): (f64, f64)| {
            if hi > lo {
                (lo, hi)
            } else {
                (lo - 0.5 * lo.abs().max(1e-9), hi + 0.5 * hi.abs().max(1e-9))
            }
        };
        Self {
            x: widen((t(x.0), t(x.1))),
            y: widen(y),
            log_x,
            counts: vec![0; BINS_X * BINS_Y],
            inside: 0,
            outside: 0,
        }
    }

    fn bin(v: f64, (lo, hi): (f64, f64), n: usize) -> Option<usize> {
        if !v.is_finite() || v < lo || v > hi {
            return None;
        }
        Some((((v - lo) / (hi - lo) * n as f64) as usize).min(n - 1))
    }

    pub fn add(&mut self, x: f64, y: f64) {
        let x = if self.log_x { x.log10() } else { x };
        match (Self::bin(x, self.x, BINS_X), Self::bin(y, self.y, BINS_Y)) {
            (Some(i), Some(j)) => {
                self.counts[j * BINS_X + i] += 1;
                self.inside += 1;
            }
            _ => self.outside += 1,
        }
    }

    /// The occupied bins as dot series, one per shade, named by the counts
    /// they hold ("1-12 trials a bin"); the densest shade last, on top.
    pub fn series(&self) -> Vec<Shade> {
        let max = self.counts.iter().copied().max().unwrap_or(0);
        if max == 0 {
            return Vec::new();
        }
        // Each shade's first count, kept only where it rises above the
        // shade before (a sparse grid has fewer shades).
        let mut shades: Vec<(&'static str, u64)> = Vec::new();
        for (color, f) in SHADES {
            let start = ((f * max as f64).ceil() as u64).max(1);
            if shades.last().is_none_or(|(_, last)| start > *last) {
                shades.push((color, start));
            }
        }
        let centre =
            |k: usize, (lo, hi): (f64, f64), n: usize| lo + (k as f64 + 0.5) * (hi - lo) / n as f64;
        let mut out = Vec::new();
        for (s, (color, lo)) in shades.iter().enumerate() {
            let (color, lo) = (*color, *lo);
            let hi = shades.get(s + 1).map_or(max, |(_, next)| next - 1);
            let points: Vec<(f64, f64)> = self
                .counts
                .iter()
                .enumerate()
                .filter(|(_, c)| (lo..=hi).contains(*c))
                .map(|(k, _)| {
                    let x = centre(k % BINS_X, self.x, BINS_X);
                    let x = if self.log_x { 10f64.powf(x) } else { x };
                    (x, centre(k / BINS_X, self.y, BINS_Y))
                })
                .collect();
            if points.is_empty() {
                continue;
            }
            let name = if lo == hi {
                format!("{lo} trials a bin")
            } else {
                format!("{lo}-{hi} trials a bin")
            };
            out.push((name, color, points));
        }
        out
    }
}

/// The series of a grid, for a [`super::plot::Plot`].
pub fn grid_series(named: &[Shade]) -> Vec<Series<'_>> {
    named
        .iter()
        .map(|(name, color, points)| Series {
            name,
            points: points.clone(),
            color,
            line: false,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_trial_is_counted_once_and_drawn_in_its_bin() {
        let mut g = Grid::new((0.0, 10.0), (-1.0, 1.0), false);
        for k in 0..10_000 {
            let x = (k % 100) as f64 / 10.0;
            g.add(x, (x * 0.7).sin());
        }
        g.add(f64::NAN, 0.0);
        g.add(11.0, 0.0);
        assert_eq!((g.inside, g.outside), (10_000, 2));
        let series = g.series();
        // One dot per occupied bin, at most the grid, densest shade last.
        let dots: usize = series.iter().map(|s| s.2.len()).sum();
        assert!(dots > 0 && dots <= BINS_X * BINS_Y);
        assert_eq!(series.last().unwrap().1, SHADES[3].0);
        // The counts the names give add up to the trials inside.
        let total: u64 = g.counts.iter().sum();
        assert_eq!(total, 10_000);
        for (_, _, pts) in &series {
            for (x, y) in pts {
                assert!((0.0..=10.0).contains(x) && (-1.0..=1.0).contains(y));
            }
        }
        // A log axis bins log10(x): 1..1000 fills the axis evenly.
        let mut l = Grid::new((1.0, 1000.0), (0.0, 1.0), true);
        for k in 0..=300 {
            l.add(10f64.powf(k as f64 / 100.0), 0.5);
        }
        assert_eq!(l.inside, 301);
        let occupied = l.counts.iter().filter(|c| **c > 0).count();
        assert_eq!(occupied, BINS_X);
    }
}
