//! The merit function: the incremental potential `E(w)` at a trial iterate, with the forces,
//! the residual's round-off scale, and the size of `E`'s own rounding.

use crate::error::{Quantity, StepError};
use crate::forces::spring;
use crate::integrate::forces;
use crate::math::{Real, Vec3};

use super::{NewtonSolver, StepProblem};

/// The merit function's parts at one iterate, kept to compare with the next trial.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Merit {
    /// Kinetic-like term, spring energy and external work: the exact part of `E`.
    pub exact: Real,
    /// Damper dissipation with the directions of this iterate.
    pub damping_own: Real,
    /// Damper dissipation with the lagged directions (of the previous iterate).
    pub damping_lagged: Real,
    /// The size of the rounding of `E` in units of `eps`: the magnitudes of its terms plus
    /// what the rounding of the velocities and positions they come from does to them (a
    /// spring's energy changes by `|f| eps |y|` when its end positions `y` are rounded, however
    /// small the energy itself).
    pub magnitude: Real,
}

impl NewtonSolver {
    /// `w_trial = w + alpha s` for the step `s` in `rhs`.
    pub(super) fn set_trial(&mut self, alpha: Real) {
        for (k, &p) in self.blocks.free_particles.iter().enumerate() {
            let d = Vec3::new(self.rhs[3 * k], self.rhs[3 * k + 1], self.rhs[3 * k + 2]);
            self.w_trial[p] = self.w[p] + d * alpha;
        }
    }

    /// The change of `E` from `merit` to `trial` (at `w_trial`).
    pub(super) fn decrease(&self, merit: &Merit, trial: &Merit, h: Real) -> Real {
        trial.exact - merit.exact + trial.damping_lagged - merit.damping_own - self.user_work(h)
    }

    /// Makes the last trial the current iterate.
    pub(super) fn accept_trial(&mut self) {
        std::mem::swap(&mut self.w, &mut self.w_trial);
        std::mem::swap(&mut self.f, &mut self.f_trial);
        std::mem::swap(&mut self.u, &mut self.u_trial);
        std::mem::swap(&mut self.f_user, &mut self.f_user_trial);
    }

    /// `h f_user(w_k) . (w_trial - w_k)`: the work of the linearised user forces.
    pub(super) fn user_work(&self, h: Real) -> Real {
        self.f_user
            .iter()
            .zip(self.w_trial.iter().zip(&self.w))
            .map(|(f, (wt, w))| f.dot(&(wt - w)))
            .sum::<Real>()
            * h
    }

    /// Evaluates forces, merit and round-off scale at `w_trial` (all of `w` at the first
    /// call, when `lagged` is false and there is no previous iterate).
    pub(super) fn evaluate(
        &mut self,
        p: &StepProblem<'_>,
        lagged: bool,
    ) -> Result<Merit, StepError> {
        let StepProblem {
            scene,
            x,
            v,
            h,
            t,
            step,
            ..
        } = *p;
        if !lagged {
            self.w_trial.copy_from_slice(&self.w);
        }
        // The positions move: a held factor no longer matches them.
        self.measured = None;
        let (w, y, f) = (&self.w_trial, &mut self.y, &mut self.f_trial);
        let m = scene.masses();
        let inv = scene.inverse_masses();
        let g = scene.gravity();
        let drag = scene.drag();
        let mut merit = Merit::default();
        let mut exact = 0.0;
        let mut magnitude = 0.0;
        for i in 0..x.len() {
            y[i] = x[i] + w[i] * h;
        }
        forces::set_external(scene, w, f);
        for i in 0..x.len() {
            if inv[i] > 0.0 {
                let dw = w[i] - v[i];
                let kinetic = 0.5 * m[i] * dw.norm_squared();
                let external = h * (-m[i] * g.dot(&w[i]) + 0.5 * drag * w[i].norm_squared());
                exact += kinetic + external;
                magnitude += kinetic + external.abs() + m[i] * dw.norm() * w[i].amax();
                self.scale[i] = m[i] * dw.norm() + h * (m[i] * g.norm() + drag * w[i].norm());
            } else {
                self.scale[i] = 0.0;
            }
        }
        let mut damping_own = 0.0;
        let mut damping_lagged = 0.0;
        for (s, link) in scene.links().iter().enumerate() {
            let (a, b) = (link.a(), link.b());
            let Some(e) = spring::eval(link, &y[a], &y[b]) else {
                if self.has_dampers {
                    self.u_trial[s] = Vec3::zeros();
                }
                continue;
            };
            let potential = spring::potential(link, e.len);
            exact += potential;
            magnitude += potential + e.f_elastic.norm() * (y[a].amax() + y[b].amax() + e.len);
            let mut fa = e.f_elastic;
            // Terms of the spring force and the rounding of the absolute positions they come
            // from: the strain of a spring far from the origin carries eps |y| / l of noise.
            let mut size = link.hooke * (e.len + link.l + y[a].amax() + y[b].amax());
            if self.has_dampers {
                self.u_trial[s] = e.u;
                if link.c > 0.0 {
                    let w_rel = w[a] - w[b];
                    let along = w_rel.dot(&e.u);
                    fa += spring::damper_force(link, &e.u, &w_rel);
                    size += link.c * along.abs();
                    damping_own += 0.5 * h * link.c * along * along;
                    if lagged {
                        let along_lagged = w_rel.dot(&self.u[s]);
                        damping_lagged += 0.5 * h * link.c * along_lagged * along_lagged;
                    }
                }
            }
            f[a] += fa;
            f[b] -= fa;
            self.scale[a] += h * size;
            self.scale[b] += h * size;
        }
        if scene.force_count() > 0 {
            let fu = &mut self.f_user_trial;
            fu.fill(Vec3::zeros());
            forces::add_user(scene, t, y, w, fu).map_err(|e| forces::force_failure(step, e))?;
            for i in 0..x.len() {
                f[i] += fu[i];
                self.scale[i] += h * fu[i].norm();
            }
        }
        let blown = (0..x.len()).find(|&i| inv[i] > 0.0 && !f[i].iter().all(|c| c.is_finite()));
        if let Some(i) = blown {
            return Err(StepError::Diverged {
                step,
                particle: i,
                quantity: Quantity::Force,
            });
        }
        merit.exact = exact;
        merit.damping_own = damping_own;
        merit.damping_lagged = if lagged { damping_lagged } else { damping_own };
        merit.magnitude = magnitude + damping_own + damping_lagged;
        if !merit.exact.is_finite() || !merit.damping_lagged.is_finite() {
            return Err(StepError::Diverged {
                step,
                particle: 0,
                quantity: Quantity::Position,
            });
        }
        Ok(merit)
    }
}
