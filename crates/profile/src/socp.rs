//! A small second-order-cone programme builder on top of Clarabel.
//!
//! Clarabel solves `min ½xᵀPx + qᵀx` s.t. `h − Gx = s ∈ K` (Goulart & Chen 2024). The
//! builder collects a linear objective, affine equalities, affine inequalities and
//! second-order cones row by row as sparse triplets (no dense matrix is ever formed),
//! tags every row with the constraint it came from ([`RowTag`]) and assembles the CSC
//! matrix once in [`solve_socp`]. Tags let an infeasibility certificate be read back as
//! "which constraint, where".
//!
//! An affine expression is written `(&[(var, coeff)], constant)`, meaning
//! `Σ coeff·x[var] + constant`.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

use super::{ConstraintKind, ProfileError};

/// An affine expression `Σ coeff·x[var] + constant`.
pub type AffineExpr<'a> = (&'a [(usize, f64)], f64);

/// Where a row of the constraint matrix came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RowTag {
    /// The constraint family.
    pub kind: ConstraintKind,
    /// The grid point (or interval) it belongs to, if any.
    pub index: Option<usize>,
}

impl RowTag {
    /// Tag `kind` at grid point / interval `index`.
    pub fn at(kind: ConstraintKind, index: usize) -> Self {
        Self {
            kind,
            index: Some(index),
        }
    }
    /// Tag `kind` without a location.
    pub fn global(kind: ConstraintKind) -> Self {
        Self { kind, index: None }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Cone {
    Zero,
    Nonneg,
    Soc,
}

/// A contiguous block of rows in one cone.
#[derive(Debug, Clone, Copy)]
struct Block {
    cone: Cone,
    dim: usize,
}

/// An SOCP under construction: `min qᵀx` over affine equalities, affine inequalities
/// `e(x) ≤ 0`-type rows and second-order cones `‖(e₁(x), …, e_m(x))‖ ≤ e₀(x)`.
#[derive(Debug, Clone, Default)]
pub struct SocpProblem {
    n_vars: usize,
    q: Vec<f64>,
    // Triplets of G (row, col, value) and the right-hand side h.
    rows: Vec<usize>,
    cols: Vec<usize>,
    vals: Vec<f64>,
    h: Vec<f64>,
    tags: Vec<RowTag>,
    blocks: Vec<Block>,
}

/// Solver settings exposed to callers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveOptions {
    /// Interior-point iteration limit.
    pub max_iter: u32,
    /// Relative duality-gap and feasibility tolerance (Clarabel's `tol_gap_rel`,
    /// `tol_feas`).
    pub tol: f64,
    /// Print Clarabel's iteration log.
    pub verbose: bool,
    /// Clarabel's iterative refinement of each KKT solve (default off: ≈ 40 % of the
    /// solve time on a 500-point profile, no measurable accuracy gain here).
    pub iterative_refinement: bool,
    /// Passes of Clarabel's Ruiz equilibration of the problem data (Clarabel's
    /// default: 10). Default 2: over time-optimal problems of 100–2000 grid points
    /// (`socp_probe`) two passes take as many or fewer interior-point iterations than
    /// ten at every size (500 points: 14 instead of 15; 300: 14 instead of 17), and
    /// the passes themselves cost less.
    pub equilibrate_max_iter: u32,
}

impl Default for SolveOptions {
    fn default() -> Self {
        Self {
            max_iter: 200,
            tol: 1e-8,
            verbose: false,
            iterative_refinement: false,
            equilibrate_max_iter: 2,
        }
    }
}

/// Accuracy class of a returned solution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolveQuality {
    /// Clarabel's `Solved`: all tolerances met.
    Full,
    /// Clarabel's `AlmostSolved`: the reduced tolerances met. Reported, never hidden.
    Reduced,
}

/// Primal solution of an SOCP.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// Primal variables x.
    pub x: Vec<f64>,
    /// Objective value qᵀx.
    pub objective: f64,
    /// Accuracy class.
    pub quality: SolveQuality,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Clarabel's solve time, s.
    pub solve_time_s: f64,
}

