//! Reading the matrices of a linear error off the error itself, as the law tests compare the
//! protocol's equilibria with the paper's closed forms.

use nalgebra::{DMatrix, Vector2};

/// `len` positions, all zero except a unit x component at `at`.
fn unit_input(len: usize, at: Option<usize>) -> Vec<Vector2<f64>> {
    (0..len)
        .map(|j| {
            if Some(j) == at {
                Vector2::x()
            } else {
                Vector2::zeros()
            }
        })
        .collect()
}

/// The blocks (A, B) of an error that is linear in two stacks of positions, e = A x + B y with
/// x of `n` and y of `m` entries (each position's x component alike): one unit input at a time,
/// `error(x, y)` giving the n errors.
pub fn linear_blocks(
    n: usize,
    m: usize,
    error: impl Fn(&[Vector2<f64>], &[Vector2<f64>]) -> Vec<Vector2<f64>>,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let mut a = DMatrix::zeros(n, n);
    let mut b = DMatrix::zeros(n, m);
    for j in 0..n {
        let e = error(&unit_input(n, Some(j)), &unit_input(m, None));
        a.column_mut(j)
            .iter_mut()
            .zip(&e)
            .for_each(|(a, e)| *a = e.x);
    }
    for k in 0..m {
        let e = error(&unit_input(n, None), &unit_input(m, Some(k)));
        b.column_mut(k)
            .iter_mut()
            .zip(&e)
            .for_each(|(b, e)| *b = e.x);
    }
    (a, b)
}
