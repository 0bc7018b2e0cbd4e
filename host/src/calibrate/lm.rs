//! Levenberg-Marquardt refinement through the `levenberg-marquardt` crate (a port of MINPACK's
//! `lmder`), with a forward-difference Jacobian.
//!
//! The crate is built on nalgebra 0.34 while the workspace uses 0.35; the two only meet here,
//! where parameters and residuals cross as plain slices.

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra_lm::{storage::Owned, DMatrix, DVector, Dyn};

/// A nonlinear least-squares problem: `residuals(x)` of fixed length for `x` of fixed length.
pub trait Residuals {
    /// Number of parameters.
    fn params(&self) -> usize;
    /// Number of residuals.
    fn residuals(&self) -> usize;
    /// Writes the residuals at `x` into `out` (length [`Residuals::residuals`]). Points the
    /// model cannot evaluate should get a large finite penalty rather than NaN.
    fn eval(&self, x: &[f64], out: &mut [f64]);
}

/// What the refinement reached.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// The refined parameters.
    pub x: Vec<f64>,
    /// Sum of squared residuals at `x`.
    pub cost: f64,
    /// Residual evaluations used (Jacobian columns included).
    pub evaluations: usize,
    /// Whether the solver reported convergence (rather than running out of evaluations or
    /// meeting a numerical problem).
    pub converged: bool,
}

struct Adapter<'a, P: Residuals> {
    problem: &'a P,
    x: DVector<f64>,
    /// Relative step of the forward differences.
    rel_step: f64,
    /// Absolute floor of a parameter's step.
    min_step: &'a [f64],
    evaluations: std::cell::Cell<usize>,
}

impl<P: Residuals> Adapter<'_, P> {
    fn eval(&self, x: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; self.problem.residuals()];
        self.problem.eval(x, &mut out);
        self.evaluations.set(self.evaluations.get() + 1);
        out
    }
}

impl<P: Residuals> LeastSquaresProblem<f64, Dyn, Dyn> for Adapter<'_, P> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.x.copy_from(x);
    }

    fn params(&self) -> DVector<f64> {
        self.x.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        let r = self.eval(self.x.as_slice());
        r.iter()
            .all(|v| v.is_finite())
            .then(|| DVector::from_vec(r))
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let n = self.problem.params();
        let m = self.problem.residuals();
        let base = self.eval(self.x.as_slice());
        let mut x = self.x.as_slice().to_vec();
        let mut jac = DMatrix::zeros(m, n);
        for j in 0..n {
            let h = (self.rel_step * x[j].abs()).max(self.min_step[j]);
            let keep = x[j];
            x[j] = keep + h;
            let plus = self.eval(&x);
            x[j] = keep;
            for i in 0..m {
                jac[(i, j)] = (plus[i] - base[i]) / h;
            }
        }
        jac.iter().all(|v| v.is_finite()).then_some(jac)
    }
}

/// Minimises the sum of squared residuals of `problem` from `x0`. `min_step[j]` is the
/// smallest finite-difference step of parameter `j` (its typical scale times ~1e-8).
pub fn minimize<P: Residuals>(problem: &P, x0: &[f64], min_step: &[f64]) -> Outcome {
    debug_assert_eq!(x0.len(), problem.params());
    debug_assert_eq!(min_step.len(), problem.params());
    let adapter = Adapter {
        problem,
        x: DVector::from_column_slice(x0),
        rel_step: 1e-8,
        min_step,
        evaluations: std::cell::Cell::new(0),
    };
    let (done, report) = LevenbergMarquardt::new()
        .with_patience(200)
        .with_ftol(1e-12)
        .with_xtol(1e-12)
        .minimize(adapter);
    let x = done.x.as_slice().to_vec();
    let mut out = vec![0.0; problem.residuals()];
    problem.eval(&x, &mut out);
    let cost = out.iter().map(|v| v * v).sum();
    Outcome {
        x,
        cost,
        evaluations: done.evaluations.get(),
        converged: report.termination.was_successful(),
    }
}

/// Standard errors of the parameters at `x` (a least-squares minimum): the square roots of
/// the diagonal of `s² (JᵀJ)⁻¹` with `s² = cost / (m - n)`, the residual variance. `None`
/// when `JᵀJ` is singular or there are no spare residuals.
pub fn standard_errors<P: Residuals>(problem: &P, x: &[f64], min_step: &[f64]) -> Option<Vec<f64>> {
    let (n, m) = (problem.params(), problem.residuals());
    if m <= n {
        return None;
    }
    let mut base = vec![0.0; m];
    problem.eval(x, &mut base);
    let cost: f64 = base.iter().map(|v| v * v).sum();
    let mut jac = nalgebra::DMatrix::<f64>::zeros(m, n);
    let mut xs = x.to_vec();
    let mut plus = vec![0.0; m];
    for j in 0..n {
        let h = (1e-7 * xs[j].abs()).max(min_step[j] * 10.0);
        let keep = xs[j];
        xs[j] = keep + h;
        problem.eval(&xs, &mut plus);
        xs[j] = keep;
        for i in 0..m {
            jac[(i, j)] = (plus[i] - base[i]) / h;
        }
    }
    // Scale columns for a well-conditioned inverse, then scale back.
    let norms: Vec<f64> = (0..n).map(|j| jac.column(j).norm().max(1e-300)).collect();
    for (j, s) in norms.iter().enumerate() {
        jac.column_mut(j).unscale_mut(*s);
    }
    let inv = (jac.transpose() * &jac).try_inverse()?;
    let s2 = cost / (m - n) as f64;
    let out: Vec<f64> = (0..n)
        .map(|j| (s2 * inv[(j, j)]).max(0.0).sqrt() / norms[j])
        .collect();
    out.iter().all(|v| v.is_finite()).then_some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rosenbrock as a least-squares problem: residuals `10 (y - x²)` and `1 - x`.
    struct Rosenbrock;

    impl Residuals for Rosenbrock {
        fn params(&self) -> usize {
            2
        }
        fn residuals(&self) -> usize {
            2
        }
        fn eval(&self, x: &[f64], out: &mut [f64]) {
            out[0] = 10.0 * (x[1] - x[0] * x[0]);
            out[1] = 1.0 - x[0];
        }
    }

    #[test]
    fn finds_the_rosenbrock_minimum() {
        let o = minimize(&Rosenbrock, &[-1.2, 1.0], &[1e-10, 1e-10]);
        assert!(o.converged);
        assert!(
            (o.x[0] - 1.0).abs() < 1e-6 && (o.x[1] - 1.0).abs() < 1e-6,
            "{o:?}"
        );
    }
}
