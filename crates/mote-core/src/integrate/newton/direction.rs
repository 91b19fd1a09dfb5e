//! Newton's direction: assemble the Newton matrix, factorise it (the full one, or where it is
//! indefinite the projected one), and solve.

use std::time::Instant;

use crate::error::{ForceFault, StepError};
use crate::forces::{JacobianBlock, jacobian, spring};
use crate::integrate::forces::force_failure;
use crate::linsolve::{BlockMatrix, NONE, STALLED};
use crate::math::{Mat3, Real, Vec3, outer};
use crate::scene::Scene;
use crate::stats::StepStats;

use super::newton_cg::truncated_cg;
use super::{Hessian, LinearSolver, NewtonSolver, StepProblem};

/// How a system is solved with the sparse Cholesky's factor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Solve {
    /// To the factor's full accuracy (refined where the factor is in single precision).
    Exact,
    /// As a preconditioner whose accuracy is checked: one refinement where the factor is in
    /// single precision, to a quarter of the solution.
    Checked,
    /// One application of the factor's inverse: for a preconditioner, or an iteration that
    /// corrects its own residual.
    Preconditioner,
}

/// The conjugate gradients taking over from a Cholesky factor whose fill is dense (see
/// [`LinearSolver::Cholesky`]): relative tolerance and iteration cap.
const DENSE_FILL_CG: (Real, usize) = (1e-8, 1000);

/// The conjugate gradients of an error measurement on a held factor
/// ([`NewtonSolver::error_on_held_factor`]): relative tolerance in the factor's norm, and the
/// iteration cap past which a new factor is the cheaper measurement. A factor that still
/// models the matrix reaches 1e-1 in one or two iterations.
const HELD_CG: (Real, usize) = (1e-1, 4);

impl NewtonSolver {
    /// Assembles the full matrix `H` at the current iterate and factorises it, or, where it
    /// is not positive definite (or [`Hessian::Projected`] asks), the projected one; leaves
    /// `gradient = -r` and the solution of the factorised system for it in `rhs`.
    pub(super) fn direction(
        &mut self,
        p: &StepProblem<'_>,
        stats: &mut StepStats,
    ) -> Result<(), StepError> {
        let (scene, h) = (p.scene, p.h);
        if scene.force_count() > 0 {
            self.user_jacobian(p)?;
        }
        self.set_gradient(p);
        self.assemble(scene, h, false, stats);
        self.projected = false;
        if self.options.hessian != Hessian::Projected {
            // A compressed spring can make a particle's own block indefinite, and then the
            // sparse factorisation would fail: it is not tried (the same result, without
            // the failed attempt's time).
            if self.cholesky.is_some() && self.full.has_indefinite_diagonal() {
                self.forget_factor();
            } else {
                self.rhs.copy_from_slice(&self.gradient);
                if self.solve_linear(false, self.direction_solve(false), stats) {
                    self.newton_step.copy_from_slice(&self.rhs);
                    return Ok(());
                }
            }
            stats.projection_fallbacks += 1;
        }
        self.projected = true;
        self.assemble(scene, h, true, stats);
        self.rhs.copy_from_slice(&self.gradient);
        if self.solve_linear(true, self.direction_solve(true), stats) {
            self.newton_step.copy_from_slice(&self.rhs);
            return Ok(());
        }
        // The projected matrix is positive definite but for the user forces' Jacobians: one
        // of them, or the scene's own conditioning beyond double precision.
        match self.indefinite_force(p, stats) {
            Some(force) => Err(force_failure(
                p.step,
                (force, Box::new(ForceFault::IndefiniteJacobian)),
            )),
            None => Err(StepError::SingularNewtonMatrix { step: p.step }),
        }
    }

