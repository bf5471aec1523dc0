//! The small dense kernels of the per-sample solve: dot product and Cholesky (hand-written so
//! the step stays allocation-free and panic-free on fixed, preallocated buffers).

use nalgebra::ComplexField;

/// Dot product with four independent partial sums: the products of the solve are short
/// (tens to hundreds of terms), and one running sum would make each wait for the last add.
#[inline]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for t in 0..4 {
            acc[t] += x[t] * y[t];
        }
    }
    let mut tail = 0.0;
    for (x, y) in ra.iter().zip(rb) {
        tail += x * y;
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// In-place Cholesky `M = G G'` of the leading `k x k` block (lower triangle, row stride
/// `stride`). Returns false if the block is not numerically positive definite.
pub(crate) fn cholesky(m: &mut [f64], k: usize, stride: usize) -> bool {
    for j in 0..k {
        let rj = &m[j * stride..j * stride + j];
        let diag = m[j * stride + j] - dot(rj, rj);
        if diag.is_nan() || diag <= 0.0 || !diag.is_finite() {
            return false;
        }
        let gjj = ComplexField::sqrt(diag);
        m[j * stride + j] = gjj;
        for i in j + 1..k {
            let v = m[i * stride + j]
                - dot(
                    &m[i * stride..i * stride + j],
                    &m[j * stride..j * stride + j],
                );
            m[i * stride + j] = v / gjj;
        }
    }
    true
}

/// Solves `G G' y = v` in place with the factor from [`cholesky`].
pub(crate) fn cholesky_solve(m: &[f64], k: usize, stride: usize, v: &mut [f64]) {
    for i in 0..k {
        let s = v[i] - dot(&m[i * stride..i * stride + i], &v[..i]);
        v[i] = s / m[i * stride + i];
    }
    for i in (0..k).rev() {
        let mut s = v[i];
        for p in i + 1..k {
            s -= m[p * stride + i] * v[p];
        }
        v[i] = s / m[i * stride + i];
    }
}
