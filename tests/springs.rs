//! The spring law itself: Hooke's law per unit strain along the axis, third law, coincident
//! endpoints (no direction, so no force and no NaN), and user forces whose Jacobian comes from
//! finite differences or analytically give the same implicit step as the built-in spring.
// The lean build (`--no-default-features`) leaves out the tests that need the implicit or
// collision features, and some helpers with them.
#![cfg_attr(not(all(feature = "implicit", feature = "collision")), allow(unused))]

mod common;
#[cfg(feature = "implicit")]
use mote::{BackwardEuler, NewtonOptions};
use mote::{
    Coupling, Force, ForceError, Jacobian, Mat3, Particle, Real, Scene, Simulation, Spring,
    SymplecticEuler, Vec3,
};

#[cfg(feature = "implicit")]
#[test]
fn coincident_endpoints_give_no_force_and_no_nan() {
    let mut scene = Scene::new();
    scene
        .add_particles([
            Particle::new(Vec3::zeros()),
            Particle::new(Vec3::zeros()).with_velocity(Vec3::new(0.0, 1.0, 0.0)),
        ])
        .unwrap();
    scene
        .add_spring(
            Spring::new(0, 1, 1e3)
                .with_damping(1.0)
                .with_rest_length(1.0),
        )
        .unwrap();
    for (explicit, mut sim) in [
        (true, Simulation::new(scene.clone(), SymplecticEuler::new())),
        (
            false,
            Simulation::new(scene.clone(), BackwardEuler::default()),
        ),
    ] {
        sim.step(1e-3).unwrap();
        let s = sim.state();
        if explicit {
            // Forces at the start of the step, where the endpoints coincide: nothing acts.
            assert_eq!(s.velocities()[0], Vec3::zeros());
        }
        assert!(s.first_non_finite().is_none());
        // Once apart, the compressed spring pushes them apart along the separation.
        sim.advance(1e-3, 50).unwrap();
        assert!(sim.state().positions()[1].y > 0.05);
        assert!(sim.state().first_non_finite().is_none());
    }
}

/// The built-in spring rewritten as a user force, optionally with its analytic Jacobian.
#[derive(Debug)]
struct UserSpring {
    k: Real,
    l: Real,
    analytic: bool,
}

impl Force for UserSpring {
    fn add_forces(
        &self,
        _t: Real,
        x: &[Vec3],
        _v: &[Vec3],
        f: &mut [Vec3],
    ) -> Result<(), ForceError> {
        let d = x[0] - x[1];
        let fa = -d.normalize() * (self.k * (d.norm() / self.l - 1.0));
        f[0] += fa;
        f[1] -= fa;
        Ok(())
    }
    fn coupling(&self) -> Coupling {
        Coupling::Dense(vec![0, 1])
    }
    fn add_jacobian(
        &self,
        _t: Real,
        x: &[Vec3],
        _v: &[Vec3],
        jac: &mut Jacobian<'_>,
    ) -> Option<Result<(), ForceError>> {
        if !self.analytic {
            return None;
        }
        let d = x[0] - x[1];
        let (len, u) = (d.norm(), d.normalize());
        let uu = u * u.transpose();
        let k = -(uu + (Mat3::identity() - uu) * (1.0 - self.l / len)) * (self.k / self.l);
        jac.add(0, 0, k, Mat3::zeros());
        jac.add(1, 1, k, Mat3::zeros());
        jac.add(0, 1, -k, Mat3::zeros());
        jac.add(1, 0, -k, Mat3::zeros());
        Some(Ok(()))
    }
}

fn two_bodies() -> Scene {
    let mut scene = Scene::new();
    scene
        .add_particles([
            Particle::new(Vec3::new(0.0, 0.0, 0.0)).with_velocity(Vec3::new(0.0, 0.0, 1.0)),
            Particle::new(Vec3::new(1.3, 0.2, 0.0)).with_mass(2.0),
        ])
        .unwrap();
    scene
}

