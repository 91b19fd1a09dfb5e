//! Diagnostics on demand: energy, momentum, and the work counters of a step.

use std::ops::AddAssign;
use std::time::Duration;

use crate::forces::spring;
use crate::math::{Real, Vec3};
use crate::scene::Scene;
use crate::state::State;

/// The mechanical energy of a state \[J\], by kind.
///
/// Kinetic and gravitational energy count free particles only (pinned particles are driven,
/// not dynamic); the spring energy counts every spring. With dampers, drag or user forces the
/// total decreases by the energy they dissipate.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Energy {
    /// `sum 1/2 m |v|^2` \[J\].
    pub kinetic: Real,
    /// `-sum m g . x` \[J\] (zero at the origin).
    pub gravitational: Real,
    /// `sum k/(2l) (|d| - l)^2` \[J\].
    pub spring: Real,
}

impl Energy {
    /// Kinetic + gravitational + spring energy \[J\].
    pub fn total(&self) -> Real {
        self.kinetic + self.gravitational + self.spring
    }

    /// Kinetic + spring + |gravitational| \[J\]: the size of the energy, unchanged when
    /// gravitational energy turns into kinetic.
    pub fn scale(&self) -> Real {
        self.kinetic + self.spring + self.gravitational.abs()
    }
}

impl Scene {
    /// The energy of `state` (see [`Energy`]).
    pub fn energy(&self, state: &State) -> Energy {
        let (x, v) = (state.positions(), state.velocities());
        let g = self.gravity();
        let mut e = Energy::default();
        for i in 0..x.len() {
            if self.inverse_masses()[i] > 0.0 {
                let m = self.masses()[i];
                e.kinetic += 0.5 * m * v[i].norm_squared();
                e.gravitational -= m * g.dot(&x[i]);
            }
        }
        for link in self.links() {
            e.spring += spring::potential(link, (x[link.a] - x[link.b]).norm());
        }
        e
    }

    /// Total linear momentum `sum m v` of the free particles [kg m/s].
    pub fn momentum(&self, state: &State) -> Vec3 {
        state
            .velocities()
            .iter()
            .zip(self.masses().iter().zip(self.inverse_masses()))
            .filter(|(_, (_, w))| **w > 0.0)
            .map(|(v, (m, _))| v * *m)
            .sum()
    }
}

/// The work one step (or several, added up) did.
///
/// These counters prove that a scene does only the work it needs: an explicit method reports
/// no Jacobian assemblies, backward Euler on a spring-free scene no factorisations.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepStats {
    /// Steps counted in these statistics.
    pub steps: u64,
    /// Evaluations of the total force.
    pub force_evaluations: u64,
    /// Assemblies of the Newton matrix `M - h df/dv - h^2 df/dx`.
    pub jacobian_assemblies: u64,
    /// Sparse Cholesky numeric factorisations.
    pub factorizations: u64,
    /// Factorisations of the exact Newton matrix that failed (indefinite) and were redone with
    /// the positive-semidefinite projection of the spring blocks.
    pub projection_fallbacks: u64,
    /// Iterations of the iterative linear solver: conjugate gradients, or the truncated
    /// conjugate gradients on an indefinite Newton matrix.
    pub linear_iterations: u64,
    /// Newton iterations.
    pub newton_iterations: u64,
    /// Step-length halvings of the line search.
    pub line_search_backtracks: u64,
    /// Final Newton residual of the last step: the largest velocity error [m/s] (0 for
    /// explicit methods).
    pub residual: Real,
    /// Whether every Newton solve reached its tolerance (true for explicit methods).
    pub converged: bool,
    /// Time-of-impact queries of the collision pass: one per particle, collider and cast
    /// (0 in a scene without colliders).
    pub time_of_impact_queries: u64,
    /// Impacts a collider responded to (the particle was approaching the surface).
    pub contacts: u64,
    /// Pieces of particle motion after a hit: one per hit handled.
    pub collision_substeps: u64,
    /// Particles projected out of a collider they were inside.
    pub push_outs: u64,
    /// Time spent assembling Newton matrices.
    pub assembly_time: Duration,
    /// Time spent in numeric factorisations.
    pub factorization_time: Duration,
    /// Time spent in linear solves (triangular solves or conjugate gradients).
    pub solve_time: Duration,
    /// Time spent in the collision pass.
    pub collision_time: Duration,
}

impl StepStats {
    /// Statistics of one explicit step with `force_evaluations` evaluations.
    pub(crate) fn explicit(force_evaluations: u64) -> Self {
        StepStats {
            steps: 1,
            force_evaluations,
            converged: true,
            ..Default::default()
        }
    }
}

impl AddAssign for StepStats {
    /// Adds up counters and times; the residual becomes the later one, `converged` the
    /// conjunction.
    fn add_assign(&mut self, o: StepStats) {
        let converged = if self.steps == 0 {
            o.converged
        } else {
            self.converged && o.converged
        };
        self.steps += o.steps;
        self.force_evaluations += o.force_evaluations;
        self.jacobian_assemblies += o.jacobian_assemblies;
        self.factorizations += o.factorizations;
        self.projection_fallbacks += o.projection_fallbacks;
        self.linear_iterations += o.linear_iterations;
        self.newton_iterations += o.newton_iterations;
        self.line_search_backtracks += o.line_search_backtracks;
        self.time_of_impact_queries += o.time_of_impact_queries;
        self.contacts += o.contacts;
        self.collision_substeps += o.collision_substeps;
        self.push_outs += o.push_outs;
        self.residual = o.residual;
        self.converged = converged;
        self.assembly_time += o.assembly_time;
        self.factorization_time += o.factorization_time;
        self.solve_time += o.solve_time;
        self.collision_time += o.collision_time;
    }
}
