//! A user force's Jacobian: analytic where the force gives one, forward differences otherwise.

use crate::error::ForceError;
use crate::math::{EPS, Mat3, Real, Vec3};

use super::{Coupling, Force, Jacobian, JacobianBlock};

/// Buffers of the finite differences, one entry per particle.
#[derive(Debug, Clone, Default)]
pub(crate) struct Differences {
    y: Vec<Vec3>,
    w: Vec<Vec3>,
    f0: Vec<Vec3>,
    f1: Vec<Vec3>,
}

impl Differences {
    /// Buffers for `n` particles.
    pub fn new(n: usize) -> Self {
        let zeros = || vec![Vec3::zeros(); n];
        Differences {
            y: zeros(),
            w: zeros(),
            f0: zeros(),
            f1: zeros(),
        }
    }
}

/// Appends the blocks `df_i/dx_j`, `df_i/dv_j` of `force` at `(t, y, w)` to `blocks`: the
/// force's own (see [`Force::add_jacobian`]), or forward differences with step
/// `sqrt(eps) max(1, |c|)` over the particles its [`Coupling`] declares (all particles at once
/// for a per-particle force: 6 evaluations; one particle at a time for a dense one: `6 n`).
pub(crate) fn add_jacobian(
    force: &dyn Force,
    t: Real,
    y: &[Vec3],
    w: &[Vec3],
    fd: &mut Differences,
    blocks: &mut Vec<JacobianBlock>,
) -> Result<(), ForceError> {
    let mut sink = Jacobian { blocks };
    if let Some(result) = force.add_jacobian(t, y, w, &mut sink) {
        return result;
    }
    let coupling = force.coupling();
    let eval = |y: &[Vec3], w: &[Vec3], out: &mut Vec<Vec3>| {
        out.fill(Vec3::zeros());
        force.add_forces(t, y, w, out)
    };
    eval(y, w, &mut fd.f0)?;
    let delta = |c: &Vec3| EPS.sqrt() * c.amax().max(1.0);
    let groups: Vec<Vec<usize>> = match &coupling {
        // Independent particles: perturb all of them at once.
        Coupling::PerParticle => vec![(0..y.len()).collect()],
        Coupling::Dense(list) => list.iter().map(|&p| vec![p]).collect(),
    };
    let targets: Vec<usize> = match &coupling {
        Coupling::PerParticle => Vec::new(),
        Coupling::Dense(list) => list.clone(),
    };
    for group in &groups {
        for wrt_velocity in [false, true] {
            for q in 0..3 {
                fd.y.copy_from_slice(y);
                fd.w.copy_from_slice(w);
                for &p in group {
                    if wrt_velocity {
                        fd.w[p][q] += delta(&w[p]);
                    } else {
                        fd.y[p][q] += delta(&y[p]);
                    }
                }
                eval(&fd.y, &fd.w, &mut fd.f1)?;
                let mut column = |i: usize, p: usize| {
                    let step = if wrt_velocity {
                        delta(&w[p])
                    } else {
                        delta(&y[p])
                    };
                    let col = (fd.f1[i] - fd.f0[i]) / step;
                    let mut block = Mat3::zeros();
                    block.set_column(q, &col);
                    let (dfdx, dfdv) = if wrt_velocity {
                        (Mat3::zeros(), block)
                    } else {
                        (block, Mat3::zeros())
                    };
                    blocks.push(JacobianBlock {
                        i,
                        j: p,
                        dfdx,
                        dfdv,
                    });
                };
                if targets.is_empty() {
                    for &p in group {
                        column(p, p);
                    }
                } else {
                    for &i in &targets {
                        column(i, group[0]);
                    }
                }
            }
        }
    }
    Ok(())
}
