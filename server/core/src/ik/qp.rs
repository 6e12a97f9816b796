//! The SQP subproblem as one Clarabel QP whose sparsity never changes.
//!
//! Variables `x = [Δθ (n); s (6)]`, with `s ≥ 0` elastic slacks on the task
//! constraints so that every subproblem is feasible: an unreachable target
//! yields the closest reachable configuration plus a positive slack that says
//! by how much, instead of a solver failure.
//!
//! ```text
//! min  ½ΔθᵀPΔθ + gᵀΔθ + ρ·Σs
//!  J Δθ − s ≤ e + ε        (6 rows)   task, upper side
//! −J Δθ − s ≤ ε − e        (6 rows)   task, lower side
//!       −s ≤ 0             (6 rows)
//!       Δθ ≤ hi            (n rows)   joint, trust-region and velocity box
//!      −Δθ ≤ −lo           (n rows)
//! ```
//!
//! Hot start: an interior-point method cannot be warm-started, yet along a
//! 120 Hz trajectory consecutive subproblems almost always share their active
//! set. So before calling Clarabel we solve the equality-constrained QP of the
//! previous active set (a 6×6 dense system) and *verify* it against every KKT
//! condition of the full problem: primal feasibility of all rows, non-negative
//! multipliers, and multipliers below the slack penalty (so `s = 0` is
//! optimal). A verified point is the unique optimum of this strictly convex
//! QP, identical to what Clarabel would return up to its own tolerance; when
//! verification fails, Clarabel solves the problem and its active set seeds
//! the next call.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::{DMatrix, DVector, Matrix6xX, Vector6};

/// Non-zeros per joint column of A: 6 (upper) + 6 (lower) + 2 (box).
const NNZ_PER_JOINT: usize = 14;
/// Feasibility slack allowed when verifying a hot-start point, relative to ε.
const VERIFY_FEASIBILITY: f64 = 1e-6;

/// Which QP solved a subproblem.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum QpPath {
    HotStart,
    Clarabel,
}

pub(crate) struct TaskQp {
    n: usize,
    solver: Option<DefaultSolver<f64>>,
    p_diag: Vec<f64>,
    a_values: Vec<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
    slack_penalty: f64,
    hot_start: bool,
    /// Active rows of the last solution (task rows 0..12, box rows 18..).
    active: Vec<usize>,
    delta: Vec<f64>,
}

pub(crate) struct QpStep<'a> {
    pub delta: &'a [f64],
    /// Largest slack: by how much the linearised task constraints could not be met.
    pub max_slack: f64,
    pub path: QpPath,
}

impl TaskQp {
    pub fn new(weights: &[f64], slack_penalty: f64, hot_start: bool) -> TaskQp {
        let n = weights.len();
        TaskQp {
            n,
            solver: None,
            p_diag: weights.iter().map(|w| 2.0 * w).collect(),
            a_values: vec![0.0; NNZ_PER_JOINT * n + 18],
            q: vec![0.0; n + 6],
            b: vec![0.0; 18 + 2 * n],
            slack_penalty,
            hot_start,
            active: Vec::new(),
            delta: vec![0.0; n],
        }
    }

    fn rows(&self) -> usize {
        18 + 2 * self.n
    }

    fn build(&self) -> DefaultSolver<f64> {
        let n = self.n;
        // P: diagonal on the joint block only (slacks are penalised linearly).
        let mut p_colptr: Vec<usize> = (0..n).collect();
        p_colptr.extend(std::iter::repeat_n(n, 7));
        let p = CscMatrix::new(n + 6, n + 6, p_colptr, (0..n).collect(), self.p_diag.clone());

        let mut colptr = Vec::with_capacity(n + 7);
        let mut rows = Vec::with_capacity(self.a_values.len());
        for k in 0..n {
            colptr.push(rows.len());
            rows.extend(0..12);
            rows.push(18 + k);
            rows.push(18 + n + k);
        }
        for i in 0..6 {
            colptr.push(rows.len());
            rows.extend([i, 6 + i, 12 + i]);
        }
        colptr.push(rows.len());
        let a = CscMatrix::new(self.rows(), n + 6, colptr, rows, self.a_values.clone());

        let settings = DefaultSettings::<f64> {
            verbose: false,
            presolve_enable: false,
            input_sparse_dropzeros: false,
            max_iter: 100,
            ..DefaultSettings::default()
        };
        let cones = [SupportedConeT::NonnegativeConeT(self.rows())];
        DefaultSolver::new(&p, &self.q, &a, &self.b, &cones, settings)
            .expect("the IK QP has consistent dimensions by construction")
    }

    /// Solves the subproblem at the current iterate. `gradient` is the cost's
    /// gradient in Δθ, `error` the pose error `X_des − f(θ)`, `[lo, hi]` the box on Δθ.
    pub fn solve(
        &mut self,
        jacobian: &Matrix6xX<f64>,
        error: &Vector6<f64>,
        tolerance: f64,
        gradient: &[f64],
        lo: &[f64],
        hi: &[f64],
    ) -> Result<QpStep<'_>, SolverStatus> {
        if self.hot_start && !self.active.is_empty() && self.try_hot_start(jacobian, error, tolerance, gradient, lo, hi)
        {
            return Ok(QpStep {
                delta: &self.delta,
                max_slack: 0.0,
                path: QpPath::HotStart,
            });
        }
        let n = self.n;
        for k in 0..n {
            let base = k * NNZ_PER_JOINT;
            for r in 0..6 {
                self.a_values[base + r] = jacobian[(r, k)];
                self.a_values[base + 6 + r] = -jacobian[(r, k)];
            }
            self.a_values[base + 12] = 1.0;
            self.a_values[base + 13] = -1.0;
        }
        let tail = NNZ_PER_JOINT * n;
        self.a_values[tail..].fill(-1.0);
        for r in 0..6 {
            self.b[r] = error[r] + tolerance;
            self.b[6 + r] = tolerance - error[r];
            self.b[12 + r] = 0.0;
        }
        for k in 0..n {
            self.b[18 + k] = hi[k];
            self.b[18 + n + k] = -lo[k];
        }
        self.q[..n].copy_from_slice(gradient);
        self.q[n..].fill(self.slack_penalty);

