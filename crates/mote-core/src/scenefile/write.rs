//! From a [`SceneFile`] to TOML text: every particle and spring listed (`[[particles]]`,
//! `[[springs]]`), the colliders by their shapes' arguments, then the settings. Numbers are
//! written so that they read back to the same bits.

use toml::{Table, Value};

use super::{OutputFormat, SceneFile, SceneFileError};
use crate::collision::{Collider, Response, ShapeParams};
use crate::integrate::{IntegratorSpec, NewtonOptions};
use crate::math::{Real, Vec3};
use crate::scene::Scene;

fn num(v: Real) -> Value {
    Value::Float(v)
}

fn vec3(v: &Vec3) -> Value {
    Value::Array(vec![num(v.x), num(v.y), num(v.z)])
}

fn list<T>(items: impl IntoIterator<Item = T>, f: impl Fn(T) -> Value) -> Value {
    Value::Array(items.into_iter().map(f).collect())
}

/// One number if all are equal, else the list.
fn per_item(values: &[Real]) -> Value {
    match values.first() {
        Some(&first) if values.iter().all(|v| v.to_bits() == first.to_bits()) => num(first),
        _ => list(values.iter().copied(), num),
    }
}

fn index(i: usize) -> Value {
    Value::Integer(i as i64)
}

pub(super) fn file(file: &SceneFile) -> Result<String, SceneFileError> {
    let mut root = Table::new();
    let scene = &file.scene;
    if scene.force_count() > 0 {
        return Err(SceneFileError::Unrepresentable {
            reason: format!(
                "it has {} user force(s), which a file cannot describe",
                scene.force_count()
            ),
        });
    }
    let mut settings = Table::new();
    settings.insert("gravity".into(), vec3(&scene.gravity()));
    settings.insert("drag".into(), num(scene.drag()));
    settings.insert("particle_radius".into(), num(scene.particle_radius()));
    root.insert("scene".into(), Value::Table(settings));
    if scene.particle_count() > 0 {
        root.insert("particles".into(), Value::Array(vec![particles(scene)]));
    }
    if scene.spring_count() > 0 {
        root.insert("springs".into(), Value::Array(vec![springs(scene)]));
    }
    if scene.collider_count() > 0 {
        let colliders = scene
            .colliders()
            .iter()
            .map(|c| Value::Table(collider(c)))
            .collect();
        root.insert("collider".into(), Value::Array(colliders));
    }
    if let Some(spec) = &file.integrator {
        root.insert("integrator".into(), Value::Table(integrator(spec)));
    }
    let mut run = Table::new();
    if let Some(dt) = file.run.dt {
        run.insert("dt".into(), num(dt));
    }
    if let Some(duration) = file.run.duration {
        run.insert("duration".into(), num(duration));
    }
    if file.run.record_every != 1 {
        run.insert("record_every".into(), index(file.run.record_every));
    }
    if !run.is_empty() {
        root.insert("run".into(), Value::Table(run));
    }
    let o = &file.output;
    if o.format != OutputFormat::Auto || o.vtk || o.ply || o.render {
        let mut output = Table::new();
        output.insert("format".into(), Value::String(o.format.name().into()));
        output.insert("vtk".into(), Value::Boolean(o.vtk));
        output.insert("ply".into(), Value::Boolean(o.ply));
        output.insert("render".into(), Value::Boolean(o.render));
        root.insert("output".into(), Value::Table(output));
    }
    toml::to_string_pretty(&root).map_err(|e| SceneFileError::Unrepresentable {
        reason: e.to_string(),
    })
}

fn particles(scene: &Scene) -> Value {
    let state = scene.initial_state();
    let n = scene.particle_count();
    let mut t = Table::new();
    t.insert("positions".into(), list(state.positions(), vec3));
    if state.velocities().iter().any(|v| *v != Vec3::zeros()) {
        t.insert("velocities".into(), list(state.velocities(), vec3));
    }
    t.insert("mass".into(), per_item(scene.masses()));
    let radii: Vec<Real> = (0..n).map(|i| scene.radius(i)).collect();
    if radii
        .iter()
        .any(|r| r.to_bits() != scene.particle_radius().to_bits())
    {
        t.insert("radius".into(), per_item(&radii));
    }
    let pinned: Vec<usize> = (0..n).filter(|&i| scene.is_pinned(i)).collect();
    if !pinned.is_empty() {
        t.insert("pinned".into(), list(pinned, index));
    }
    Value::Table(t)
}

