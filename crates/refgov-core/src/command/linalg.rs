//! The small dense kernels of the per-sample solve: dot product, rank-one update and Cholesky
//! (hand-written so the step stays allocation-free and panic-free on fixed, preallocated
//! buffers: slices are walked by iterators and `chunks_exact`, indexed only through `get`).
//! The kernels whose cost makes up the work bound are kept out of line (`inline(never)`), so
//! that callgrind counts each call (docs/beyond.md, "The solver's work bound").

use nalgebra::ComplexField;

/// Dot product with four independent partial sums: the products of the solve are short
/// (tens to hundreds of terms), and one running sum would make each wait for the last add.
#[inline]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (a.get(..n).unwrap_or(&[]), b.get(..n).unwrap_or(&[]));
    let mut acc = [0.0f64; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        if let (Ok(x), Ok(y)) = (<&[f64; 4]>::try_from(x), <&[f64; 4]>::try_from(y)) {
            acc[0] += x[0] * y[0];
            acc[1] += x[1] * y[1];
            acc[2] += x[2] * y[2];
            acc[3] += x[3] * y[3];
        }
    }
    let mut tail = 0.0;
    for (x, y) in ra.iter().zip(rb) {
        tail += x * y;
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// `dst = src` over the common length (the buffers the step copies have equal lengths by
/// construction; the common length makes that visible to the no-panic proof).
#[inline]
pub(crate) fn copy_common(dst: &mut [f64], src: &[f64]) {
    let k = dst.len().min(src.len());
    if let (Some(d), Some(s)) = (dst.get_mut(..k), src.get(..k)) {
        d.copy_from_slice(s);
    }
}

/// `y += c x` over the common length, four lanes at a time (so it compiles to packed
/// multiply-adds).
#[inline]
pub(crate) fn axpy(y: &mut [f64], c: f64, x: &[f64]) {
    let n = y.len().min(x.len());
    let (Some(y), Some(x)) = (y.get_mut(..n), x.get(..n)) else {
        return;
    };
    let mut ys = y.chunks_exact_mut(4);
    let mut xs = x.chunks_exact(4);
    for (yc, xc) in (&mut ys).zip(&mut xs) {
        if let (Ok(yc), Ok(xc)) = (<&mut [f64; 4]>::try_from(yc), <&[f64; 4]>::try_from(xc)) {
            yc[0] += c * xc[0];
            yc[1] += c * xc[1];
            yc[2] += c * xc[2];
            yc[3] += c * xc[3];
        }
    }
    for (yi, xi) in ys.into_remainder().iter_mut().zip(xs.remainder()) {
        *yi += c * xi;
    }
}

/// Fills the packed lower triangle `out` (row p: `p + 1` entries at `p (p + 1) / 2`) of the
/// `k x k` matrix with entries `entry(p, q)`, `q <= p`.
pub(crate) fn pack_lower(out: &mut [f64], k: usize, entry: impl Fn(usize, usize) -> f64) {
    let mut it = out.iter_mut();
    for p in 0..k {
        for q in 0..=p {
            if let Some(e) = it.next() {
                *e = entry(p, q);
            }
        }
    }
}

/// Writes the packed lower triangle `packed` into the lower triangle of the `k x k` row-major
/// `m` (the upper part is not read by the factorization and left as it is).
#[inline(never)]
pub(crate) fn unpack_lower(m: &mut [f64], k: usize, packed: &[f64]) {
    let mut off = 0usize;
    for (p, row) in m.chunks_exact_mut(k.max(1)).enumerate() {
        let (Some(dst), Some(src)) = (row.get_mut(..=p), packed.get(off..off + p + 1)) else {
            return;
        };
        dst.copy_from_slice(src);
        off += p + 1;
    }
}

/// The first and last index of a nonzero entry of `a` (`(1, 0)`, an empty range, when none).
pub(crate) fn nonzero_range(a: &[f64]) -> (usize, usize) {
    let first = a.iter().position(|&v| v != 0.0);
    let last = a.iter().rposition(|&v| v != 0.0);
    match (first, last) {
        (Some(f), Some(l)) => (f, l),
        _ => (1, 0),
    }
}

/// Dot product for the short vectors of the factorization (lengths 0..k): a plain loop with
/// two partial sums, without the setup of [`dot`] that dominates at these lengths.
#[inline(always)]
fn dot_short(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (a.get(..n).unwrap_or(&[]), b.get(..n).unwrap_or(&[]));
    let (mut s0, mut s1) = (0.0, 0.0);
    let mut ca = a.chunks_exact(2);
    let mut cb = b.chunks_exact(2);
    for (x, y) in (&mut ca).zip(&mut cb) {
        if let (Some(&x0), Some(&x1), Some(&y0), Some(&y1)) =
            (x.first(), x.get(1), y.first(), y.get(1))
        {
            s0 += x0 * y0;
            s1 += x1 * y1;
        }
    }
    if let (Some(&x), Some(&y)) = (ca.remainder().first(), cb.remainder().first()) {
        s0 += x * y;
    }
    s0 + s1
}

/// `out += sum_k v_k col_k` for the columns `col_k` (each of length `len`) stored one after
/// the other in `cols`: four columns per pass over `out` (one load and store of `out` per
/// four multiply-adds), four entries of `out` at a time as fixed-size lanes (`[f64; 4]`, no
/// bounds check in the loop), so that it compiles to packed multiply-adds (two lanes with the
/// baseline x86-64 target, four with AVX2 and FMA).
#[inline(never)]
pub(crate) fn cols_mul_add(cols: &[f64], len: usize, v: &[f64], out: &mut [f64]) {
    cols_mul_add_passes::<false>(cols, len, v, out);
}

/// [`cols_mul_add`] without the passes whose `v_k` are all zero (a pass of four columns, or a
/// remainder column): the bounds solver's direction is zero on its fixed variables, half of
/// them in the lean design's worst step, and those are mostly the plan's first blocks (the
/// first pass). The same passes over the same columns otherwise, so the same bits: a skipped
/// pass would have added exact zeros to sums that start at `+0` or hold a sum of products,
/// never `-0` where the skipped zero were `+0`.
#[inline(never)]
pub(crate) fn cols_mul_add_moving(cols: &[f64], len: usize, v: &[f64], out: &mut [f64]) {
    cols_mul_add_passes::<true>(cols, len, v, out);
}

/// The passes of [`cols_mul_add`]; with `SKIP_ZERO` those whose `v_k` are all zero are left
/// out ([`cols_mul_add_moving`]). One body for both, compiled twice (the test is a constant).
#[inline(always)]
fn cols_mul_add_passes<const SKIP_ZERO: bool>(
    cols: &[f64],
    len: usize,
    v: &[f64],
    out: &mut [f64],
) {
    if len == 0 {
        return;
    }
    let out = match out.get_mut(..len) {
        Some(o) => o,
        None => return,
    };
    let quads = cols.chunks_exact(4 * len);
    let rest = quads.remainder();
    let vq = v.chunks_exact(4);
    let vr = vq.remainder();
    for (block, vk) in quads.zip(vq) {
        let Ok(&[v0, v1, v2, v3]) = <&[f64; 4]>::try_from(vk) else {
            return;
        };
        if SKIP_ZERO && v0 == 0.0 && v1 == 0.0 && v2 == 0.0 && v3 == 0.0 {
            continue;
        }
        let (Some(c0), Some(c1), Some(c2), Some(c3)) = (
            block.get(..len),
            block.get(len..2 * len),
            block.get(2 * len..3 * len),
            block.get(3 * len..4 * len),
        ) else {
            return;
        };
        quad_mul_add(out, [c0, c1, c2, c3], [v0, v1, v2, v3]);
    }
    for (col, &vk) in rest.chunks_exact(len).zip(vr) {
        if !SKIP_ZERO || vk != 0.0 {
            axpy(out, vk, col);
        }
    }
}

/// `out += v0 c0 + v1 c1 + v2 c2 + v3 c3` (all of `out`'s length), four entries at a time.
#[inline(always)]
fn quad_mul_add(out: &mut [f64], c: [&[f64]; 4], v: [f64; 4]) {
    let n = c.iter().fold(out.len(), |n, ci| n.min(ci.len()));
    let (Some(out), Some(c0), Some(c1), Some(c2), Some(c3)) = (
        out.get_mut(..n),
        c[0].get(..n),
        c[1].get(..n),
        c[2].get(..n),
        c[3].get(..n),
    ) else {
        return;
    };
    let mut oc = out.chunks_exact_mut(4);
    let (mut a0, mut a1, mut a2, mut a3) = (
        c0.chunks_exact(4),
        c1.chunks_exact(4),
        c2.chunks_exact(4),
        c3.chunks_exact(4),
    );
    for (o, ((x0, x1), (x2, x3))) in
        (&mut oc).zip((&mut a0).zip(&mut a1).zip((&mut a2).zip(&mut a3)))
    {
        let (Ok(o), Ok(x0), Ok(x1), Ok(x2), Ok(x3)) = (
            <&mut [f64; 4]>::try_from(o),
            <&[f64; 4]>::try_from(x0),
            <&[f64; 4]>::try_from(x1),
            <&[f64; 4]>::try_from(x2),
            <&[f64; 4]>::try_from(x3),
        ) else {
            continue;
        };
        for l in 0..4 {
            o[l] += (v[0] * x0[l] + v[1] * x1[l]) + (v[2] * x2[l] + v[3] * x3[l]);
        }
    }
    let tails = a0
        .remainder()
        .iter()
        .zip(a1.remainder())
        .zip(a2.remainder().iter().zip(a3.remainder()));
    for (o, ((x0, x1), (x2, x3))) in oc.into_remainder().iter_mut().zip(tails) {
        *o += (v[0] * x0 + v[1] * x1) + (v[2] * x2 + v[3] * x3);
    }
}

/// In-place Cholesky `M = G G'` of the `k x k` row-major `m` (lower triangle, row by row).
/// Returns false if it is not numerically positive definite (or `m` is shorter than k x k).
pub(crate) fn cholesky(m: &mut [f64], k: usize) -> bool {
    k > 0 && cholesky_rows(m, k, k, 0)
}

/// Rows `start..k` of the Cholesky factor of the `k x k` matrix whose lower triangle is in `m`
/// with row stride `ld` (row i at `i ld`), rows `0..start` already holding the factor of its
/// leading `start x start` block: the left-looking recurrence reads only the matrix's row i
/// and the factor's rows above it, so a factor whose matrix lost rows and columns at
/// positions `>= start` keeps its first `start` rows, and continuing from there gives exactly
/// (bit for bit) the factor computed from scratch. Returns false if the matrix is not
/// numerically positive definite (or `m` is too short); the rows from the failing one on are
/// then not a factor.
#[inline(never)]
pub(crate) fn cholesky_rows(m: &mut [f64], ld: usize, k: usize, start: usize) -> bool {
    if k > ld || m.len() < ld * k.saturating_sub(1) + k {
        return false;
    }
    for i in start..k {
        let Some((done, rest)) = m.split_at_mut_checked(i * ld) else {
            return false;
        };
        let Some(row) = rest.get_mut(..k) else {
            return false;
        };
        for (j, rj) in done.chunks_exact(ld).enumerate() {
            let (Some(li), Some(lj), Some(&gjj)) = (row.get(..j), rj.get(..j), rj.get(j)) else {
                return false;
            };
            let v = dot_short(li, lj);
            let Some(e) = row.get_mut(j) else {
                return false;
            };
            *e = (*e - v) / gjj;
        }
        let Some(li) = row.get(..i) else {
            return false;
        };
        let v = dot_short(li, li);
        let Some(e) = row.get_mut(i) else {
            return false;
        };
        let diag = *e - v;
        // `0 < diag < inf`, written so that NaN fails. `diag * 0 == 0` is `diag.is_finite()`
        // as two float operations: `is_finite` (or `< inf`) next to `> 0` is folded into an
        // integer class test of ~20 instructions per row.
        if !(diag > 0.0 && diag * 0.0 == 0.0) {
            return false;
        }
        *e = ComplexField::sqrt(diag);
    }
    true
}

/// Solves `G G' y = v` in place with the factor from [`cholesky`] (`v` of length k).
pub(crate) fn cholesky_solve(m: &[f64], k: usize, v: &mut [f64]) {
    cholesky_solve_ld(m, k, k, v);
}

/// [`cholesky_solve`] for a `k x k` factor stored with row stride `ld`.
pub(crate) fn cholesky_solve_ld(m: &[f64], ld: usize, k: usize, v: &mut [f64]) {
    cholesky_forward(m, ld, k, 0, v);
    cholesky_backward(m, ld, k, v);
}

/// Entries `from..k` of the solution of `G y = v` in place (`G` the `k x k` factor with row
/// stride `ld`), entries `0..from` of `v` already holding it: entry i reads only the factor's
/// row i and the solution above it, so a factor and right-hand side that keep their first
/// `from` rows keep those entries (bit for bit).
#[inline(never)]
pub(crate) fn cholesky_forward(m: &[f64], ld: usize, k: usize, from: usize, v: &mut [f64]) {
    let Some(m) = m.get(..ld * k) else {
        return;
    };
    for (i, row) in m.chunks_exact(ld.max(1)).enumerate().skip(from) {
        let Some((head, tail)) = v.split_at_mut_checked(i) else {
            return;
        };
        let (Some(vi), Some(&gii)) = (tail.first_mut(), row.get(i)) else {
            return;
        };
        *vi = (*vi - dot_short(row, head)) / gii;
    }
}

/// Solves `G' y = v` in place (`G` the `k x k` factor with row stride `ld`), by columns of
/// `G'`, i.e. rows of `G`: `y_i` final, then removed from the entries above.
#[inline(never)]
pub(crate) fn cholesky_backward(m: &[f64], ld: usize, k: usize, v: &mut [f64]) {
    if m.len() < ld * k {
        return;
    }
    // Row i by its index (`i ld`): `chunks_exact(ld).enumerate().rev()` divided by `ld` for
    // every row. The rows a short `v` or `ld` leaves out are skipped, as before.
    for i in (0..k.min(ld).min(v.len())).rev() {
        let (Some(row), Some((head, tail))) =
            (m.get(i * ld..i * ld + i + 1), v.split_at_mut_checked(i))
        else {
            continue;
        };
        let (Some(vi), Some((&gii, row))) = (tail.first_mut(), row.split_last()) else {
            continue;
        };
        *vi /= gii;
        // head -= y_i G[i, ..i], as an axpy with -y_i (the same bits: (-y) g = -(y g)).
        axpy_short(head, -*vi, row);
    }
}

/// `y += c x` over the common length for the short rows of the factor (lengths 0..k): two
/// lanes at a time, without the setup of [`axpy`]'s four-lane loop that dominates at these
/// lengths. Each entry takes the same one product and add as in [`axpy`] (the same bits).
#[inline(always)]
fn axpy_short(y: &mut [f64], c: f64, x: &[f64]) {
    let n = y.len().min(x.len());
    let (Some(y), Some(x)) = (y.get_mut(..n), x.get(..n)) else {
        return;
    };
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += c * xi;
    }
}

