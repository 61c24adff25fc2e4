//! Small dense linear algebra on nalgebra, shared by the mixer (its 4×4 allocation
//! inverse), the rotor calibration's fit to the propeller table, the least-squares fits of
//! `validate::rotor_speeds` and of the NeuroBEM study examples ([`lstsq`] is public for
//! them), and the parameter covariances of `validate::calibrate` ([`inverse_symmetric`]).
//!
//! Every entry refuses an ill-conditioned problem (`None`) rather than return a
//! solution dominated by round-off: the ratio of the smallest to the largest singular
//! value of the (column-scaled) matrix must exceed a stated bound.

use nalgebra::{DMatrix, DVector, SVD};

/// Smallest accepted σ_min/σ_max of a square matrix that is inverted or solved.
const RCOND_SQUARE: f64 = 1e-12;
/// Smallest accepted σ_min/σ_max of a column-scaled least-squares design matrix.
const RCOND_LSTSQ: f64 = 1e-8;
/// Iteration cap of the SVD (its implicit QR sweeps); a matrix of finite entries
/// converges in a few per singular value, so reaching it means no answer.
const SVD_MAX_ITERATIONS: usize = 10_000;

/// The SVD of `m` (U and Vᵀ only when asked for), `None` if it does not converge.
fn svd(m: DMatrix<f64>, vectors: bool) -> Option<SVD<f64, nalgebra::Dyn, nalgebra::Dyn>> {
    SVD::try_new(m, vectors, vectors, f64::EPSILON, SVD_MAX_ITERATIONS)
}

/// σ_min/σ_max of singular values `s` (0 when they are zero, empty or not finite).
fn rcond_of(s: &DVector<f64>) -> f64 {
    let max = s.iter().copied().fold(0.0_f64, f64::max);
    let min = s.iter().copied().fold(f64::INFINITY, f64::min);
    if max > 0.0 && max.is_finite() {
        min / max
    } else {
        0.0
    }
}

/// σ_min/σ_max of `m` (0 when `m` is zero or the SVD fails).
fn rcond(m: &DMatrix<f64>) -> f64 {
    svd(m.clone(), false).map_or(0.0, |d| rcond_of(&d.singular_values))
}

/// The inverse of the `N × N` matrix `a` (LU with partial pivoting); `None` if `a` is
/// not finite or numerically singular (σ_min/σ_max ≤ 1e-12).
pub fn inverse<const N: usize>(a: &[[f64; N]; N]) -> Option<[[f64; N]; N]> {
    if a.iter().flatten().any(|x| !x.is_finite()) {
        return None;
    }
    let m = DMatrix::from_fn(N, N, |i, j| a[i][j]);
    if rcond(&m) <= RCOND_SQUARE {
        return None;
    }
    let inv = m.lu().try_inverse()?;
    let out: [[f64; N]; N] = std::array::from_fn(|i| std::array::from_fn(|j| inv[(i, j)]));
    out.iter().flatten().all(|x| x.is_finite()).then_some(out)
}

/// Solves the symmetric positive semi-definite system `a x = b` (normal equations of a
/// small fit) after symmetric diagonal scaling; `None` if a diagonal entry is not
/// positive or the scaled matrix is numerically singular (σ_min/σ_max ≤ 1e-12).
pub fn solve_normal<const N: usize>(a: [[f64; N]; N], b: [f64; N]) -> Option<[f64; N]> {
    let s: [f64; N] = std::array::from_fn(|i| a[i][i].abs().sqrt());
    if s.iter().any(|x| !(x.is_finite() && *x > 0.0)) || b.iter().any(|x| !x.is_finite()) {
        return None;
    }
    let m = DMatrix::from_fn(N, N, |i, j| a[i][j] / (s[i] * s[j]));
    if rcond(&m) <= RCOND_SQUARE {
        return None;
    }
    let r = DVector::from_fn(N, |i, _| b[i] / s[i]);
    let y = m.lu().solve(&r)?;
    let x: [f64; N] = std::array::from_fn(|i| y[i] / s[i]);
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// The inverse of the symmetric positive definite `n × n` matrix `a` (rows of length n;
/// e.g. the normal matrix JᵀJ of a small nonlinear fit, whose inverse is the parameter
/// covariance up to the residual variance), after symmetric diagonal scaling; `None` if
/// `a` is not square, a diagonal entry is not positive, or the scaled matrix is
/// numerically singular (σ_min/σ_max ≤ 1e-12: the parameters are not identifiable).
pub fn inverse_symmetric(a: &[Vec<f64>]) -> Option<Vec<Vec<f64>>> {
    let n = a.len();
    if n == 0
        || a.iter()
            .any(|r| r.len() != n || r.iter().any(|x| !x.is_finite()))
    {
        return None;
    }
    let s: Vec<f64> = (0..n).map(|i| a[i][i].sqrt()).collect();
    if s.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
        return None;
    }
    let m = DMatrix::from_fn(n, n, |i, j| a[i][j] / (s[i] * s[j]));
    if rcond(&m) <= RCOND_SQUARE {
        return None;
    }
    let inv = m.lu().try_inverse()?;
    let out: Vec<Vec<f64>> = (0..n)
        .map(|i| (0..n).map(|j| inv[(i, j)] / (s[i] * s[j])).collect())
        .collect();
    out.iter().flatten().all(|x| x.is_finite()).then_some(out)
}