fn springs(scene: &Scene) -> Value {
    let all: Vec<_> = scene.springs().collect();
    let mut t = Table::new();
    t.insert(
        "pairs".into(),
        list(&all, |s| Value::Array(vec![index(s.a), index(s.b)])),
    );
    let k: Vec<Real> = all.iter().map(|s| s.stiffness).collect();
    let c: Vec<Real> = all.iter().map(|s| s.damping).collect();
    let l: Vec<Real> = all
        .iter()
        .map(|s| s.rest_length.unwrap_or(Real::NAN))
        .collect();
    t.insert("stiffness".into(), per_item(&k));
    t.insert("damping".into(), per_item(&c));
    t.insert("rest_length".into(), per_item(&l));
    Value::Table(t)
}

/// A shape's name and arguments, into `t`.
fn shape(params: &ShapeParams, t: &mut Table) {
    let mut put = |key: &str, value: Value| {
        t.insert(key.into(), value);
    };
    match params {
        ShapeParams::HalfSpace { normal, offset } => {
            put("shape", Value::String("half_space".into()));
            put("normal", vec3(normal));
            put("offset", num(*offset));
        }
        ShapeParams::Sphere { radius } => {
            put("shape", Value::String("sphere".into()));
            put("radius", num(*radius));
        }
        ShapeParams::Cuboid { half_extents } => {
            put("shape", Value::String("cuboid".into()));
            put("half_extents", vec3(half_extents));
        }
        ShapeParams::Capsule { a, b, radius } => {
            put("shape", Value::String("capsule".into()));
            put("a", vec3(a));
            put("b", vec3(b));
            put("radius", num(*radius));
        }
        ShapeParams::Cylinder {
            half_height,
            radius,
        } => {
            put("shape", Value::String("cylinder".into()));
            put("half_height", num(*half_height));
            put("radius", num(*radius));
        }
        ShapeParams::ConvexHull { points } => {
            put("shape", Value::String("convex_hull".into()));
            put("points", list(points, vec3));
        }
        ShapeParams::TriMesh {
            vertices,
            triangles,
        } => {
            put("shape", Value::String("trimesh".into()));
            put("vertices", list(vertices, vec3));
            put(
                "triangles",
                list(triangles, |t| {
                    Value::Array(t.iter().map(|&i| index(i)).collect())
                }),
            );
        }
        ShapeParams::HeightField { heights, scale } => {
            put("shape", Value::String("height_field".into()));
            put(
                "heights",
                list(heights, |row| list(row.iter().copied(), num)),
            );
            put("scale", vec3(scale));
        }
        ShapeParams::Compound { parts } => {
            put("shape", Value::String("compound".into()));
            let parts = parts
                .iter()
                .map(|(position, rotation, part)| {
                    let mut p = Table::new();
                    shape(part.params(), &mut p);
                    p.insert("position".into(), vec3(position));
                    p.insert("rotation".into(), vec3(rotation));
                    Value::Table(p)
                })
                .collect();
            put("parts", Value::Array(parts));
        }
    }
}

pub(super) fn collider(c: &Collider) -> Table {
    let mut t = Table::new();
    shape(c.shape().params(), &mut t);
    t.insert("position".into(), vec3(&c.position()));
    t.insert("rotation".into(), vec3(&c.rotation()));
    let (velocity, spin) = c.motion();
    if c.is_kinematic() {
        t.insert("velocity".into(), vec3(&velocity));
        t.insert("angular_velocity".into(), vec3(&spin));
    }
    let m = c.material();
    let mut material = Table::new();
    match m.response {
        Response::Sticky => {
            material.insert("sticky".into(), Value::Boolean(true));
        }
        Response::Restitution(e) => {
            material.insert("restitution".into(), num(e));
        }
    }
    material.insert("friction".into(), num(m.friction));
    t.insert("material".into(), Value::Table(material));
    t
}

fn integrator(spec: &IntegratorSpec) -> Table {
    let mut t = Table::new();
    t.insert("name".into(), Value::String(spec.name().into()));
    if let Some(o) = spec.adaptive() {
        t.insert("rtol".into(), num(o.tolerance.rtol));
        t.insert(
            "atol".into(),
            Value::Array(vec![
                num(o.tolerance.atol_position),
                num(o.tolerance.atol_velocity),
            ]),
        );
        t.insert(
            "max_steps".into(),
            Value::Integer(o.max_steps.min(i64::MAX as u64) as i64),
        );
    }
    if let Some(n) = spec.newton() {
        if n == NewtonOptions::linearized() {
            t.insert("linearized".into(), Value::Boolean(true));
            return t;
        }
        t.insert("position_tolerance".into(), num(n.position_tolerance));
        t.insert("max_iterations".into(), index(n.max_iterations));
        t.insert("line_search".into(), Value::Boolean(n.line_search));
        if n.reuse_factor {
            t.insert("reuse_factor".into(), Value::Boolean(true));
        }
    }
    t
}
