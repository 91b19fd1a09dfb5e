//! `Scene::renumbered` (issue 13): the particles numbered along the springs (reverse
//! Cuthill–McKee) are the same physical scene, and every spring joins nearby numbers; a
//! `Simulation` steps a large scene numbered at random under those numbers, and gives
//! everything back in the scene's own.

#![cfg(feature = "collision")]

mod common;

use common::{relabelled, shuffle};

use mote::{Force, ForceError, Real, Scene, SceneError, Simulation, State, StepError, Vec3};

/// The largest distance between a spring's endpoint numbers.
fn span(scene: &Scene) -> usize {
    scene
        .springs()
        .map(|s| s.a.abs_diff(s.b))
        .max()
        .unwrap_or(0)
}

/// A shuffled cloth-16 on the sphere and the ground, and the same scene renumbered.
fn shuffled_and_renumbered() -> (Scene, Scene, Vec<usize>) {
    let cloth = mote::problems::cloth_on_sphere(16, 1e3).unwrap();
    let shuffled = relabelled(&cloth, &shuffle(cloth.particle_count(), 7));
    let (local, order) = shuffled.renumbered().unwrap();
    (shuffled, local, order)
}

#[test]
fn the_renumbered_scene_holds_the_same_particles_springs_and_colliders() {
    let (shuffled, local, order) = shuffled_and_renumbered();
    let n = shuffled.particle_count();
    let mut sorted = order.clone();
    sorted.sort_unstable();
    assert_eq!(sorted, (0..n).collect::<Vec<_>>(), "order is a permutation");
    let (x, v) = (shuffled.initial_state(), local.initial_state());
    for (new, &old) in order.iter().enumerate() {
        assert_eq!(v.positions()[new], x.positions()[old]);
        assert_eq!(v.velocities()[new], x.velocities()[old]);
        assert_eq!(
            local.masses()[new].to_bits(),
            shuffled.masses()[old].to_bits()
        );
        assert_eq!(local.is_pinned(new), shuffled.is_pinned(old));
        assert_eq!(local.own_radius(new), shuffled.own_radius(old));
    }
    let mut new = vec![0; n];
    for (k, &old) in order.iter().enumerate() {
        new[old] = k;
    }
    assert_eq!(local.spring_count(), shuffled.spring_count());
    for (s, r) in shuffled.springs().zip(local.springs()) {
        assert_eq!((r.a, r.b), (new[s.a], new[s.b]));
        assert_eq!(r.stiffness.to_bits(), s.stiffness.to_bits());
        assert_eq!(r.damping.to_bits(), s.damping.to_bits());
        assert_eq!(
            r.rest_length.map(Real::to_bits),
            s.rest_length.map(Real::to_bits)
        );
    }
    assert_eq!(
        format!("{:?}", local.colliders()),
        format!("{:?}", shuffled.colliders())
    );
    assert_eq!(local.gravity(), shuffled.gravity());
    // The shuffle joins numbers across the whole cloth; a breadth-first numbering's levels
    // on this grid with bending springs (offsets up to 2 rows) are about 2 rows of 16 wide,
    // and a spring joins two nearby levels: about 4 rows, well inside 6.
    assert!(
        span(&shuffled) > n / 2,
        "the shuffled span {}",
        span(&shuffled)
    );
    assert!(
        span(&local) <= 6 * 16,
        "the renumbered span {}",
        span(&local)
    );
    // The same scene gives the same numbering.
    assert_eq!(shuffled.renumbered().unwrap().1, order);
}