    /// The user force whose Jacobian alone makes the projected matrix indefinite (the first
    /// with a Jacobian if only their sum does); `None` where the matrix without any user
    /// force's Jacobian does not factorise either.
    fn indefinite_force(&mut self, p: &StepProblem<'_>, stats: &mut StepStats) -> Option<usize> {
        let (y, t) = (&self.y, &self.tension);
        assemble(&mut self.blocks, p.scene, y, t, &[], p.h, true);
        stats.jacobian_assemblies += 1;
        if !self.solve_linear(true, Solve::Preconditioner, stats) {
            return None;
        }
        let mut first = None;
        for force in 0..self.jacobian_ranges.len() {
            let range = self.jacobian_ranges[force].clone();
            if range.is_empty() {
                continue;
            }
            first.get_or_insert(force);
            let (y, t, jacobian) = (&self.y, &self.tension, &self.jacobian[range]);
            assemble(&mut self.blocks, p.scene, y, t, jacobian, p.h, true);
            stats.jacobian_assemblies += 1;
            if !self.solve_linear(true, Solve::Preconditioner, stats) {
                return Some(force);
            }
        }
        Some(first.unwrap_or(0))
    }

    /// Assembles the projected matrix at the tensions the current lengths give, kept in
    /// `predicted` (the next iteration predicts anew: the iteration's own tensions stay as
    /// they are if it goes on).
    pub(super) fn assemble_at_lengths(&mut self, p: &StepProblem<'_>, stats: &mut StepStats) {
        for (t, link) in self.predicted.iter_mut().zip(p.scene.links()) {
            *t = spring::tension(link, (self.y[link.a()] - self.y[link.b()]).norm());
        }
        let started = Instant::now();
        let (y, exact, jacobian) = (&self.y, &self.predicted, &self.jacobian);
        assemble(&mut self.blocks, p.scene, y, exact, jacobian, p.h, true);
        stats.jacobian_assemblies += 1;
        stats.assembly_time += started.elapsed();
    }

    /// The position error the current iterate leaves \[m\]: `dt |dw|_inf` for the correction
    /// `dw` of the projected system at the tensions the lengths give (see
    /// [`StepStats::error_estimate`]); infinite if that matrix is not positive definite (only
    /// an indefinite user-force Jacobian makes it so).
    pub(super) fn error_estimate(
        &mut self,
        p: &StepProblem<'_>,
        stats: &mut StepStats,
    ) -> Result<Real, StepError> {
        stats.error_estimates += 1;
        if p.scene.force_count() > 0 {
            self.user_jacobian(p)?;
        }
        self.set_gradient(p);
        self.assemble_at_lengths(p, stats);
        self.rhs.copy_from_slice(&self.gradient);
        if !self.solve_linear(true, Solve::Exact, stats) {
            return Ok(Real::INFINITY);
        }
        if p.scene.force_count() == 0 && self.cholesky.is_some() {
            self.measured = Some(p.h);
            self.held = Some(p.h);
        }
        Ok(p.dt * self.correction_norm())
    }

    /// [`Self::error_estimate`] without a factorisation, for [`NewtonOptions::reuse_factor`]
    /// (super::NewtonOptions): the correction of this iterate's projected system (at the
    /// tensions of the lengths) by conjugate gradients preconditioned by the held factor,
    /// where the factor is a measurement's for this `h` and the iteration reaches
    /// [`HELD_CG`]'s tolerance. The error is taken as `dt |x| + dt |z|` (the iterate and its
    /// preconditioned residual, the correction still to come) in the largest component, so
    /// the unfinished part counts in full. `None` where it does not apply or converge: then
    /// the caller measures with a new factor.
    pub(super) fn error_on_held_factor(
        &mut self,
        p: &StepProblem<'_>,
        stats: &mut StepStats,
    ) -> Option<Real> {
        let reusing = self.options.reuse_factor && !self.reuse_paused;
        if !reusing || self.held != Some(p.h) || p.scene.force_count() > 0 {
            return None;
        }
        self.set_gradient(p);
        self.assemble_at_lengths(p, stats);
        let cholesky = self.cholesky.as_mut()?;
        let started = Instant::now();
        self.newton_step.copy_from_slice(&self.gradient);
        cholesky.precondition_in_place(&mut self.newton_step);
        let blocks = &self.blocks;
        let (iterations, converged) = truncated_cg(
            |p, q| blocks.mul(p, q),
            |z| cholesky.precondition_in_place(z),
            &self.gradient,
            &self.newton_step,
            &mut self.rhs,
            &mut self.pcg,
            HELD_CG,
        );
        stats.solve_time += started.elapsed();
        stats.linear_iterations += iterations;
        if !converged {
            return None;
        }
        for (x, z) in self.rhs.iter_mut().zip(&self.pcg[1]) {
            *x = x.abs() + z.abs();
        }
        stats.error_estimates += 1;
        Some(p.dt * self.correction_norm())
    }

