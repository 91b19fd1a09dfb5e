//! Collisions: friction and slopes, landing on every kind of shape, tunnelling, corners,
//! kinematic colliders, a cloth draped on a sphere, and the work a scene without colliders
//! does not do.

#![cfg(feature = "collision")]

#[cfg(feature = "implicit")]
mod common;

use mote::BackwardEuler;
use mote::{Collider, Material, Shape};
use mote::{Particle, Real, Scene, Simulation, Vec3, VelocityVerlet, problems};

const G: Real = 9.8;

fn ground(material: Material) -> Collider {
    Collider::new(Shape::half_space(Vec3::y(), 0.0).unwrap()).with_material(material)
}

fn one_particle(position: Vec3, velocity: Vec3, gravity: Vec3) -> Scene {
    let mut scene = Scene::new();
    scene.set_gravity(gravity).unwrap();
    scene
        .add_particle(Particle::new(position).with_velocity(velocity))
        .unwrap();
    scene
}

/// A particle sliding at 2 m/s on the ground with mu = 0.5 stops after v0^2/(2 mu g) =
/// 0.408 m. Friction takes mu g dt off the speed every step, so the distance is exact to
/// O(v0 dt): the bound is 2 v0 dt. (Without the resting-contact rule it would slide for ever.)
#[test]
fn sliding_particle_stops_after_the_coulomb_distance() {
    let (v0, mu, dt) = (2.0, 0.5, 1e-3);
    let mut scene = one_particle(
        Vec3::new(0.0, 1e-6, 0.0),
        Vec3::new(v0, 0.0, 0.0),
        Vec3::new(0.0, -G, 0.0),
    );
    scene
        .add_collider(ground(Material::inelastic().with_friction(mu)))
        .unwrap();
    let mut sim = Simulation::new(scene, VelocityVerlet::new());
    let stats = sim.advance(dt, 1000).unwrap();
    let x = sim.state().positions()[0];
    let v = sim.state().velocities()[0];
    let exact = v0 * v0 / (2.0 * mu * G);
    println!("stopped at {:.5} m (exact {exact:.5} m)", x.x);
    assert!((x.x - exact).abs() < 2.0 * v0 * dt, "slid {} m", x.x);
    // Stopped: friction clamps the tangential speed to 0 (ulps of 2 m/s remain at most); it
    // rests on the ground, below its 1e-6 m start height and above the surface.
    approx::assert_abs_diff_eq!(v.x, 0.0, epsilon = 1e-12);
    assert!((0.0..1e-6).contains(&x.y), "y = {}", x.y);
    assert!(stats.contacts > 0 && stats.time_of_impact_queries > 0);
}

/// On a slope of angle theta a particle at rest slides when tan(theta) > mu, with
/// acceleration g (sin(theta) - mu cos(theta)), and stays when tan(theta) < mu.
#[test]
fn particle_on_a_slope_slides_only_past_the_friction_angle() {
    let mu: Real = 0.5;
    let dt = 1e-3;
    for theta in [mu.atan() - 0.1, mu.atan() + 0.1] {
        let n = Vec3::new(-theta.sin(), theta.cos(), 0.0);
        let mut scene = one_particle(n * 1e-6, Vec3::zeros(), Vec3::new(0.0, -G, 0.0));
        scene
            .add_collider(
                Collider::new(Shape::half_space(n, 0.0).unwrap())
                    .with_material(Material::inelastic().with_friction(mu)),
            )
            .unwrap();
        let mut sim = Simulation::new(scene, VelocityVerlet::new());
        sim.advance(dt, 1000).unwrap();
        // Displacement along the slope (the fall of 1e-6 m onto it is not sliding).
        let along = Vec3::new(theta.cos(), theta.sin(), 0.0);
        let moved = -(sim.state().positions()[0] - n * 1e-6).dot(&along);
        let a = G * (theta.sin() - mu * theta.cos());
        println!("theta = {theta:.3}: moved {moved:e} m");
        if a < 0.0 {
            // What is left is the vertical fall onto the slope, not sliding: 1e-6 m at the
            // start, then the contact skin (1e-9 m) every step, each moving the contact
            // point tan(theta) times as far down the slope (0.8e-6 m in all).
            let fall = (1e-6 + 1000.0 * 1e-9) * theta.tan();
            assert!(
                moved.abs() < 1.1 * fall,
                "slid {moved} m on a shallow slope"
            );
        } else {
            // 1/2 a t^2 at t = 1 s, to within the O(dt) of the per-step friction.
            let exact = 0.5 * a;
            assert!(
                (moved - exact).abs() < 0.01 * exact,
                "{moved} m, expected {exact}"
            );
        }
    }
}