impl SocpProblem {
    /// An empty problem.
    pub fn new() -> Self {
        Self::default()
    }

    /// Number of variables.
    pub fn n_vars(&self) -> usize {
        self.n_vars
    }

    /// Number of constraint rows.
    pub fn n_rows(&self) -> usize {
        self.h.len()
    }

    /// Number of nonzeros of the constraint matrix G (before duplicates are summed).
    pub fn n_nonzeros(&self) -> usize {
        self.vals.len()
    }

    /// Number of cones handed to Clarabel (consecutive zero / nonnegative rows form one).
    pub fn n_cones(&self) -> usize {
        self.blocks.len()
    }

    /// The triplets (rows, columns, values) of G, where each row reads `s = h − Gx`.
    pub fn triplets(&self) -> (&[usize], &[usize], &[f64]) {
        (&self.rows, &self.cols, &self.vals)
    }

    /// The cones in row order: `(is_second_order, dimension)`.
    pub fn cone_dims(&self) -> Vec<(bool, usize)> {
        self.blocks
            .iter()
            .map(|b| (b.cone == Cone::Soc, b.dim))
            .collect()
    }

    /// Number of second-order cones.
    pub fn n_soc(&self) -> usize {
        self.blocks.iter().filter(|b| b.cone == Cone::Soc).count()
    }

    /// Adds `n` variables; returns the index of the first.
    pub fn add_vars(&mut self, n: usize) -> usize {
        let first = self.n_vars;
        self.n_vars += n;
        self.q.resize(self.n_vars, 0.0);
        first
    }

    /// Adds `coeff·x[var]` to the (minimized) linear objective.
    pub fn add_objective(&mut self, var: usize, coeff: f64) {
        if let Some(qi) = self.q.get_mut(var) {
            *qi += coeff;
        }
    }

    /// The linear objective vector q.
    pub fn objective(&self) -> &[f64] {
        &self.q
    }

    /// Records the cone of the last `dim` rows; consecutive zero / nonnegative rows
    /// are merged into one cone (fewer cone objects in Clarabel).
    fn push_block(&mut self, cone: Cone, dim: usize, tag: RowTag) {
        self.tags.extend(std::iter::repeat_n(tag, dim));
        if let Some(last) = self.blocks.last_mut() {
            if cone != Cone::Soc && last.cone == cone {
                last.dim += dim;
                return;
            }
        }
        self.blocks.push(Block { cone, dim });
    }

    /// Pushes the row `s = h − Gx` with `G = −terms`, `h = constant`, i.e. `s = e(x)`.
    fn push_row_expr(&mut self, expr: AffineExpr<'_>) {
        let r = self.h.len();
        for &(j, c) in expr.0 {
            if c != 0.0 {
                self.rows.push(r);
                self.cols.push(j);
                self.vals.push(-c);
            }
        }
        self.h.push(expr.1);
    }

    /// `e(x) = 0`.
    pub fn add_eq(&mut self, expr: AffineExpr<'_>, tag: RowTag) {
        self.push_row_expr(expr);
        self.push_block(Cone::Zero, 1, tag);
    }

    /// `e(x) ≥ 0`.
    pub fn add_nonneg(&mut self, expr: AffineExpr<'_>, tag: RowTag) {
        self.push_row_expr(expr);
        self.push_block(Cone::Nonneg, 1, tag);
    }

    /// `Σ coeff·x[var] ≤ rhs`.
    pub fn add_le(&mut self, terms: &[(usize, f64)], rhs: f64, tag: RowTag) {
        let r = self.h.len();
        for &(j, c) in terms {
            if c != 0.0 {
                self.rows.push(r);
                self.cols.push(j);
                self.vals.push(c);
            }
        }
        self.h.push(rhs);
        self.push_block(Cone::Nonneg, 1, tag);
    }