    /// The error filter of the ESDIRK methods (Hosea and Shampine 1996): an embedded
    /// estimate `(ex, ev)` of positions and velocities replaced by `(I - h J)^-1` of it, with
    /// `J` the Jacobian of `(x, v)' = (v, f/m)` at the last solve's solution (problem `p`):
    /// `(M - h df/dv - h^2 df/dx) ev' = M ev + h (df/dx) ex`, `ex' = ex + h ev'`. The matrix
    /// is the projected one at the tensions of the lengths (one assembly, factorisation and
    /// solve, unless the solve's own last factorisation serves); `df/dx ex` takes the
    /// springs' exact stiffness and the user forces' blocks.
    /// Stiff components of the estimate, which the L-stable method damps and the raw
    /// estimate magnifies by `h |lambda|`, are scaled down by it. Returns false, leaving the
    /// estimate as it was, where the matrix is not positive definite.
    pub(crate) fn filter_error(
        &mut self,
        p: &StepProblem<'_>,
        ex: &mut [Vec3],
        ev: &mut [Vec3],
        stats: &mut StepStats,
    ) -> Result<bool, StepError> {
        self.check_solver(p)?;
        if p.scene.force_count() > 0 {
            self.user_jacobian(p)?;
        }
        // The solve's last factorisation, where it made one (the stopping rule's, at the
        // solution, or the last iteration's): the filter needs no fresher matrix.
        let reuse = self.factored && self.cholesky.is_some();
        if !reuse {
            self.assemble_at_lengths(p, stats);
        }
        // `-df/dx ex` into the scratch `w_trial`.
        let stiff = &mut self.w_trial;
        stiff.fill(Vec3::zeros());
        for link in p.scene.links() {
            let (a, b) = (link.a(), link.b());
            if let Some(e) = spring::eval(link, &self.y[a], &self.y[b]) {
                let d = spring::stiffness(link, &e.u, e.len, false) * (ex[a] - ex[b]);
                stiff[a] += d;
                stiff[b] -= d;
            }
        }
        for jb in &self.jacobian {
            stiff[jb.i] -= jb.dfdx * ex[jb.j];
        }
        let masses = p.scene.masses();
        for (k, &i) in self.blocks.free_particles.iter().enumerate() {
            let r = ev[i] * masses[i] - stiff[i] * p.h;
            self.rhs[3 * k..3 * k + 3].copy_from_slice(&[r.x, r.y, r.z]);
        }
        if reuse {
            if !self.solve_factored(Solve::Exact, stats) {
                return Ok(false);
            }
        } else if !self.solve_linear(true, Solve::Exact, stats) {
            return Ok(false);
        }
        for (k, &i) in self.blocks.free_particles.iter().enumerate() {
            let e = Vec3::new(self.rhs[3 * k], self.rhs[3 * k + 1], self.rhs[3 * k + 2]);
            ev[i] = e;
            ex[i] += e * p.h;
        }
        Ok(true)
    }

    /// `gradient = -r` at the current iterate.
    pub(super) fn set_gradient(&mut self, p: &StepProblem<'_>) {
        for (k, &i) in self.blocks.free_particles.iter().enumerate() {
            let r = self.residual(p, i);
            self.gradient[3 * k..3 * k + 3].copy_from_slice(&[-r.x, -r.y, -r.z]);
        }
    }