/// Every kind of shape, with a point where a particle dropped from above lands.
fn shapes() -> Vec<(&'static str, Collider, Vec3)> {
    let (cube, cube_faces) = common::unit_cube();
    let quad = [
        Vec3::new(-1.0, 0.0, -1.0),
        Vec3::new(1.0, 0.0, -1.0),
        Vec3::new(1.0, 0.0, 1.0),
        Vec3::new(-1.0, 0.0, 1.0),
    ];
    let heights = vec![
        vec![0.0, 0.1, 0.0],
        vec![0.1, 0.3, 0.1],
        vec![0.0, 0.1, 0.0],
    ];
    let c = |s: Shape| Collider::new(s).with_material(Material::sticky());
    vec![
        (
            "sphere",
            c(Shape::sphere(0.5).unwrap()),
            Vec3::new(0.1, 2.0, 0.05),
        ),
        (
            "rotated box",
            c(Shape::cuboid(Vec3::new(0.5, 0.2, 0.3)).unwrap()).rotated(Vec3::new(0.0, 0.0, 0.3)),
            Vec3::new(0.05, 2.0, 0.0),
        ),
        (
            "capsule",
            c(Shape::capsule(Vec3::new(-0.5, 0.0, 0.0), Vec3::new(0.5, 0.0, 0.0), 0.2).unwrap()),
            Vec3::new(0.3, 2.0, 0.02),
        ),
        (
            "cylinder",
            c(Shape::cylinder(0.3, 0.5).unwrap()),
            Vec3::new(0.2, 2.0, 0.1),
        ),
        (
            "convex hull",
            c(Shape::convex_hull(&cube).unwrap()),
            Vec3::new(0.1, 2.0, 0.2),
        ),
        (
            "closed mesh",
            c(Shape::trimesh(&cube, &cube_faces).unwrap()),
            Vec3::new(0.1, 2.0, 0.2),
        ),
        (
            "open mesh",
            c(Shape::trimesh(&quad, &[[0, 2, 1], [0, 3, 2]]).unwrap()),
            Vec3::new(0.3, 2.0, -0.4),
        ),
        (
            "height field",
            c(Shape::height_field(&heights, Vec3::new(2.0, 1.0, 2.0)).unwrap()),
            Vec3::new(0.2, 2.0, -0.3),
        ),
        (
            "compound",
            c(Shape::compound(vec![
                (
                    Vec3::new(-0.5, 0.0, 0.0),
                    Vec3::zeros(),
                    Shape::sphere(0.3).unwrap(),
                ),
                (
                    Vec3::new(0.5, 0.0, 0.0),
                    Vec3::new(0.0, 0.5, 0.0),
                    Shape::cuboid(Vec3::new(0.2, 0.4, 0.2)).unwrap(),
                ),
            ])
            .unwrap()),
            Vec3::new(0.5, 2.0, 0.05),
        ),
    ]
}

/// A particle dropped on each shape (sticky) ends on its surface: the signed distance is the
/// contact skin (1e-9 m) up to the last step's pull of gravity, below 1e-6 m; with a
/// radius of 0.05 m it ends 0.05 m from the surface.
#[test]
fn particles_land_on_every_shape() {
    for radius in [0.0, 0.05] {
        for (name, collider, start) in shapes() {
            let mut scene = one_particle(start, Vec3::zeros(), Vec3::new(0.0, -G, 0.0));
            scene.set_particle_radius(radius).unwrap();
            scene.add_collider(collider.clone()).unwrap();
            let mut sim = Simulation::new(scene, VelocityVerlet::new());
            let stats = sim.advance(1e-3, 1000).unwrap();
            let x = sim.state().positions()[0];
            let d = collider.signed_distance(&x, 1.0);
            println!("{name}, radius {radius}: at {x:?}, distance {d:e}");
            assert!(stats.contacts >= 1, "{name}: never hit");
            assert!(x.y < start.y - 0.5, "{name}: did not fall");
            // At rest on the surface: the contact is kept SKIN (1e-9 m) outside, and parry's
            // casts against meshes and hulls are accurate to its own tolerance, well below
            // 1e-6 m.
            assert!(
                (d - radius).abs() < 1e-6,
                "{name}, radius {radius}: distance {d:e}"
            );
            assert!(sim.state().velocities()[0].norm() <= G * 1e-3 + 1e-12);
        }
    }
}

