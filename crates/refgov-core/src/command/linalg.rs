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

/// `M += c a a'` on the lower triangle of the `k x k` row-major `m` (`a` of length k).
#[inline(never)]
pub(crate) fn rank_one_lower(m: &mut [f64], k: usize, c: f64, a: &[f64]) {
    if k == 0 {
        return;
    }
    for (p, (row, &ap)) in m.chunks_exact_mut(k).zip(a).enumerate() {
        let wp = c * ap;
        if wp != 0.0 {
            if let (Some(r), Some(x)) = (row.get_mut(..=p), a.get(..=p)) {
                axpy(r, wp, x);
            }
        }
    }
}

/// `out += sum_k v_k col_k` for the columns `col_k` (each of length `len`) stored one after
/// the other in `cols`: four columns per pass over `out` (one load and store of `out` per
/// four multiply-adds).
#[inline(never)]
pub(crate) fn cols_mul_add(cols: &[f64], len: usize, v: &[f64], out: &mut [f64]) {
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
        let mut c = block.chunks_exact(len);
        let (Some(c0), Some(c1), Some(c2), Some(c3)) = (c.next(), c.next(), c.next(), c.next())
        else {
            return;
        };
        let (Some(&v0), Some(&v1), Some(&v2), Some(&v3)) =
            (vk.first(), vk.get(1), vk.get(2), vk.get(3))
        else {
            return;
        };
        for ((o, (a0, a1)), (a2, a3)) in
            out.iter_mut().zip(c0.iter().zip(c1)).zip(c2.iter().zip(c3))
        {
            *o += (v0 * a0 + v1 * a1) + (v2 * a2 + v3 * a3);
        }
    }
    for (col, &vk) in rest.chunks_exact(len).zip(vr) {
        axpy(out, vk, col);
    }
}

/// In-place Cholesky `M = G G'` of the `k x k` row-major `m` (lower triangle, row by row).
/// Returns false if it is not numerically positive definite (or `m` is shorter than k x k).
#[inline(never)]
pub(crate) fn cholesky(m: &mut [f64], k: usize) -> bool {
    if k == 0 || m.len() < k * k {
        return false;
    }
    for i in 0..k {
        let Some((done, rest)) = m.split_at_mut_checked(i * k) else {
            return false;
        };
        let Some(row) = rest.get_mut(..k) else {
            return false;
        };
        for (j, rj) in done.chunks_exact(k).enumerate() {
            let (Some(li), Some(lj), Some(&gjj)) = (row.get(..j), rj.get(..j), rj.get(j)) else {
                return false;
            };
            let v = dot(li, lj);
            let Some(e) = row.get_mut(j) else {
                return false;
            };
            *e = (*e - v) / gjj;
        }
        let Some(li) = row.get(..i) else {
            return false;
        };
        let v = dot(li, li);
        let Some(e) = row.get_mut(i) else {
            return false;
        };
        let diag = *e - v;
        // Written so that NaN fails.
        if !(diag > 0.0 && diag.is_finite()) {
            return false;
        }
        *e = ComplexField::sqrt(diag);
    }
    true
}

/// Solves `G G' y = v` in place with the factor from [`cholesky`] (`v` of length k).
#[inline(never)]
pub(crate) fn cholesky_solve(m: &[f64], k: usize, v: &mut [f64]) {
    if k == 0 {
        return;
    }
    // G y = v, row by row.
    for (i, row) in m.chunks_exact(k).enumerate() {
        let Some((head, tail)) = v.split_at_mut_checked(i) else {
            return;
        };
        let (Some(vi), Some(&gii)) = (tail.first_mut(), row.get(i)) else {
            return;
        };
        *vi = (*vi - dot(row, head)) / gii;
    }
    // G' y = v by columns of G', i.e. rows of G: y_i final, then removed from the rows above.
    for (i, row) in m.chunks_exact(k).enumerate().rev() {
        let Some((head, tail)) = v.split_at_mut_checked(i) else {
            continue;
        };
        let (Some(vi), Some(&gii)) = (tail.first_mut(), row.get(i)) else {
            continue;
        };
        *vi /= gii;
        let yi = *vi;
        for (hp, gp) in head.iter_mut().zip(row) {
            *hp -= gp * yi;
        }
    }
}