    /// Second-order cone `‖(e₁(x), …, e_m(x))‖₂ ≤ e₀(x)`; `exprs = [e₀, e₁, …, e_m]`.
    pub fn add_soc(&mut self, exprs: &[AffineExpr<'_>], tag: RowTag) {
        for e in exprs {
            self.push_row_expr(*e);
        }
        self.push_block(Cone::Soc, exprs.len(), tag);
    }

    /// Trust region `|x[first + k] − center[k]| ≤ radius` for every k (two linear rows
    /// each), tagged [`ConstraintKind::TrustRegion`].
    pub fn add_trust_region(&mut self, first: usize, center: &[f64], radius: f64) {
        for (k, &c) in center.iter().enumerate() {
            let tag = RowTag::at(ConstraintKind::TrustRegion, k);
            self.add_le(&[(first + k, 1.0)], c + radius, tag);
            self.add_le(&[(first + k, -1.0)], radius - c, tag);
        }
    }

    /// The tag of every row.
    pub fn row_tags(&self) -> &[RowTag] {
        &self.tags
    }
}

/// Assembles `problem` into CSC form and solves it with Clarabel.
///
/// Errors: [`ProfileError::Infeasible`] on a primal-infeasibility certificate (the
/// constraint family carrying most of the certificate's weight is named, see
/// `diagnose`: row weights `|z_i|·‖G_i‖` per family), [`ProfileError::Unbounded`] on a dual-infeasibility certificate, and
/// [`ProfileError::SolverFailure`] with Clarabel's status otherwise. `AlmostSolved` is
/// returned as a solution with [`SolveQuality::Reduced`].
pub fn solve_socp(problem: &SocpProblem, options: &SolveOptions) -> Result<Solution, ProfileError> {
    let n = problem.n_vars;
    let m = problem.h.len();
    if n == 0 || m == 0 {
        return Err(ProfileError::InvalidParams(
            "empty SOCP: no variables or no constraints".into(),
        ));
    }
    let g = assemble_csc(m, n, &problem.rows, &problem.cols, &problem.vals);
    let p = CscMatrix::zeros((n, n));
    let cones: Vec<SupportedConeT<f64>> = problem
        .blocks
        .iter()
        .map(|b| match b.cone {
            Cone::Zero => SupportedConeT::ZeroConeT(b.dim),
            Cone::Nonneg => SupportedConeT::NonnegativeConeT(b.dim),
            Cone::Soc => SupportedConeT::SecondOrderConeT(b.dim),
        })
        .collect();
    let mut settings = DefaultSettings::<f64> {
        max_iter: options.max_iter,
        tol_gap_rel: options.tol,
        tol_gap_abs: options.tol,
        tol_feas: options.tol,
        verbose: options.verbose,
        presolve_enable: false,
        equilibrate_max_iter: options.equilibrate_max_iter,
        ..DefaultSettings::default()
    };
    // Iterative refinement of every KKT solve roughly doubles the cost of an
    // interior-point iteration on these banded programmes and changes no digit of the
    // closed-form tests (trapezoid, √(g r tan θ)); off unless asked for.
    settings.iterative_refinement_enable = options.iterative_refinement;
    let mut solver =
        DefaultSolver::new(&p, &problem.q, &g, &problem.h, &cones, settings).map_err(|e| {
            ProfileError::SolverFailure {
                status: format!("setup: {e}"),
            }
        })?;
    solver.solve();
    if options.verbose {
        if let Some(t) = &solver.timers {
            t.print();
        }
    }
    let sol = &solver.solution;
    let quality = match sol.status {
        SolverStatus::Solved => SolveQuality::Full,
        SolverStatus::AlmostSolved => SolveQuality::Reduced,
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            let (kind, index, detail) = diagnose(problem, &g, &sol.z);
            return Err(ProfileError::Infeasible {
                constraint: kind,
                index,
                detail,
            });
        }
        SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => {
            return Err(ProfileError::Unbounded);
        }
        other => {
            return Err(ProfileError::SolverFailure {
                status: format!("{other:?}"),
            })
        }
    };
    Ok(Solution {
        x: sol.x.clone(),
        objective: sol.obj_val,
        quality,
        iterations: sol.iterations,
        solve_time_s: sol.solve_time,
    })
}