/// An elastic bounce off a face of a rotated box reflects the velocity about that face's
/// outward normal, `v' = v - 2 (v . n) n`, and keeps the speed (kinetic energy) exactly.
#[test]
fn elastic_bounce_reflects_about_the_outward_normal() {
    let angle: Real = 0.4;
    let n = Vec3::new(-angle.sin(), angle.cos(), 0.0);
    let box_ = Collider::new(Shape::cuboid(Vec3::new(1.0, 0.5, 1.0)).unwrap())
        .rotated(Vec3::new(0.0, 0.0, angle))
        .with_material(Material::elastic());
    let v = Vec3::new(0.3, -2.0, 0.1);
    let start = n * 0.6 - v * 0.02;
    let mut scene = one_particle(start, v, Vec3::zeros());
    scene.add_collider(box_).unwrap();
    let mut sim = Simulation::new(scene, VelocityVerlet::new());
    let stats = sim.advance(1e-3, 150).unwrap();
    let after = sim.state().velocities()[0];
    assert_eq!(stats.contacts, 1);
    let expected = v - n * (2.0 * v.dot(&n));
    // The elastic response is a few flops on speeds of O(1) m/s: ulps, and 1e-12 is 4500.
    let ulps = 1e-12;
    approx::assert_abs_diff_eq!(after, expected, epsilon = ulps);
    approx::assert_abs_diff_eq!(after.norm(), v.norm(), epsilon = ulps);
}

/// Sticky: the particle stops at the contact point.
#[test]
fn sticky_stops_at_the_contact_point() {
    let mut scene = one_particle(
        Vec3::new(0.0, 0.5, 0.0),
        Vec3::new(3.0, -10.0, 0.0),
        Vec3::zeros(),
    );
    scene.add_collider(ground(Material::sticky())).unwrap();
    let mut sim = Simulation::new(scene, VelocityVerlet::new());
    sim.advance(1e-2, 10).unwrap();
    let x = sim.state().positions()[0];
    // The straight path meets y = 0 at t = 0.05 s, x = 0.15 m; the particle sticks there, SKIN
    // (1e-9 m) above the surface: 1e-8 m is ten skins.
    approx::assert_abs_diff_eq!(x, Vec3::new(0.15, 0.0, 0.0), epsilon = 1e-8);
    assert_eq!(sim.state().velocities()[0], Vec3::zeros());
}

/// A particle at 1e4 m/s against a 1 mm plate with dt = 1/60 s (167 m per step) does not
/// tunnel: the segment is always cast, not only its end point tested.
#[test]
fn a_fast_particle_does_not_tunnel_through_a_thin_plate() {
    for radius in [0.0, 0.01] {
        let plate = Collider::new(Shape::cuboid(Vec3::new(1.0, 0.0005, 1.0)).unwrap());
        let mut scene = one_particle(
            Vec3::new(0.0, 10.0, 0.0),
            Vec3::new(0.0, -1e4, 0.0),
            Vec3::zeros(),
        );
        scene.set_particle_radius(radius).unwrap();
        scene.add_collider(plate).unwrap();
        let mut sim = Simulation::new(scene, VelocityVerlet::new());
        sim.advance(1.0 / 60.0, 10).unwrap();
        let y = sim.state().positions()[0].y;
        // On the plate's top face (0.5 mm), its radius and a skin (1e-9 m) above it.
        assert!(
            (y - 0.0005 - radius).abs() < 1e-6,
            "radius {radius}: y = {y}"
        );
    }
}

/// A particle thrown elastically into the corner of a box (floor and two walls) with gravity
/// bounces around in it for 2 s and never gets through a wall.
#[test]
fn a_particle_thrown_into_a_corner_stays_in() {
    let mut scene = one_particle(
        Vec3::new(0.5, 0.5, 0.5),
        Vec3::new(40.0, -30.0, 35.0),
        Vec3::new(0.0, -G, 0.0),
    );
    let elastic = Material::elastic();
    for (normal, offset) in [(Vec3::y(), 0.0), (-Vec3::x(), -1.0), (-Vec3::z(), -1.0)] {
        scene
            .add_collider(
                Collider::new(Shape::half_space(normal, offset).unwrap()).with_material(elastic),
            )
            .unwrap();
    }
    for dt in [1e-3, 1.0 / 60.0] {
        let mut sim = Simulation::new(scene.clone(), VelocityVerlet::new());
        let mut contacts = 0;
        for _ in 0..(2.0 / dt) as usize {
            contacts += sim.step(dt).unwrap().contacts;
            let x = sim.state().positions()[0];
            assert!(
                x.x <= 1.0 && x.y >= 0.0 && x.z <= 1.0,
                "dt = {dt}: escaped to {x:?}"
            );
        }
        assert!(contacts >= 3, "dt = {dt}: {contacts} contacts");
    }
}