/// Deletes row and column `p` of the matrix whose Cholesky factor `G` (`k x k`, lower, row
/// stride `ld`) is in `m`: afterwards the leading `(k - 1) x (k - 1)` (same stride) holds the
/// factor of that `(k - 1) x (k - 1)` matrix. Rows above `p` stay where they are, untouched;
/// the rows below move up one and lose column `p`, and the trailing block becomes the factor
/// of `G33 G33' + g g'` (`g` the deleted column below the diagonal): a rank-one update
/// (`O((k - p)^2)`, always well defined: no downdate). `x` is scratch (>= k). False when the
/// result is not finite (then `m` must be refactored).
#[inline(never)]
pub(crate) fn cholesky_delete(m: &mut [f64], ld: usize, k: usize, p: usize, x: &mut [f64]) -> bool {
    if p >= k || k > ld || m.len() < ld * k || x.len() < k {
        return false;
    }
    // The deleted column below the diagonal.
    let tail = k - (p + 1);
    for (i, xi) in x.iter_mut().enumerate().take(tail) {
        *xi = m.get((p + 1 + i) * ld + p).copied().unwrap_or(0.0);
    }
    // Rows p + 1.. up one, without column p (row i's entries 0..=i into row i - 1).
    for i in (p + 1)..k {
        let Some((up, down)) = m.split_at_mut_checked(i * ld) else {
            return false;
        };
        let (Some(dst), Some(src)) = (up.get_mut((i - 1) * ld..(i - 1) * ld + i), down.get(..=i))
        else {
            return false;
        };
        if let (Some(d), Some(s)) = (dst.get_mut(..p), src.get(..p)) {
            copy_common(d, s);
        }
        if let (Some(d), Some(s)) = (dst.get_mut(p..), src.get(p + 1..)) {
            copy_common(d, s);
        }
    }
    // Rank-one update of the trailing block (rows and columns p.. of the new factor).
    for j in 0..tail {
        let jj = p + j;
        let (Some(&ljj), Some(&xj)) = (m.get(jj * ld + jj), x.get(j)) else {
            return false;
        };
        let r = ComplexField::sqrt(ljj * ljj + xj * xj);
        if !(r > 0.0 && r.is_finite() && ljj != 0.0) {
            return false;
        }
        let (c, sn) = (r / ljj, xj / ljj);
        if let Some(e) = m.get_mut(jj * ld + jj) {
            *e = r;
        }
        for i in (j + 1)..tail {
            let ii = p + i;
            let (Some(lij), Some(xi)) = (m.get(ii * ld + jj).copied(), x.get(i).copied()) else {
                return false;
            };
            let l_new = (lij + sn * xi) / c;
            if let Some(e) = m.get_mut(ii * ld + jj) {
                *e = l_new;
            }
            if let Some(e) = x.get_mut(i) {
                *e = c * xi - sn * l_new;
            }
        }
    }
    true
}

