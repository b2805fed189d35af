//! The dense separator of a two-chain factorisation (`banded_cholesky`, `block_tridiagonal`): the
//! few unknowns between the top-down and the bottom-up elimination chains, factorised last as one
//! small dense symmetric block `S = L·D·Lᵀ` (right-looking, in place) and solved with it.

/// `LDLᵀ` in place of the symmetric `k×k` row-major `s` (its lower triangle): `L` below the
/// diagonal, `1/d` on it. `Err((index, pivot))` at the first pivot that is not positive and finite.
pub(crate) fn ldlt(s: &mut [f64], k: usize) -> Result<(), (usize, f64)> {
    for j in 0..k {
        let d = s[j * k + j];
        if !(d > 0.0 && d.is_finite()) {
            return Err((j, d));
        }
        let inv = 1.0 / d;
        s[j * k + j] = inv;
        for i in j + 1..k {
            let lij = s[i * k + j] * inv;
            for c in j + 1..=i {
                s[i * k + c] -= lij * s[c * k + j];
            }
        }
        for i in j + 1..k {
            s[i * k + j] *= inv;
        }
    }
    Ok(())
}

/// `x ← S⁻¹·x` with the factor [`ldlt`] left in `s` (`k×k`, `x` of length `k`).
pub(crate) fn ldlt_solve(s: &[f64], k: usize, x: &mut [f64]) {
    for i in 0..k {
        for c in 0..i {
            x[i] -= s[i * k + c] * x[c];
        }
    }
    for i in (0..k).rev() {
        let mut v = x[i] * s[i * k + i];
        for c in i + 1..k {
            v -= s[c * k + i] * x[c];
        }
        x[i] = v;
    }
}