/// A kinematic plane moving at 1 m/s pushes a resting particle ahead of it (inelastic: the
/// particle takes the surface's normal velocity), and the particle ends on the plane.
#[test]
fn a_moving_plane_pushes_a_particle_along() {
    let mut scene = one_particle(Vec3::new(0.5, 0.0, 0.0), Vec3::zeros(), Vec3::zeros());
    let wall = Collider::new(Shape::half_space(Vec3::x(), 0.0).unwrap())
        .moving(Vec3::new(1.0, 0.0, 0.0), Vec3::zeros());
    scene.add_collider(wall.clone()).unwrap();
    let mut sim = Simulation::new(scene, VelocityVerlet::new());
    sim.advance(1e-2, 100).unwrap();
    let x = sim.state().positions()[0];
    let v = sim.state().velocities()[0];
    // After 1 s the plane is at x = 1 m and the particle on it, a skin (1e-9 m) ahead, moving
    // with it: the inelastic response gives it the surface's velocity, to ulps of 1 m/s.
    approx::assert_abs_diff_eq!(x.x, 1.0, epsilon = 1e-6);
    approx::assert_abs_diff_eq!(v, Vec3::x(), epsilon = 1e-9);
    assert!(wall.signed_distance(&x, 1.0) >= 0.0);
}

/// A particle placed inside a closed mesh (or a sphere) is projected out to the nearest
/// boundary point in its first step, and counted.
#[test]
fn a_particle_starting_inside_is_pushed_out() {
    for (name, collider, _) in shapes() {
        if !collider.shape().has_interior() || name == "height field" {
            continue;
        }
        let inside = Vec3::new(0.02, 0.01, 0.0);
        if collider.signed_distance(&inside, 0.0) >= 0.0 {
            continue;
        }
        let mut scene = one_particle(inside, Vec3::zeros(), Vec3::zeros());
        scene.add_collider(collider.clone()).unwrap();
        let mut sim = Simulation::new(scene, VelocityVerlet::new());
        let stats = sim.step(1e-3).unwrap();
        let d = collider.signed_distance(&sim.state().positions()[0], 1e-3);
        assert_eq!(stats.push_outs, 1, "{name}");
        assert!((0.0..1e-8).contains(&d), "{name}: distance {d:e}");
    }
}

/// cloth-20 (unpinned, k = 1e3) dropped on a sphere standing on the ground, 2 s of backward
/// Euler at dt = 1/60 s: no particle ends inside the sphere or below the ground, the middle
/// rests on the sphere's top, and the corners hang below it.
#[test]
fn a_cloth_drapes_over_a_sphere() {
    let n = 20;
    let scene = problems::cloth_on_sphere(n, 1e3).unwrap();
    let sphere = scene.colliders()[0].clone();
    let mut sim = Simulation::new(scene, BackwardEuler::default());
    let stats = sim.advance(1.0 / 60.0, 120).unwrap();
    let x = sim.state().positions();
    let deepest = x
        .iter()
        .map(|p| sphere.signed_distance(p, 2.0))
        .fold(Real::INFINITY, Real::min);
    println!(
        "deepest {deepest:e} m; {:.1} Newton iterations per step; {} contacts",
        stats.newton_iterations as Real / 120.0,
        stats.contacts
    );
    assert!(
        deepest >= 0.0,
        "a particle is {deepest:e} m inside the sphere"
    );
    assert!(x.iter().all(|p| p.y >= 0.0));
    let top = problems::SPHERE_CENTRE.y + problems::SPHERE_RADIUS;
    let middle = x[(n / 2) * n + n / 2];
    assert!((middle.y - top).abs() < 0.02, "middle at {middle:?}");
    for corner in [0, n - 1, n * (n - 1), n * n - 1] {
        assert!(
            x[corner].y < top - 0.1,
            "corner {corner} at {:?}",
            x[corner]
        );
    }
}

