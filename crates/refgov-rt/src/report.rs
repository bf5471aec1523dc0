//! What a loop run achieved: settling at sample resolution and the control summary (max |u|,
//! samples above the limit, per impulse of a train). Computed after the run (allocates).
//!
//! The one definition: `refgov.rt.control_summary` and `refgov.rt.settling_samples` call
//! these through the binding, and the standalone runner writes them into its JSON.

/// Settling time [s] at sample resolution: from the start of sample 0 to the sample after the
/// last one with `|r* - y| >= tol` (what an encoder log shows); `Some(0)` if never, `None` if
/// not settled by the end. NaN samples (skipped periods) count as unsettled.
pub fn settling(y: &[f64], ts: f64, tol: f64, r_star: f64) -> Option<f64> {
    // Not `e >= tol`: NaN must count as outside the band.
    let inside = |v: f64| (r_star - v).abs() < tol;
    match y.iter().rposition(|&v| !inside(v)) {
        None => Some(0.0),
        Some(last) if last + 1 == y.len() => None,
        Some(last) => Some((last + 1) as f64 * ts),
    }
}

/// Per-impulse figures of an impulse train.
#[derive(Debug, Clone, PartialEq)]
pub struct Impulses {
    /// Impulses in the run.
    pub impulses: usize,
    /// Impulses after which the encoder samples settled before the next one.
    pub settled: usize,
    /// Median / max settling of the encoder samples over settled impulses [s].
    pub settling_median_s: Option<f64>,
    /// See `settling_median_s`.
    pub settling_max_s: Option<f64>,
    /// Median / max settling of the true position over settled impulses [s].
    pub settling_true_median_s: Option<f64>,
    /// See `settling_true_median_s`.
    pub settling_true_max_s: Option<f64>,
}

/// The control summary of a run (`refgov.rt.control_summary`).
#[derive(Debug, Clone, PartialEq)]
pub struct Control {
    /// Settling of the encoder samples after the first impulse [s].
    pub settling_s: Option<f64>,
    /// Settling of the true position after the first impulse [s].
    pub settling_true_s: Option<f64>,
    /// Largest finite |u| [N] (NaN if none).
    pub max_abs_u: f64,
    /// `max_abs_u / u_lim`.
    pub max_abs_u_over_limit: f64,
    /// Finite samples with `|u| > u_lim (1 + 1e-9)`.
    pub samples_above_limit: usize,
    /// Samples whose governor status is 1 (scalar: fallback; command: iteration budget).
    pub fallback_samples: usize,
    /// The settling band [m].
    pub tol_m: f64,
    /// The limit [N].
    pub u_lim_n: f64,
    /// With more than one impulse.
    pub impulses: Option<Impulses>,
}

fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    Some(if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    })
}

/// The control summary of the logged `y` (encoder), `pos_true`, `u` and `status`, with the
/// impulses at `first`, `first + every`, ... (`every = None`: one impulse at `first`).
#[allow(clippy::too_many_arguments)]
pub fn control(
    y: &[f64],
    pos_true: &[f64],
    u: &[f64],
    status: &[u8],
    ts: f64,
    u_lim: f64,
    tol: f64,
    every: Option<usize>,
    first: usize,
) -> Control {
    let n = y.len();
    let mut starts: Vec<usize> = match every {
        None => vec![first],
        Some(e) => (first..n).step_by(e.max(1)).collect(),
    };
    if starts.is_empty() {
        starts.push(first);
    }
    let seg = |v: &[f64], a: usize, b: usize| {
        let (a, b) = (a.min(v.len()), b.min(v.len()));
        settling(&v[a..b.max(a)], ts, tol, 0.0)
    };
    let ends: Vec<usize> = starts.iter().skip(1).copied().chain([n]).collect();
    let settle: Vec<Option<f64>> = starts
        .iter()
        .zip(&ends)
        .map(|(&a, &b)| seg(y, a, b))
        .collect();
    let settle_true: Vec<Option<f64>> = starts
        .iter()
        .zip(&ends)
        .map(|(&a, &b)| seg(pos_true, a, b))
        .collect();
    let finite = || u.iter().filter(|v| v.is_finite());
    let max_abs_u = finite().fold(f64::NAN, |m, v| m.max(v.abs()));
    let impulses = (starts.len() > 1).then(|| {
        let mut ok: Vec<f64> = settle.iter().flatten().copied().collect();
        let mut ok_true: Vec<f64> = settle_true.iter().flatten().copied().collect();
        let max = |v: &[f64]| v.iter().copied().reduce(f64::max);
        Impulses {
            impulses: starts.len(),
            settled: ok.len(),
            settling_max_s: max(&ok),
            settling_median_s: median(&mut ok),
            settling_true_max_s: max(&ok_true),
            settling_true_median_s: median(&mut ok_true),
        }
    });
    Control {
        settling_s: settle[0],
        settling_true_s: settle_true[0],
        max_abs_u,
        max_abs_u_over_limit: max_abs_u / u_lim,
        samples_above_limit: finite().filter(|v| v.abs() > u_lim * (1.0 + 1e-9)).count(),
        fallback_samples: status.iter().filter(|&&s| s == 1).count(),
        tol_m: tol,
        u_lim_n: u_lim,
        impulses,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settling_at_sample_resolution() {
        let ts = 1e-3;
        assert_eq!(settling(&[0.0, 0.0], ts, 1e-6, 0.0), Some(0.0));
        assert_eq!(settling(&[1.0, 0.0, 0.0], ts, 1e-6, 0.0), Some(1e-3));
        assert_eq!(settling(&[1.0, f64::NAN, 0.0], ts, 1e-6, 0.0), Some(2e-3));
        assert_eq!(settling(&[0.0, 1.0], ts, 1e-6, 0.0), None);
        assert_eq!(settling(&[], ts, 1e-6, 0.0), Some(0.0));
    }

    #[test]
    fn control_summary_of_a_train() {
        let y = [1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 1.0, 0.0];
        let u = [7.0, -2.0, f64::NAN, 1.0, 0.0, 0.0, 0.0, 0.0];
        let st = [0, 1, 255, 1, 0, 0, 0, 0];
        let c = control(&y, &y, &u, &st, 1.0, 6.0, 0.5, Some(3), 0);
        assert_eq!(c.settling_s, Some(1.0));
        assert_eq!(c.max_abs_u, 7.0);
        assert_eq!(c.samples_above_limit, 1);
        assert_eq!(c.fallback_samples, 2);
        let i = c.impulses.unwrap();
        assert_eq!((i.impulses, i.settled), (3, 3));
        // Segments [0,3) -> 1, [3,6) -> 2, [6,8) -> 1: median 1, max 2.
        assert_eq!(i.settling_median_s, Some(1.0));
        assert_eq!(i.settling_max_s, Some(2.0));
    }
}