/// Stepped with collisions (a sphere and the ground, friction and inelastic responses), the
/// renumbered scene follows the shuffled one's trajectory to rounding.
#[test]
fn the_renumbered_scene_steps_the_same_motion() {
    let (shuffled, local, order) = shuffled_and_renumbered();
    let mut a = Simulation::new(shuffled, mote::SymplecticEuler::new());
    let mut b = Simulation::new(local, mote::SymplecticEuler::new());
    let (ea, eb) = (a.energy().total(), b.energy().total());
    // Each particle's forces add up in another order: the energies' sums agree to a few
    // roundings of their terms (1e-12 of the total is 1e4 roundings).
    assert!((ea - eb).abs() <= 1e-12 * ea.abs(), "{ea} against {eb}");
    let worst = |a: &Simulation, b: &Simulation| {
        order
            .iter()
            .enumerate()
            .map(|(new, &old)| (b.state().positions()[new] - a.state().positions()[old]).norm())
            .fold(0.0, Real::max)
    };
    // 0.33 s at 1e-4 s: the cloth falls freely, just short of the sphere. Rounding of 1e-16
    // m per step, over 3,300 steps, stays below 1e-13 m (3e-15 measured).
    a.advance(1e-4, 3300).unwrap();
    b.advance(1e-4, 3300).unwrap();
    assert!(worst(&a, &b) <= 1e-13, "free fall: {:e} m", worst(&a, &b));
    // Then 0.27 s of folding contact on the sphere, with friction, which grows differences
    // of rounding about e-fold every 50 ms, whatever the numbering (the row-ordered cloth
    // against the shuffled one: 1.4e-8 m at 0.6 s, this pair 1.2e-8 m): within 1e-6 m, 1e-5
    // of the cloth's 6.7 cm spacing.
    a.advance(1e-4, 2700).unwrap();
    b.advance(1e-4, 2700).unwrap();
    assert!(worst(&a, &b) <= 1e-6, "in contact: {:e} m", worst(&a, &b));
    let hits = |s: &Simulation| s.state().positions().iter().filter(|x| x.y < 0.41).count();
    assert!(hits(&a) > 0, "the cloth reached the sphere");
    assert_eq!(hits(&a), hits(&b));
}

/// A user force numbers particles its own way: renumbering is refused and the scene kept.
#[test]
fn a_scene_with_user_forces_is_not_renumbered() {
    #[derive(Debug)]
    struct Push;
    impl Force for Push {
        fn add_forces(
            &self,
            _: Real,
            _: &[Vec3],
            _: &[Vec3],
            f: &mut [Vec3],
        ) -> Result<(), ForceError> {
            f[0].x += 1.0;
            Ok(())
        }
    }
    let mut scene = mote::problems::cloth(4, 1e3).unwrap();
    scene.add_force(Push).unwrap();
    assert_eq!(
        scene.renumbered().unwrap_err(),
        SceneError::RenumberedWithForces { forces: 1 }
    );
    assert_eq!(scene.force_count(), 1);
}

/// cloth-100 (10,000 particles) numbered at random: large enough, and its springs far enough
/// apart, for a simulation to renumber it.
fn shuffled_cloth_100() -> (Scene, Scene, Vec<usize>) {
    let cloth = mote::problems::cloth(100, 1e3).unwrap();
    let shuffled = relabelled(&cloth, &shuffle(cloth.particle_count(), 3));
    let (local, order) = shuffled.renumbered().unwrap();
    (shuffled, local, order)
}

/// `state` (in the renumbered scene's numbers) in the shuffled scene's numbers.
fn back(state: &State, order: &[usize]) -> (Vec<Vec3>, Vec<Vec3>) {
    let mut x = vec![Vec3::zeros(); order.len()];
    let mut v = x.clone();
    for (new, &old) in order.iter().enumerate() {
        x[old] = state.positions()[new];
        v[old] = state.velocities()[new];
    }
    (x, v)
}