#[cfg(test)]
mod kernel_tests {
    use super::*;

    #[test]
    fn dot_short_uses_the_common_length() {
        let a = [1.0, 2.0, 3.0, 4.0];
        let b = [1.0, 1.0, 1.0];
        assert_eq!(dot_short(&a, &b), 6.0);
        assert_eq!(dot_short(&b, &a), 6.0);
        assert_eq!(dot_short(&a[..1], &b), 1.0);
    }

    #[test]
    fn packed_round_trip_and_cholesky_solve() {
        // M = G G' for a known lower G; the packed lower triangle, unpacked and factored,
        // solves M y = v.
        let k = 5;
        let g: [[f64; 5]; 5] = [
            [2.0, 0.0, 0.0, 0.0, 0.0],
            [0.5, 1.5, 0.0, 0.0, 0.0],
            [-0.3, 0.2, 1.1, 0.0, 0.0],
            [0.1, -0.4, 0.3, 0.9, 0.0],
            [0.7, 0.0, -0.2, 0.5, 1.3],
        ];
        let entry = |p: usize, q: usize| (0..k).map(|r| g[p][r] * g[q][r]).sum::<f64>();
        let mut packed = [0.0; 15];
        pack_lower(&mut packed, k, entry);
        let mut m = [f64::NAN; 25];
        unpack_lower(&mut m, k, &packed);
        assert!(cholesky(&mut m, k));
        let y0 = [1.0, -2.0, 0.5, 3.0, -1.0];
        let mut v: [f64; 5] = core::array::from_fn(|p| (0..k).map(|q| entry(p, q) * y0[q]).sum());
        cholesky_solve(&m, k, &mut v);
        for (a, b) in v.iter().zip(&y0) {
            assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        }
    }