    /// The user forces' Jacobian blocks at the current iterate, analytic where a force has
    /// one, forward differences otherwise.
    pub(super) fn user_jacobian(&mut self, p: &StepProblem<'_>) -> Result<(), StepError> {
        self.jacobian.clear();
        self.jacobian_ranges.clear();
        for (index, force) in p.scene.forces().iter().enumerate() {
            let fd = &mut self.differences;
            let start = self.jacobian.len();
            jacobian::add_jacobian(&**force, p.t, &self.y, &self.w, fd, &mut self.jacobian)
                .map_err(|e| force_failure(p.step, (index, e)))?;
            let finite = |m: &Mat3| m.iter().all(|c| c.is_finite());
            let own = &self.jacobian[start..];
            if let Some(b) = own.iter().find(|b| !(finite(&b.dfdx) && finite(&b.dfdv))) {
                let fault = ForceFault::NonFiniteJacobian { i: b.i, j: b.j };
                return Err(force_failure(p.step, (index, Box::new(fault))));
            }
            self.jacobian_ranges.push(start..self.jacobian.len());
        }
        Ok(())
    }

    /// Assembles the full matrix (into `full`) or the projected one (into `blocks`) at the
    /// current iterate, counted and timed in `stats`.
    pub(super) fn assemble(
        &mut self,
        scene: &Scene,
        h: Real,
        projected: bool,
        stats: &mut StepStats,
    ) {
        let started = Instant::now();
        let matrix = if projected {
            &mut self.blocks
        } else {
            &mut self.full
        };
        assemble(
            matrix,
            scene,
            &self.y,
            &self.tension,
            &self.jacobian,
            h,
            projected,
        );
        stats.jacobian_assemblies += 1;
        stats.assembly_time += started.elapsed();
    }

    /// Factorises the projected matrix or the full one with the sparse Cholesky (which must
    /// exist); false if it is not positive definite. Records in `factored` whether the
    /// factor now holds a matrix.
    pub(super) fn factorize(&mut self, projected: bool, stats: &mut StepStats) -> bool {
        let matrix = if projected { &self.blocks } else { &self.full };
        let cholesky = self.cholesky.as_mut().expect("a sparse Cholesky");
        let started = Instant::now();
        let factored = cholesky.factorize(matrix, projected).is_ok();
        self.forget_factor();
        self.factored = factored;
        stats.factorization_time += started.elapsed();
        if self.factored {
            stats.factorizations += 1;
        }
        self.factored
    }

    /// Starts a Newton solve's use of the sparse Cholesky ([`Cholesky::restart`]): forgets
    /// a factor whose precision an earlier solve chose.
    ///
    /// [`Cholesky::restart`]: crate::linsolve::Cholesky::restart
    pub(super) fn restart_factor(&mut self) {
        if self.cholesky.as_mut().is_some_and(|c| c.restart()) {
            self.forget_factor();
        }
    }

    /// Marks the factor as holding no matrix (while it is made anew, or where making it would
    /// fail).
    fn forget_factor(&mut self) {
        (self.measured, self.held, self.factored) = (None, None, false);
    }

    /// How Newton's direction is solved: exactly where the factorised system's solution is
    /// the direction ([`Self::newton_cg`] leaves it as it is); where Newton–CG goes on from
    /// it, checked by one refinement, which is what finds a matrix a mixed-precision factor
    /// does not resolve (in `linsolve`'s unit test, a chain of condition 4e7: one solve with
    /// its single-precision factor is off by 30 times the solution, no preconditioner).
    fn direction_solve(&self, projected: bool) -> Solve {
        if self.options.hessian == Hessian::Projected || !(projected || self.has_dampers) {
            Solve::Exact
        } else {
            Solve::Checked
        }
    }

    /// Solves `rhs` in place with the sparse Cholesky's current factor (which must exist), as
    /// `solve` asks; false where an exact solve found the matrix not positive definite after
    /// all (see [`Cholesky`](crate::linsolve::Cholesky)'s mixed precision).
    pub(super) fn solve_factored(&mut self, solve: Solve, stats: &mut StepStats) -> bool {
        let cholesky = self.cholesky.as_mut().expect("a sparse Cholesky");
        let started = Instant::now();
        let solved = match solve {
            Solve::Exact => cholesky.solve_in_place(&mut self.rhs).is_ok(),
            Solve::Checked => cholesky.refine_in_place(&mut self.rhs, STALLED).is_ok(),
            Solve::Preconditioner => {
                cholesky.precondition_in_place(&mut self.rhs);
                true
            }
        };
        stats.solve_time += started.elapsed();
        if !solved {
            self.forget_factor();
        }
        solved
    }