/// The `m × n` CSC matrix of the triplets, duplicate entries summed (as
/// `CscMatrix::new_from_triplets`, without its comparison sort). Rows are pushed in increasing order,
/// so a stable counting sort by column leaves every column sorted by row and puts
/// duplicates next to each other: O(nnz + n), no comparison sort.
fn assemble_csc(
    m: usize,
    n: usize,
    rows: &[usize],
    cols: &[usize],
    vals: &[f64],
) -> CscMatrix<f64> {
    let mut colptr = vec![0usize; n + 1];
    for &c in cols {
        colptr[c + 1] += 1;
    }
    for j in 0..n {
        colptr[j + 1] += colptr[j];
    }
    let nnz = vals.len();
    let mut next = colptr.clone();
    let mut rowval = vec![0usize; nnz];
    let mut nzval = vec![0.0; nnz];
    for ((&r, &c), &v) in rows.iter().zip(cols).zip(vals) {
        let at = next[c];
        rowval[at] = r;
        nzval[at] = v;
        next[c] += 1;
    }
    // Sum duplicates (adjacent within a column) and compact.
    let mut out = 0;
    let mut start = 0;
    for j in 0..n {
        let end = colptr[j + 1];
        let col_start = out;
        for i in start..end {
            if out > col_start && rowval[out - 1] == rowval[i] {
                nzval[out - 1] += nzval[i];
            } else {
                rowval[out] = rowval[i];
                nzval[out] = nzval[i];
                out += 1;
            }
        }
        start = end;
        colptr[j + 1] = out;
    }
    rowval.truncate(out);
    nzval.truncate(out);
    CscMatrix::new(m, n, colptr, rowval, nzval)
}

/// Reads a primal-infeasibility certificate `z` (`Gᵀz = 0`, `hᵀz < 0`, `z ∈ K*`):
/// every row's weight is `|z_i|·‖G_i‖` (invariant to row scaling), summed per
/// constraint family and location. Families a caller chose ([`ConstraintKind::Deadline`],
/// [`ConstraintKind::BoundarySpeed`]) are named first if they carry at least 0.1 % of
/// the largest weight; otherwise the heaviest physical limit is named. Structural rows
/// (dynamics, time epigraph) are always in the certificate and never named. Returns the
/// family, its heaviest location and a short list of the families involved.
fn diagnose(
    problem: &SocpProblem,
    g: &CscMatrix<f64>,
    z: &[f64],
) -> (ConstraintKind, Option<usize>, String) {
    let m = problem.h.len();
    let mut row_norm2 = vec![0.0; m];
    for (&r, &v) in g.rowval.iter().zip(&g.nzval) {
        row_norm2[r] += v * v;
    }
    let tags = problem.row_tags();

    let weight = |i: usize| z.get(i).copied().unwrap_or(0.0).abs() * row_norm2[i].sqrt();
    // Per (kind): total weight and the heaviest location.
    let mut per_kind: Vec<(ConstraintKind, f64, Option<usize>, f64)> = Vec::new();
    for (i, tag) in tags.iter().enumerate() {
        let w = weight(i);
        match per_kind.iter_mut().find(|e| e.0 == tag.kind) {
            Some(e) => {
                e.1 += w;
                if w > e.3 {
                    e.2 = tag.index;
                    e.3 = w;
                }
            }
            None => per_kind.push((tag.kind, w, tag.index, w)),
        }
    }
    per_kind.retain(|e| !e.0.is_structural());
    per_kind.sort_by(|a, b| b.1.total_cmp(&a.1));
    let max_w = per_kind.first().map_or(0.0, |e| e.1);
    let detail = per_kind
        .iter()
        .filter(|e| e.1 > 1e-6 * max_w)
        .take(4)
        .map(|e| format!("{} ({:.1}%)", e.0, 100.0 * e.1 / max_w.max(1e-300)))
        .collect::<Vec<_>>()
        .join(", ");
    let detail = format!("constraints in the infeasibility certificate: {detail}");
    let requested = per_kind
        .iter()
        .find(|e| e.0.is_requested() && e.1 >= 1e-3 * max_w);
    match requested.or(per_kind.first()) {
        Some(e) => (e.0, e.2, detail),
        None => (ConstraintKind::Unknown, None, detail),
    }
}