    #[test]
    fn cholesky_delete_is_the_factor_without_that_row_and_column() {
        let k = 5;
        let g: [[f64; 5]; 5] = [
            [2.0, 0.0, 0.0, 0.0, 0.0],
            [0.5, 1.5, 0.0, 0.0, 0.0],
            [-0.3, 0.2, 1.1, 0.0, 0.0],
            [0.1, -0.4, 0.3, 0.9, 0.0],
            [0.7, 0.0, -0.2, 0.5, 1.3],
        ];
        let entry = |p: usize, q: usize| (0..k).map(|r| g[p][r] * g[q][r]).sum::<f64>();
        for del in 0..k {
            let mut m = [0.0; 25];
            for p in 0..k {
                for q in 0..=p {
                    m[p * k + q] = entry(p, q);
                }
            }
            assert!(cholesky(&mut m, k));
            let mut x = [0.0; 5];
            assert!(cholesky_delete(&mut m, k, k, del, &mut x));
            // The reference: the reduced matrix factored from scratch.
            let keep: alloc::vec::Vec<usize> = (0..k).filter(|&i| i != del).collect();
            let mut r = [0.0; 16];
            for (p, &i) in keep.iter().enumerate() {
                for (q, &j) in keep.iter().enumerate().take(p + 1) {
                    r[p * 4 + q] = entry(i, j);
                }
            }
            assert!(cholesky(&mut r, 4));
            for p in 0..4 {
                for q in 0..=p {
                    let (a, b) = (m[p * 5 + q], r[p * 4 + q]);
                    assert!((a - b).abs() < 1e-12, "del {del} ({p}, {q}): {a} vs {b}");
                }
            }
        }
    }