/// A particle dropped on a spinning turntable (a cylinder turning at 2 rad/s about its axis)
/// with a sticky surface is carried round with it: its velocity becomes the surface's,
/// `w x r`, relative-velocity response. The path is followed by straight pieces (first order
/// in dt for rotation), so the radius drifts by O(w^2 r dt^2) per step: 1% after 0.3 s here.
#[test]
fn a_spinning_turntable_carries_a_particle_round() {
    let omega = Vec3::new(0.0, 2.0, 0.0);
    let table = Collider::new(Shape::cylinder(0.1, 1.0).unwrap())
        .moving(Vec3::zeros(), omega)
        .with_material(Material::sticky());
    let mut scene = one_particle(
        Vec3::new(0.5, 0.2, 0.0),
        Vec3::zeros(),
        Vec3::new(0.0, -G, 0.0),
    );
    scene.add_collider(table.clone()).unwrap();
    let mut sim = Simulation::new(scene, VelocityVerlet::new());
    sim.advance(1e-3, 300).unwrap();
    let x = sim.state().positions()[0];
    let v = sim.state().velocities()[0];
    let radius = Vec3::new(x.x, 0.0, x.z).norm();
    let expected = omega.cross(&Vec3::new(x.x, 0.0, x.z));
    println!("x = {x:?}, v = {v:?}, expected v = {expected:?}");
    assert!((radius - 0.5).abs() < 0.01 * 0.5, "radius {radius}");
    assert!((v - expected).norm() < 0.01 * expected.norm(), "v = {v:?}");
    assert!(x.z.abs() > 0.1, "not carried round: {x:?}");
    assert!(table.signed_distance(&x, 0.3) >= 0.0);
}

/// A half-space placed by rotating and moving its collider is the same surface as one given
/// by its normal and offset: a particle dropped on either lands at the same point.
#[test]
fn a_placed_half_space_is_the_same_surface_as_its_normal_and_offset() {
    let angle: Real = 0.3;
    let n = Vec3::new(-angle.sin(), angle.cos(), 0.0);
    let shift = Vec3::new(0.0, 0.2, 0.0);
    let placed = Collider::new(Shape::half_space(Vec3::y(), 0.0).unwrap())
        .rotated(Vec3::new(0.0, 0.0, angle))
        .at(shift);
    let direct = Collider::new(Shape::half_space(n, n.dot(&shift)).unwrap());
    let land = |collider: Collider| {
        let mut scene = one_particle(
            Vec3::new(0.3, 2.0, 0.1),
            Vec3::zeros(),
            Vec3::new(0.0, -G, 0.0),
        );
        scene
            .add_collider(collider.with_material(Material::sticky()))
            .unwrap();
        let mut sim = Simulation::new(scene, VelocityVerlet::new());
        sim.advance(1e-3, 1000).unwrap();
        sim.state().positions()[0]
    };
    let (a, b) = (land(placed.clone()), land(direct));
    // The two half-spaces are the same plane, its pose composed two ways: the landing points
    // agree to ulps of 2 m (1e-12 is 2000 of them), one skin (1e-9 m) above the surface.
    approx::assert_abs_diff_eq!(a, b, epsilon = 1e-12);
    approx::assert_abs_diff_eq!(placed.signed_distance(&a, 1.0), 1e-9, epsilon = 1e-12);
}

#[test]
fn a_ball_added_first_keeps_its_own_radius() {
    // The per-particle radii were dropped when the scene's first particles brought them (the
    // list was only started for particles added after the first without one): a ball of
    // radius 0.1 dropped on the ground then came to rest at y = 0 instead of 0.1.
    let mut scene = Scene::new();
    scene.set_gravity(Vec3::new(0.0, -9.8, 0.0)).unwrap();
    scene
        .add_particles([
            Particle::new(Vec3::new(0.0, 0.5, 0.0)).with_radius(0.1),
            Particle::new(Vec3::new(1.0, 0.5, 0.0)),
        ])
        .unwrap();
    scene
        .add_collider(Collider::new(Shape::half_space(Vec3::y(), 0.0).unwrap()))
        .unwrap();
    assert_eq!((scene.radius(0), scene.radius(1)), (0.1, 0.0));
    let mut sim = Simulation::new(scene, VelocityVerlet::new());
    sim.advance(1e-3, 2000).unwrap();
    // At rest on the ground: the centre one radius up, within the contact skin (1e-9 m)
    // and what gravity pulls in over one step before the response (g dt^2 = 1e-5 m).
    let x = sim.state().positions();
    assert!((x[0].y - 0.1).abs() < 2e-5, "ball at {}", x[0].y);
    assert!(x[1].y.abs() < 2e-5, "point at {}", x[1].y);
}
