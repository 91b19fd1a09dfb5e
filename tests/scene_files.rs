//! Scene files: what a file says is the scene the engine steps (the benchmark cloth bit for
//! bit), a scene written and read back is the same scene, and a bad file is refused with its
//! line and key.

use std::path::Path;

use mote::integrate::IntegratorSpec;
use mote::problems;
use mote::scenefile::{self, OutputFormat, SceneFile};
use mote::{Scene, SceneFileError, Simulation, SymplecticEuler, Vec3};

fn scenes_dir() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/scenes")
}

fn parse(text: &str) -> Result<SceneFile, SceneFileError> {
    SceneFile::parse(text, "test.toml", &scenes_dir())
}

/// Every stored number of two scenes, bit for bit.
fn assert_same_scene(a: &Scene, b: &Scene) {
    let (sa, sb) = (a.initial_state(), b.initial_state());
    assert_eq!(sa.positions(), sb.positions());
    assert_eq!(sa.velocities(), sb.velocities());
    assert_eq!(a.masses(), b.masses());
    assert_eq!(a.inverse_masses(), b.inverse_masses());
    assert_eq!(a.gravity(), b.gravity());
    assert_eq!(a.drag().to_bits(), b.drag().to_bits());
    let springs = |s: &Scene| -> Vec<_> {
        s.springs()
            .map(|p| {
                (
                    p.a,
                    p.b,
                    p.stiffness.to_bits(),
                    p.damping.to_bits(),
                    p.rest_length.map(f64::to_bits),
                )
            })
            .collect()
    };
    assert_eq!(springs(a), springs(b));
    assert_eq!(a.collider_count(), b.collider_count());
    for i in 0..a.particle_count() {
        assert_eq!(
            a.radius(i).to_bits(),
            b.radius(i).to_bits(),
            "radius of {i}"
        );
    }
}

/// The trajectories of two scenes under the same steps, bit for bit.
fn assert_same_run(a: Scene, b: Scene, dt: f64, steps: u64) {
    let mut sa = Simulation::new(a, SymplecticEuler::new());
    let mut sb = Simulation::new(b, SymplecticEuler::new());
    sa.advance(dt, steps).unwrap();
    sb.advance(dt, steps).unwrap();
    assert_eq!(sa.state().positions(), sb.state().positions());
    assert_eq!(sa.state().velocities(), sb.state().velocities());
}

#[test]
fn the_cloth_100_file_is_the_benchmark_cloth_bit_for_bit() {
    let file = SceneFile::read(scenes_dir().join("cloth-100.toml")).unwrap();
    let reference = problems::cloth(100, 1e3).unwrap();
    assert_eq!(
        (file.scene.particle_count(), file.scene.spring_count()),
        (10_000, 59_002)
    );
    assert_same_scene(&file.scene, &reference);
    assert!(matches!(
        file.integrator,
        Some(IntegratorSpec::BackwardEuler(_))
    ));
    assert_eq!(file.run.dt, Some(1.0 / 60.0));
    assert_eq!(file.run.duration, Some(0.5));
}

#[test]
fn the_cloth_on_sphere_file_steps_as_the_built_in_scene() {
    let file = SceneFile::read(scenes_dir().join("cloth_on_sphere.toml")).unwrap();
    let reference = problems::cloth_on_sphere(24, 1e3).unwrap();
    assert_same_scene(&file.scene, &reference);
    // Colliders included: the cloth falls onto the sphere within these steps.
    assert_same_run(file.scene, reference, 1e-4, 3000);
}