    /// A 7 x 7 positive definite test matrix: `G G'` for a lower `G` with a dominant diagonal.
    fn spd7(p: usize, q: usize) -> f64 {
        let g = |i: usize, j: usize| -> f64 {
            if j > i {
                0.0
            } else if i == j {
                2.0 + 0.25 * i as f64
            } else {
                ((3 * i + 5 * j) % 7) as f64 * 0.125 - 0.375
            }
        };
        (0..7).map(|r| g(p, r) * g(q, r)).sum()
    }

    #[test]
    fn cholesky_rows_continues_bit_for_bit_with_a_stride() {
        // The factor of a reduced matrix (positions 0, 2, 3, 5 of the 7 x 7, stride 9):
        // rows 0..2 kept from the factor of a larger one with the same leading variables,
        // the rest continued, equal bit for bit to the factor from scratch.
        let (ld, keep_big, keep) = (9usize, [0usize, 2, 3, 4, 6, 5], [0usize, 2, 3, 5]);
        let fill = |m: &mut [f64], vars: &[usize], from: usize| {
            for (p, &i) in vars.iter().enumerate().skip(from) {
                for (q, &j) in vars.iter().enumerate().take(p + 1) {
                    m[p * ld + q] = spd7(i, j);
                }
            }
        };
        let mut m = [f64::NAN; 81];
        fill(&mut m, &keep_big, 0);
        assert!(cholesky_rows(&mut m, ld, keep_big.len(), 0));
        fill(&mut m, &keep, 3);
        assert!(cholesky_rows(&mut m, ld, keep.len(), 3));
        let mut r = [0.0; 16];
        for (p, &i) in keep.iter().enumerate() {
            for (q, &j) in keep.iter().enumerate().take(p + 1) {
                r[p * 4 + q] = spd7(i, j);
            }
        }
        assert!(cholesky(&mut r, 4));
        for p in 0..4 {
            for q in 0..=p {
                assert_eq!(
                    m[p * ld + q].to_bits(),
                    r[p * 4 + q].to_bits(),
                    "({p}, {q})"
                );
            }
        }
        // And its solve with the stride is the solve of the packed one.
        let (mut v, mut w) = ([1.0, -2.0, 0.5, 3.0], [1.0, -2.0, 0.5, 3.0]);
        cholesky_solve_ld(&m, ld, 4, &mut v);
        cholesky_solve(&r, 4, &mut w);
        assert_eq!(v.map(f64::to_bits), w.map(f64::to_bits));
    }

