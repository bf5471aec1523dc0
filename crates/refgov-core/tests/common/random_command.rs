//! A pseudo-random command-governor problem (H = G'G + I, dense hinge rows, deadline rows on
//! every other one) and the generator most fixtures draw it from. One file for the core's unit
//! tests (src/command/tests.rs includes it by path), its integration tests (tests/common) and
//! refgov-rt's tests (by path too: a test-only crate would be a dependency cycle through
//! refgov-core). It names nothing but what the including module imports
//! (`CommandDataOwned`), and no `Vec` (the unit tests also build without `std`).

use super::CommandDataOwned;

/// A linear congruential generator, uniform in [-1, 1) (deterministic, no dependency).
pub struct Lcg(pub u64);

impl Lcg {
    pub fn sym(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

/// The sizes and scales of a drawn problem ([`RandomCommand::draw`]).
pub struct RandomCommand {
    /// Decision variables.
    pub nz: usize,
    /// Hinge rows.
    pub rows: usize,
    /// Scale of the `fx` entries.
    pub fx_scale: f64,
    /// Scale of the `bx` entries.
    pub bx_scale: f64,
    /// Scale of the `br` entries; 0: `br` is zero and nothing is drawn for it.
    pub br_scale: f64,
}

impl RandomCommand {
    /// Draws G, `fx`, `fr`, `a`, `b0` (in [1, 2)), `bx`, `br` from `sym` in that order (the
    /// fixtures' data depend on it); `mu` 1e3, deadline rows (`step_of` = i / 2) on the even
    /// rows with `mu_late` 1e6; the loop's `l` (n = `l.len()`), `d` and `u_lim` as given.
    pub fn draw(
        &self,
        sym: &mut dyn FnMut() -> f64,
        l: &[f64],
        d: f64,
        u_lim: f64,
    ) -> CommandDataOwned {
        let (n, nz, rows) = (l.len(), self.nz, self.rows);
        let mut out = CommandDataOwned {
            h: (0..nz * nz).map(|_| sym()).collect(),
            ..Default::default()
        };
        let g = core::mem::take(&mut out.h);
        out.h = (0..nz * nz)
            .map(|k| {
                let (i, j) = (k / nz, k % nz);
                (0..nz).map(|q| g[q * nz + i] * g[q * nz + j]).sum::<f64>()
                    + if i == j { 1.0 } else { 0.0 }
            })
            .collect();
        out.fx = (0..nz * n).map(|_| self.fx_scale * sym()).collect();
        out.fr = (0..nz).map(|_| sym()).collect();
        out.a = (0..rows * nz).map(|_| sym()).collect();
        out.b0 = (0..rows).map(|_| 1.0 + sym().abs()).collect();
        out.bx = (0..rows * n).map(|_| self.bx_scale * sym()).collect();
        out.br = if self.br_scale == 0.0 {
            (0..rows).map(|_| 0.0).collect()
        } else {
            (0..rows).map(|_| self.br_scale * sym()).collect()
        };
        out.mu = (0..rows).map(|_| 1e3).collect();
        out.step_of = (0..rows)
            .map(|i| if i % 2 == 0 { (i / 2) as i64 } else { -1 })
            .collect();
        out.mu_late = (0..rows).map(|_| 1e6).collect();
        out.l = l.to_vec();
        out.d = d;
        out.u_lim = u_lim;
        out
    }
}