#[test]
fn a_scene_written_and_read_back_is_the_same_scene() {
    // Every kind of body, shape, material and motion, pins by region, per-particle radii.
    let text = r#"
[scene]
gravity = [0.1, -9.8, 0.3]
drag = 0.01
particle_radius = 0.001

[[particles]]
positions = [[0, 2, 0], [0.1, 2, 0], [0.3, 2.1, 0.2]]
velocities = [[1, 0, 0], [0, 0, 0], [0, 0, -1]]
mass = [0.1, 0.2, 0.3]
radius = [0.01, 0.0, 0.02]
pinned = [1]

[[cloth]]
n = [4, 5]
size = [0.3, 0.4]
origin = [1, 1, 1]
plane = "xy"
mass = 0.01
stiffness = 3e3
damping = 0.07
springs = ["structural", "bend"]

[[chain]]
count = 4
spacing = 0.1
direction = [1, 1, 0]
total_mass = 0.3
stiffness = 1e4
pin = [0, 3]

[[block]]
count = [2, 2, 2]
spacing = [0.1, 0.2, 0.3]
mass = 0.5
radius = 0.05

[[mesh]]
obj = "icosphere.obj"
scale = 0.1
position = [0, 3, 0]
mass = 0.01
stiffness = 500
damping = 0.01
pin = [0]

[[springs]]
pairs = [[0, 2], [2, 5]]
stiffness = [1e3, 2e3]
rest_length = 0.25

[[pin]]
min = [-0.01, 1.99, -0.01]
max = [0.01, 2.01, 0.01]

[[collider]]
shape = "half_space"
normal = [0, 2, 0.1]
offset = -1
material = { restitution = 0.4, friction = 0.3 }

[[collider]]
shape = "capsule"
a = [0, 0, 0]
b = [0, 1, 0]
radius = 0.1
position = [2, 0, 0]
rotation = [0.1, 0.2, 0.3]
velocity = [0, 0, 1]
angular_velocity = [0, 1, 0]
material = { sticky = true, friction = 1.0 }

[[collider]]
shape = "compound"
position = [-2, 0, 0]
parts = [
    { shape = "sphere", radius = 0.3, position = [0, 0.5, 0] },
    { shape = "cuboid", half_extents = [0.2, 0.2, 0.2], rotation = [0, 0.5, 0] },
    { shape = "cylinder", half_height = 0.3, radius = 0.1 },
    { shape = "convex_hull", points = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]] },
]

[[collider]]
shape = "trimesh"
obj = "icosphere.obj"
position = [0, -3, 0]

[[collider]]
shape = "height_field"
heights = [[0, 0.1], [0.2, 0]]
scale = [4, 1, 4]
position = [0, -5, 0]

[integrator]
name = "tsit5"
rtol = 1e-7
atol = [1e-10, 1e-8]
max_steps = 5000

[run]
dt = 0.01
duration = 0.2
record_every = 2

[output]
format = "npz"
vtk = true
"#;
    let file = parse(text).unwrap();
    let scene = &file.scene;
    assert_eq!(scene.particle_count(), 3 + 20 + 4 + 8 + 42);
    assert!(scene.is_pinned(0), "pinned by the region");
    assert!(scene.is_pinned(1) && !scene.is_pinned(2));
    assert!(
        scene.is_pinned(23) && scene.is_pinned(26),
        "the chain's ends"
    );
    assert!(scene.is_pinned(35), "the mesh's first vertex");
    assert_eq!(scene.radius(2), 0.02);
    assert_eq!(scene.radius(30), 0.05);
    assert_eq!(scene.radius(40), 0.001);
    assert_eq!(scene.collider_count(), 5);
    assert_eq!(file.output.format, OutputFormat::Npz);
    assert!(file.output.vtk && !file.output.ply);

    let written = file.to_toml().unwrap();
    let again = parse(&written).unwrap();
    assert_same_scene(&file.scene, &again.scene);
    assert_eq!(file.integrator, again.integrator);
    assert_eq!(file.run, again.run);
    assert_eq!(file.output, again.output);
    // The colliders too: the same trajectory through them (in 0.8 s the particles fall
    // onto the half-space at y = -1).
    assert_same_run(file.scene.clone(), again.scene, 1e-4, 8000);
    // And written twice, the same text.
    assert_eq!(parse(&written).unwrap().to_toml().unwrap(), written);
}

#[test]
fn a_scene_built_in_code_writes_and_reads_back() {
    let scene = problems::cloth_on_sphere(6, 2e3).unwrap();
    let text = scenefile::to_toml(&scene).unwrap();
    let back = parse(&text).unwrap();
    assert_same_scene(&scene, &back.scene);
    assert_eq!(back.integrator, None);
    assert_same_run(scene, back.scene, 1e-4, 2000);
}

#[test]
fn a_chain_from_a_file_hangs_at_its_static_equilibrium() {
    // 5 particles of 20 g below a pinned one, k = 50 N: statics give each spring's stretch,
    // (weight carried)/k (problems::chain_equilibrium). Heavy damping and backward Euler
    // reach it; 1e-9 m is far below the 1e-3 m stretches and above the Newton tolerance.
    let text = r#"
[scene]
gravity = [0.0, -9.8, 0.0]
[[chain]]
count = 6
spacing = 0.1
mass = 0.02
stiffness = 50
damping = 2.0
[integrator]
name = "backward_euler"
position_tolerance = 1e-9
"#;
    let file = parse(text).unwrap();
    let mut sim = file.simulation();
    sim.advance(0.01, 3000).unwrap();
    let expected = problems::chain_equilibrium(5, 50.0, 0.02, 0.1);
    for (x, e) in sim.state().positions().iter().zip(&expected) {
        assert!((x - e).norm() < 1e-9, "{x:?} against {e:?}");
    }
}