/// The simulation of the shuffled cloth takes the renumbered scene's steps bit for bit, and
/// reads and writes its state in the shuffled scene's numbers.
#[test]
fn a_simulation_steps_a_scattered_scene_renumbered_and_answers_in_its_numbers() {
    let (shuffled, local, order) = shuffled_cloth_100();
    let mut user = Simulation::new(shuffled.clone(), mote::SymplecticEuler::new());
    let mut inner = Simulation::new(local, mote::SymplecticEuler::new());
    assert_eq!(user.scene().springs().count(), shuffled.spring_count());
    assert!(
        user.scene()
            .springs()
            .zip(shuffled.springs())
            .all(|(a, b)| a == b)
    );
    assert!(user.state().positions() == shuffled.initial_state().positions());
    user.advance(1e-5, 20).unwrap();
    inner.advance(1e-5, 20).unwrap();
    let (x, v) = back(inner.state(), &order);
    assert!(user.state().positions() == &x[..] && user.state().velocities() == &v[..]);
    assert_eq!(user.state().time(), inner.state().time());
    assert_eq!(user.state().step(), 20);
    // A state set in the user's numbers comes back as it was set, and steps on from there
    // as the renumbered simulation does from the same state.
    let start = shuffled.initial_state();
    user.set_state(start.clone()).unwrap();
    assert!(user.state().positions() == start.positions());
    let (x, v) = (start.positions(), start.velocities());
    inner
        .set_state(State::new(
            0.0,
            order.iter().map(|&o| x[o]).collect(),
            order.iter().map(|&o| v[o]).collect(),
        ))
        .unwrap();
    user.advance(1e-5, 5).unwrap();
    inner.advance(1e-5, 5).unwrap();
    assert!(user.state().positions() == &back(inner.state(), &order).0[..]);
    // The energy, summed over the scene's particles and springs: that of the renumbered
    // simulation's state to rounding (the sums run in other orders; 1e-12 of the total is
    // thousands of roundings of its terms).
    let (ea, eb) = (user.energy().total(), inner.energy().total());
    assert!((ea - eb).abs() <= 1e-12 * ea.abs(), "{ea} against {eb}");
}

/// A step that diverges names the particle by the scene's own number.
#[test]
fn a_diverging_renumbered_step_names_the_users_particle() {
    let (shuffled, local, order) = shuffled_cloth_100();
    let mut user = Simulation::new(shuffled, mote::ForwardEuler::new());
    let mut inner = Simulation::new(local, mote::ForwardEuler::new());
    user.set_stability_check(mote::StabilityCheck::Ignore);
    inner.set_stability_check(mote::StabilityCheck::Ignore);
    let particle = |e: StepError| match e {
        StepError::Diverged { particle, .. } => particle,
        other => panic!("expected a divergence, got {other}"),
    };
    // Far above the stable step: the cloth blows up within a few hundred steps.
    let (a, b) = (user.advance(0.05, 1000), inner.advance(0.05, 1000));
    assert_eq!(particle(a.unwrap_err()), order[particle(b.unwrap_err())]);
    assert_eq!(
        user.state().step(),
        inner.state().step(),
        "the failing step is undone"
    );
}

/// An adaptive run's dense-output samples come back in the user's numbers.
#[test]
fn renumbered_samples_come_back_in_the_users_numbers() {
    let (shuffled, local, order) = shuffled_cloth_100();
    let make = || mote::Tsit5::new(mote::AdaptiveOptions::new(1e-4, 1e-7));
    let mut user = Simulation::new(shuffled, make());
    let mut inner = Simulation::new(local, make());
    let times = [0.0, 1.3e-3, 2.0e-3];
    let a = user.run_sampled(2e-3, None, &times, || true).unwrap();
    let b = inner.run_sampled(2e-3, None, &times, || true).unwrap();
    assert_eq!(a.stats.accepted_steps, b.stats.accepted_steps);
    let n = order.len();
    for (k, &t) in times.iter().enumerate() {
        let frame = State::new(
            t,
            b.positions[k * n..(k + 1) * n].to_vec(),
            b.velocities[k * n..(k + 1) * n].to_vec(),
        );
        let (x, v) = back(&frame, &order);
        assert!(a.positions[k * n..(k + 1) * n] == x[..], "sample {k}");
        assert!(a.velocities[k * n..(k + 1) * n] == v[..], "sample {k}");
    }
}