/// The covariance σ²·(XᵀX)⁻¹ of the coefficients of a linear (or linearised) least-squares
/// fit whose design matrix X — the Jacobian of a nonlinear one — has the columns `cols`
/// (n rows each, p = `cols.len()`), with σ² = `residual_ss` / max(n − p, 1): the standard
/// errors are the square roots of its diagonal. `None` without columns, with columns of
/// unequal length, or where XᵀX is not invertible ([`inverse_symmetric`]: the
/// coefficients are not identifiable).
pub fn lstsq_covariance(cols: &[&[f64]], residual_ss: f64) -> Option<Vec<Vec<f64>>> {
    let n = cols.first()?.len();
    if cols.iter().any(|c| c.len() != n) {
        return None;
    }
    let p = cols.len();
    let gram: Vec<Vec<f64>> = cols
        .iter()
        .map(|a| {
            cols.iter()
                .map(|b| a.iter().zip(*b).map(|(x, y)| x * y).sum())
                .collect()
        })
        .collect();
    let sigma2 = residual_ss / (n as f64 - p as f64).max(1.0);
    let inv = inverse_symmetric(&gram)?;
    Some(
        inv.into_iter()
            .map(|row| row.into_iter().map(|x| x * sigma2).collect())
            .collect(),
    )
}