#[test]
fn every_example_scene_loads_and_steps() {
    let mut names = Vec::new();
    for entry in std::fs::read_dir(scenes_dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let file = SceneFile::read(&path).unwrap_or_else(|e| panic!("{e}"));
            let mut sim = file.simulation();
            let dt = file.run.dt.expect("each example gives dt");
            assert!(file.run.duration.is_some());
            if file.scene.particle_count() <= 1000 {
                sim.advance(dt, 3)
                    .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            }
            names.push(path.file_name().unwrap().to_string_lossy().into_owned());
        }
    }
    names.sort();
    assert_eq!(
        names,
        [
            "bouncing_balls.toml",
            "cloth-100.toml",
            "cloth_on_sphere.toml",
            "mesh_on_height_field.toml",
            "stiff_chain.toml"
        ]
    );
}

/// The error of a bad file: its line, key and reason.
fn refused(text: &str) -> (usize, String, String) {
    match parse(text) {
        Err(SceneFileError::Invalid {
            path,
            line,
            key,
            reason,
            ..
        }) => {
            assert_eq!(path, "test.toml");
            (line, key, reason)
        }
        other => panic!("expected an invalid file, got {other:?}"),
    }
}

#[test]
fn a_bad_file_is_refused_at_its_line_and_key() {
    let chain = "[[chain]]\ncount = 3\nspacing = 0.1\nmass = 1\nstiffness = 1\n";
    // An unknown key.
    let (line, key, reason) = refused(&format!("{chain}stifness = 2\n"));
    assert_eq!((line, key.as_str()), (6, "chain[0].stifness"));
    assert!(reason.contains("unknown field `stifness`"), "{reason}");
    // A wrong type.
    let (line, key, _) = refused("[scene]\ngravity = \"down\"\n");
    assert_eq!((line, key.as_str()), (2, "scene.gravity"));
    // A bad value, at its own line.
    let (line, key, reason) = refused(&chain.replace("spacing = 0.1", "spacing = -0.1"));
    assert_eq!((line, key.as_str()), (3, "chain[0].spacing"));
    assert!(reason.contains("> 0"), "{reason}");
    let (line, key, _) = refused("[[particles]]\npositions = [[0, 0, nan]]\n");
    assert_eq!((line, key.as_str()), (2, "particles[0].positions[0][2]"));
    // A value the scene refuses, at its table's line.
    let (line, key, reason) = refused(&format!(
        "{chain}\n[[springs]]\npairs = [[0, 7]]\nstiffness = 1\n"
    ));
    assert_eq!((line, key.as_str()), (7, "springs[0]"));
    assert!(reason.contains("out of range"), "{reason}");
    let (line, key, _) = refused(&format!("{chain}pin = [3]\n"));
    assert_eq!((line, key.as_str()), (1, "chain[0].pin"));
    let (_, key, reason) = refused(&format!(
        "{chain}\n[[pin]]\nmin = [5, 5, 5]\nmax = [6, 6, 6]\n"
    ));
    assert_eq!(key, "pin[0]");
    assert!(reason.contains("no particle"), "{reason}");
    // Shapes: a parameter the shape does not take, one it misses, a missing file.
    let (_, key, _) = refused("[[collider]]\nshape = \"sphere\"\nradius = 1\nnormal = [0, 1, 0]\n");
    assert_eq!(key, "collider[0].normal");
    let (_, key, _) = refused("[[collider]]\nshape = \"capsule\"\nradius = 1\na = [0, 0, 0]\n");
    assert_eq!(key, "collider[0].b");
    let (_, key, reason) = refused("[[mesh]]\nobj = \"missing.obj\"\nmass = 1\nstiffness = 1\n");
    assert_eq!(key, "mesh[0].obj");
    assert!(reason.contains("missing.obj"), "{reason}");
    let (_, key, reason) =
        refused("[[collider]]\nshape = \"sphere\"\nradius = 1\nmaterial = { restitution = 1.5 }\n");
    assert_eq!(key, "collider[0]");
    assert!(reason.contains("restitution"), "{reason}");
    // The integrator: an unknown name, an option it has not.
    let (line, key, reason) = refused("[integrator]\nname = \"rk5\"\n");
    assert_eq!((line, key.as_str()), (2, "integrator.name"));
    assert!(reason.contains("\"rk4\""), "{reason}");
    let (line, key, _) = refused("[integrator]\nname = \"rk4\"\nrtol = 1e-3\n");
    assert_eq!((line, key.as_str()), (3, "integrator.rtol"));
    // Counts beyond a scene, or beyond memory: an error, not an abort.
    let (_, key, reason) =
        refused("[[block]]\ncount = [1000000, 1000000, 1000000]\nspacing = 1\nmass = 1\n");
    assert_eq!(key, "block[0].count");
    assert!(
        reason.contains("more particles than a scene holds"),
        "{reason}"
    );
    let (_, key, reason) = refused("[[cloth]]\nn = 60000\nmass = 1\nstiffness = 1\n");
    assert_eq!(key, "cloth[0].n");
    assert!(reason.contains("memory"), "{reason}");
    // TOML syntax.
    let (line, key, _) = refused("[scene]\ngravity = [0, -9.8\n");
    assert_eq!((line, key.as_str()), (2, ""));
    // A missing file.
    let missing = SceneFile::read("no/such/scene.toml").unwrap_err();
    assert!(matches!(missing, SceneFileError::Io { .. }), "{missing}");
    assert!(missing.to_string().starts_with("no/such/scene.toml: "));
}