#[cfg(feature = "implicit")]
#[test]
fn user_forces_match_the_built_in_spring_under_backward_euler() {
    let options = NewtonOptions {
        position_tolerance: 0.0,
        tolerance: 1e-12,
        ..Default::default()
    };
    let mut builtin = two_bodies();
    builtin
        .add_spring(Spring::new(0, 1, 20.0).with_rest_length(1.0))
        .unwrap();
    let mut reference = Simulation::new(builtin, BackwardEuler::new(options));
    reference.advance(0.05, 40).unwrap();
    for analytic in [false, true] {
        let mut scene = two_bodies();
        scene
            .add_force(UserSpring {
                k: 20.0,
                l: 1.0,
                analytic,
            })
            .unwrap();
        let mut sim = Simulation::new(scene, BackwardEuler::new(options));
        sim.advance(0.05, 40).unwrap();
        let gap = (sim.state().positions()[1] - reference.state().positions()[1]).norm();
        // Both converge the same equations to 1e-12: agreement to ~1e-10 m over 40 steps.
        assert!(
            gap < 1e-9,
            "analytic = {analytic}: {gap:e} m from the built-in spring"
        );
    }
}

#[test]
fn spring_force_is_hooke_per_unit_strain_with_equal_and_opposite_ends() {
    // Along x: stretched by 10% of l = 2, k = 50 N per unit strain -> 5 N, Hooke k/l = 25 N/m.
    let mut scene = Scene::new();
    scene
        .add_particles([
            Particle::new(Vec3::zeros()),
            Particle::new(Vec3::new(2.2, 0.0, 0.0)),
        ])
        .unwrap();
    scene
        .add_spring(Spring::new(0, 1, 50.0).with_rest_length(2.0))
        .unwrap();
    let mut sim = Simulation::new(scene, mote::ForwardEuler::new());
    sim.step(1.0).unwrap();
    // Forward Euler: v' = f/m dt, so the velocities after one 1 s step are the forces.
    let v = sim.state().velocities();
    // (k/l)(|d| - l) = 25 N/m * 0.2 m, a few flops: ulps of 5 N. The third law holds to the
    // bit: the code applies f_b = -f_a.
    approx::assert_relative_eq!(
        v[0],
        Vec3::new(5.0, 0.0, 0.0),
        max_relative = 8.0 * f64::EPSILON
    );
    assert_eq!(v[1], -v[0]);
}

/// The springs are stored sorted by their endpoints for the sweep (`Scene::order_springs`, which
/// every `Simulation` does), but a scene lists them as they were added, endpoints as given,
/// before and after, also when more are added to an ordered scene and it is ordered again.
#[test]
fn ordered_springs_are_listed_as_added() {
    let mut scene = Scene::new();
    let positions = (0..6).map(|i| Vec3::new(i as Real * 0.1, (i * i) as Real * 0.01, 0.0));
    scene
        .add_particles(positions.map(|x| Particle::new(x).with_mass(0.1)))
        .unwrap();
    let spring = |a, b, k: Real| Spring::new(a, b, k).with_damping(0.01 * k);
    let first = [
        spring(4, 1, 1.0),
        spring(0, 5, 2.0),
        spring(3, 2, 3.0),
        spring(1, 0, 4.0),
    ];
    let more = [spring(5, 2, 5.0), spring(0, 1, 6.0), spring(2, 4, 7.0)];
    scene.add_springs(first).unwrap();
    let unordered = scene.clone();
    let listed = |scene: &Scene| -> Vec<(usize, usize, Real)> {
        scene.springs().map(|s| (s.a, s.b, s.stiffness)).collect()
    };
    // (The stiffness comes back through the stored `k/l`, to its last bit: compare with the
    // scene as added.)
    let pairs = |springs: &[Spring]| -> Vec<(usize, usize)> {
        springs.iter().map(|s| (s.a, s.b)).collect()
    };
    scene.order_springs();
    assert_eq!(listed(&scene), listed(&unordered));
    assert_eq!(
        listed(&scene)
            .iter()
            .map(|&(a, b, _)| (a, b))
            .collect::<Vec<_>>(),
        pairs(&first)
    );
    scene.add_springs(more).unwrap();
    scene.order_springs();
    let mut plain = unordered;
    plain.add_springs(more).unwrap();
    assert_eq!(listed(&scene), listed(&plain));
    assert_eq!(listed(&scene).len(), first.len() + more.len());
    // Ordered twice (before and after the second springs) or once (by the simulation), the
    // springs are stored alike: the same steps, bit for bit.
    let step = |scene: Scene| {
        let mut sim = Simulation::new(scene, SymplecticEuler::new());
        sim.advance(1e-3, 50).unwrap();
        sim.state().positions().to_vec()
    };
    assert_eq!(step(scene), step(plain));
}