    #[test]
    fn cholesky_delete_with_a_stride_keeps_the_rows_above() {
        let (ld, k) = (8usize, 7usize);
        for del in 0..k {
            let mut m = [f64::NAN; 64];
            for p in 0..k {
                for q in 0..=p {
                    m[p * ld + q] = spd7(p, q);
                }
            }
            assert!(cholesky_rows(&mut m, ld, k, 0));
            let before = m;
            let mut x = [0.0; 7];
            assert!(cholesky_delete(&mut m, ld, k, del, &mut x));
            let keep: alloc::vec::Vec<usize> = (0..k).filter(|&i| i != del).collect();
            let mut r = [0.0; 36];
            for (p, &i) in keep.iter().enumerate() {
                for (q, &j) in keep.iter().enumerate().take(p + 1) {
                    r[p * 6 + q] = spd7(i, j);
                }
            }
            assert!(cholesky(&mut r, 6));
            for p in 0..6 {
                for q in 0..=p {
                    let (a, b) = (m[p * ld + q], r[p * 6 + q]);
                    assert!((a - b).abs() < 1e-12, "del {del} ({p}, {q}): {a} vs {b}");
                    if p < del {
                        assert_eq!(a.to_bits(), before[p * ld + q].to_bits());
                    }
                }
            }
        }
    }
}