#[test]
fn a_scene_with_a_user_force_cannot_be_written() {
    #[derive(Debug)]
    struct Wind;
    impl mote::Force for Wind {
        fn add_forces(
            &self,
            _: f64,
            _: &[Vec3],
            _: &[Vec3],
            f: &mut [Vec3],
        ) -> Result<(), mote::ForceError> {
            for f in f {
                f.x += 1.0;
            }
            Ok(())
        }
    }
    let mut scene = problems::cloth(3, 1.0).unwrap();
    scene.add_force(Wind).unwrap();
    assert!(matches!(
        scenefile::to_toml(&scene),
        Err(SceneFileError::Unrepresentable { .. })
    ));
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(
        std::env::var("MOTE_FUZZ_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(256)
    ))]

    /// A scene file with a few bytes changed (anywhere: keys, numbers, brackets) is read or
    /// refused with an error, never a panic.
    #[test]
    fn a_damaged_file_is_read_or_refused_never_a_panic(
        edits in proptest::collection::vec((0usize..100_000, 0u8..128), 1..4)
    ) {
        let text = std::fs::read_to_string(scenes_dir().join("bouncing_balls.toml")).unwrap();
        let mut bytes = text.into_bytes();
        for (at, byte) in edits {
            let at = at % bytes.len();
            bytes[at] = byte;
        }
        let text = String::from_utf8_lossy(&bytes);
        if let Ok(file) = parse(&text) {
            // Whatever it read is a scene the engine takes.
            let mut sim = file.simulation();
            let _ = sim.step(1e-3);
        }
    }
}

/// `reuse_factor` in `[integrator]`: taken by backward Euler, written back (and written only
/// when set, so files without it read and write as before), refused for a method that solves
/// no system, at its line.
#[test]
fn an_integrator_table_takes_reuse_factor() {
    let text = "[[chain]]\ncount = 3\nspacing = 0.1\nmass = 1\nstiffness = 10\n\n[integrator]\nname = \"backward_euler\"\nreuse_factor = true\n";
    let file = parse(text).unwrap();
    let newton = file
        .integrator
        .and_then(|s| s.newton())
        .expect("Newton options");
    assert!(newton.reuse_factor);
    let written = file.to_toml().unwrap();
    assert!(written.contains("reuse_factor = true"), "{written}");
    let again = parse(&written).unwrap();
    assert_eq!(file.integrator, again.integrator);
    let plain = parse(&text.replace("reuse_factor = true\n", "")).unwrap();
    assert!(!plain.to_toml().unwrap().contains("reuse_factor"));
    let (line, key, reason) = refused(&text.replace("backward_euler", "symplectic_euler"));
    assert_eq!((line, key.as_str()), (9, "integrator.reuse_factor"));
    assert!(reason.contains("implicit"), "{reason}");
}