        match &mut self.solver {
            None => self.solver = Some(self.build()),
            Some(s) => {
                s.update_A(&self.a_values)
                    .expect("sparsity is fixed and presolve is off");
                s.update_b(&self.b).expect("sparsity is fixed and presolve is off");
                s.update_q(&self.q).expect("sparsity is fixed and presolve is off");
            }
        }
        let solver = self.solver.as_mut().expect("built above");
        solver.solve();
        match solver.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                let x = &solver.solution.x;
                let z = &solver.solution.z;
                let max_slack = x[n..].iter().fold(0.0_f64, |m, &v| m.max(v));
                self.delta.copy_from_slice(&x[..n]);
                self.active.clear();
                if max_slack <= 1e-3 * tolerance {
                    let z_max = z.iter().fold(0.0_f64, |m, &v| m.max(v));
                    let threshold = 1e-7 * (1.0 + z_max);
                    self.active
                        .extend((0..12).chain(18..18 + 2 * n).filter(|&r| z[r] > threshold));
                }
                Ok(QpStep {
                    delta: &self.delta,
                    max_slack,
                    path: QpPath::Clarabel,
                })
            }
            other => {
                self.active.clear();
                Err(other)
            }
        }
    }

    /// Solves the QP restricted to the remembered active set and returns
    /// whether the point satisfies every KKT condition of the full QP.
    fn try_hot_start(
        &mut self,
        jacobian: &Matrix6xX<f64>,
        error: &Vector6<f64>,
        tolerance: f64,
        gradient: &[f64],
        lo: &[f64],
        hi: &[f64],
    ) -> bool {
        let n = self.n;
        // Box rows fix their joint at a bound; task rows stay as equalities.
        let mut fixed = vec![None; n];
        let mut task: Vec<(usize, f64, f64)> = Vec::with_capacity(6); // (component, sign, rhs)
        for &r in &self.active {
            if r < 6 {
                task.push((r, 1.0, error[r] + tolerance));
            } else if r < 12 {
                task.push((r - 6, -1.0, tolerance - error[r - 6]));
            } else if r < 18 + n {
                fixed[r - 18] = Some(hi[r - 18]);
            } else {
                fixed[r - 18 - n] = Some(lo[r - 18 - n]);
            }
        }
        // Δ_free = -P⁻¹(g + Σ σ_t J_tᵀ λ_t); M λ = -(c + σ J P⁻¹ g) over free joints.
        let m = task.len();
        let mut mat = DMatrix::<f64>::zeros(m, m);
        let mut rhs = DVector::<f64>::zeros(m);
        for (a, &(ca, sa, ba)) in task.iter().enumerate() {
            let mut c = ba;
            let mut jpg = 0.0;
            for k in 0..n {
                match fixed[k] {
                    Some(v) => c -= sa * jacobian[(ca, k)] * v,
                    None => jpg += jacobian[(ca, k)] * gradient[k] / self.p_diag[k],
                }
            }
            rhs[a] = -(c + sa * jpg);
            for (b, &(cb, sb, _)) in task.iter().enumerate() {
                let mut dot = 0.0;
                for k in 0..n {
                    if fixed[k].is_none() {
                        dot += jacobian[(ca, k)] * jacobian[(cb, k)] / self.p_diag[k];
                    }
                }
                mat[(a, b)] = sa * sb * dot;
            }
        }
        let Some(chol) = mat.cholesky() else {
            return false;
        };
        let lambda = chol.solve(&rhs);
        if lambda.iter().any(|&l| l < 0.0) {
            return false;
        }
        let mut lambda_per_component = [0.0; 6];
        for (t, &(c, _, _)) in task.iter().enumerate() {
            lambda_per_component[c] += lambda[t];
        }
        if lambda_per_component.iter().any(|&l| l > self.slack_penalty) {
            return false;
        }
        let feas = VERIFY_FEASIBILITY * tolerance;
        for k in 0..n {
            // ∂L/∂Δ_k without the box multiplier.
            let mut grad = gradient[k];
            let mut jl = 0.0;
            for (t, &(c, s, _)) in task.iter().enumerate() {
                jl += s * jacobian[(c, k)] * lambda[t];
            }
            grad += jl;
            let d = match fixed[k] {
                Some(v) => {
                    let g = grad + self.p_diag[k] * v;
                    // At the upper bound the multiplier is -g ≥ 0, at the lower bound g ≥ 0.
                    let at_upper = v == hi[k];
                    if (at_upper && g > 0.0) || (!at_upper && g < 0.0) {
                        return false;
                    }
                    v
                }
                None => -grad / self.p_diag[k],
            };
            if d > hi[k] + feas || d < lo[k] - feas {
                return false;
            }
            self.delta[k] = d.clamp(lo[k], hi[k]);
        }
        for r in 0..6 {
            let jd: f64 = (0..n).map(|k| jacobian[(r, k)] * self.delta[k]).sum();
            let residual = error[r] - jd;
            if residual.abs() > tolerance + feas {
                return false;
            }
        }
        true
    }
}