    /// Solves the factorised system for `rhs` in place, with the full matrix or the projected
    /// one (with the sparse Cholesky, as `solve` asks); false if that matrix is not positive
    /// definite.
    pub(super) fn solve_linear(
        &mut self,
        projected: bool,
        solve: Solve,
        stats: &mut StepStats,
    ) -> bool {
        let matrix = if projected { &self.blocks } else { &self.full };
        if self.cholesky.is_some() {
            if !self.factorize(projected, stats) {
                return false;
            }
            self.solve_factored(solve, stats)
        } else if let Some(cg) = &mut self.cg {
            let (tolerance, max_iterations) = match self.options.linear_solver {
                LinearSolver::ConjugateGradient {
                    tolerance,
                    max_iterations,
                } => (tolerance, max_iterations),
                // Cholesky asked for, but its fill is dense.
                LinearSolver::Cholesky | LinearSolver::MixedPrecisionCholesky => DENSE_FILL_CG,
            };
            let started = Instant::now();
            let result = cg.solve_in_place(matrix, &mut self.rhs, tolerance, max_iterations);
            stats.solve_time += started.elapsed();
            match result {
                Ok(iterations) => {
                    stats.linear_iterations += iterations as u64;
                    true
                }
                Err(_) => false,
            }
        } else {
            // Block-diagonal system: one 3x3 solve per free particle, no sparse machinery.
            let started = Instant::now();
            for (k, d) in matrix.diag.iter().enumerate() {
                let Some(llt) = d.cholesky() else {
                    return false;
                };
                let b = Vec3::new(self.rhs[3 * k], self.rhs[3 * k + 1], self.rhs[3 * k + 2]);
                self.rhs[3 * k..3 * k + 3].copy_from_slice(llt.solve(&b).as_slice());
            }
            stats.solve_time += started.elapsed();
            true
        }
    }
}

/// Fills the blocks of `H = M - h df/dv - h^2 df/dx` at the positions `y`, each spring's
/// transverse stiffness taken at its entry of `tension` \[N\], with the user-force blocks
/// `jacobian`; `project` clamps the tensions at 0, which makes each block positive
/// semidefinite.
pub(super) fn assemble(
    blocks: &mut BlockMatrix,
    scene: &Scene,
    y: &[Vec3],
    tension: &[Real],
    jacobian: &[JacobianBlock],
    h: Real,
    project: bool,
) {
    let drag = scene.drag();
    for (d, &i) in blocks.diag.iter_mut().zip(&blocks.free_particles) {
        *d = Mat3::identity() * (scene.masses()[i] + h * drag);
    }
    blocks.off.fill(Mat3::zeros());
    let h2 = h * h;
    for ((link, &sb), &t) in scene.links().iter().zip(&blocks.spring_block).zip(tension) {
        let (a, b) = (link.a(), link.b());
        let Some(e) = spring::eval(link, &y[a], &y[b]) else {
            continue;
        };
        let mut block = spring::stiffness_at_tension(link, &e.u, e.len, t, project) * h2;
        if link.c > 0.0 {
            // Damper: -df/dv = c u u^T. Its position derivative is left out (quasi-Newton).
            block += outer(&e.u) * (h * link.c);
        }
        for p in [a, b] {
            let fp = blocks.free_index[p];
            if fp != NONE {
                blocks.diag[fp] += block;
            }
        }
        if sb != NONE {
            blocks.off[sb] -= block;
        }
    }
    for jb in jacobian {
        let (fi, fj) = (blocks.free_index[jb.i], blocks.free_index[jb.j]);
        if fi == NONE || fj == NONE {
            continue;
        }
        let x = -(jb.dfdx * h2 + jb.dfdv * h);
        if fi == fj {
            blocks.diag[fi] += (x + x.transpose()) * 0.5;
        } else if let Some((b, transposed)) = blocks.pair(fi, fj) {
            blocks.off[b] += if transposed { x.transpose() } else { x } * 0.5;
        }
    }
}