/// Least squares `y ≈ X β` over `rows` of `(x, y)` by the SVD of the column-scaled design
/// matrix (not the normal equations, which square its condition number; the one
/// decomposition gives both the conditioning check and the solution). Returns β and the
/// coefficient of determination R² about the mean of y; `None` with no more rows than
/// columns, a zero or non-finite column, or a design matrix whose scaled
/// σ_min/σ_max ≤ 1e-8.
pub fn lstsq(rows: &[(Vec<f64>, f64)]) -> Option<(Vec<f64>, f64)> {
    let p = rows.first()?.0.len();
    let n = rows.len();
    if n <= p || rows.iter().any(|(x, y)| x.len() != p || !y.is_finite()) {
        return None;
    }
    let mut scale = vec![0.0_f64; p];
    for (x, _) in rows {
        for (s, v) in scale.iter_mut().zip(x) {
            *s = s.max(v.abs());
        }
    }
    if scale.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
        return None;
    }
    let x = DMatrix::from_fn(n, p, |i, j| rows[i].0[j] / scale[j]);
    let d = svd(x, true)?;
    if rcond_of(&d.singular_values) <= RCOND_LSTSQ {
        return None;
    }
    let y = DVector::from_fn(n, |i, _| rows[i].1);
    let b = d.solve(&y, 0.0).ok()?;
    let sol: Vec<f64> = (0..p).map(|j| b[j] / scale[j]).collect();
    let my = rows.iter().map(|r| r.1).sum::<f64>() / n as f64;
    let (mut sse, mut sst) = (0.0, 0.0);
    for (xr, yr) in rows {
        let pr: f64 = xr.iter().zip(&sol).map(|(a, b)| a * b).sum();
        sse += (yr - pr) * (yr - pr);
        sst += (yr - my) * (yr - my);
    }
    let r2 = if sst > 0.0 { 1.0 - sse / sst } else { 0.0 };
    sol.iter().all(|v| v.is_finite()).then_some((sol, r2))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn covariance_of_a_hand_computed_design() {
        // X = [[1, 0], [1, 1], [0, 1]]: XᵀX = [[2, 1], [1, 2]], inverse [[2, −1], [−1, 2]]/3;
        // σ² = Σr² / (n − p) = 3 / (3 − 2) = 3, so the covariance is [[2, −1], [−1, 2]].
        let (a, b) = ([1.0, 1.0, 0.0], [0.0, 1.0, 1.0]);
        let c = lstsq_covariance(&[&a, &b], 3.0).unwrap();
        for (got, want) in c.iter().flatten().zip([2.0, -1.0, -1.0, 2.0]) {
            assert!((got - want).abs() < 1e-12, "{c:?}");
        }
        // Collinear columns: not identifiable; unequal lengths and no columns: refused.
        assert!(lstsq_covariance(&[&a, &a], 1.0).is_none());
        assert!(lstsq_covariance(&[&a, &b[..2]], 1.0).is_none());
        assert!(lstsq_covariance(&[], 1.0).is_none());
    }

    #[test]
    fn inverse_of_a_known_matrix() {
        // [[2, 1], [1, 1]]⁻¹ = [[1, −1], [−1, 2]].
        let inv = inverse(&[[2.0, 1.0], [1.0, 1.0]]).unwrap();
        let want = [[1.0, -1.0], [-1.0, 2.0]];
        for i in 0..2 {
            for j in 0..2 {
                assert!((inv[i][j] - want[i][j]).abs() < 1e-14);
            }
        }
        assert!(inverse(&[[1.0, 2.0], [2.0, 4.0]]).is_none());
        assert!(inverse(&[[f64::NAN, 0.0], [0.0, 1.0]]).is_none());
    }

    #[test]
    fn symmetric_inverse_of_a_known_matrix() {
        // [[4, 2], [2, 3]]⁻¹ = [[3, −2], [−2, 4]] / 8, with a scale of 1e6 on the second
        // parameter (the scaling must not change the answer).
        let a = vec![vec![4.0, 2.0e3], vec![2.0e3, 3.0e6]];
        let inv = inverse_symmetric(&a).unwrap();
        let want = [[3.0 / 8.0, -2.0e-3 / 8.0], [-2.0e-3 / 8.0, 4.0e-6 / 8.0]];
        for i in 0..2 {
            for j in 0..2 {
                assert!((inv[i][j] - want[i][j]).abs() <= 1e-12 * want[i][j].abs());
            }
        }
        assert!(inverse_symmetric(&[vec![1.0, 1.0], vec![1.0, 1.0]]).is_none());
        assert!(inverse_symmetric(&[vec![1.0, 0.0]]).is_none());
    }

    #[test]
    fn normal_equations_of_a_line() {
        // Points on y = 3 + 2x at x = 0..4: XᵀX = [[5, 10], [10, 30]], Xᵀy = [35, 90].
        let x = solve_normal([[5.0, 10.0], [10.0, 30.0]], [35.0, 90.0]).unwrap();
        assert!((x[0] - 3.0).abs() < 1e-12 && (x[1] - 2.0).abs() < 1e-12);
        assert!(solve_normal([[1.0, 1.0], [1.0, 1.0]], [1.0, 1.0]).is_none());
    }

    #[test]
    fn lstsq_recovers_a_plane_and_refuses_collinear_columns() {
        // y = 1.5 a − 0.25 b + 4 with a small deterministic residual of zero mean.
        let rows: Vec<(Vec<f64>, f64)> = (0..50)
            .map(|k| {
                let (a, b) = ((k % 7) as f64, (k / 7) as f64 * 1e3);
                let e = if k % 2 == 0 { 1e-3 } else { -1e-3 };
                (vec![a, b, 1.0], 1.5 * a - 0.25 * b + 4.0 + e)
            })
            .collect();
        let (b, r2) = lstsq(&rows).unwrap();
        assert!((b[0] - 1.5).abs() < 1e-3, "{b:?}");
        assert!((b[1] + 0.25).abs() < 1e-6, "{b:?}");
        assert!((b[2] - 4.0).abs() < 1e-2, "{b:?}");
        assert!(r2 > 0.999_999 && r2 <= 1.0);
        let collinear: Vec<(Vec<f64>, f64)> = (0..10)
            .map(|k| (vec![k as f64, 2.0 * k as f64], k as f64))
            .collect();
        assert!(lstsq(&collinear).is_none());
        assert!(lstsq(&rows[..2]).is_none());
    }
}
