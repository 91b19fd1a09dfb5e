//! From the file's tables to a [`Scene`]: the generators, the pins, the colliders, the
//! integrator. An error names the table (and key) it comes from, at the table's line.

use std::ops::Range;
use std::path::Path;

use toml::Spanned;

use super::raw::{
    Count, NonNegative, PerItem, Point, Positive, RawBlock, RawChain, RawCloth, RawCollider,
    RawFile, RawIntegrator, RawMaterial, RawMesh, RawParticles, RawPin, RawSprings,
};
use super::{OutputFormat, OutputSettings, RunSettings, SceneFile, SceneFileError, Source};
use crate::collision::{Collider, Material, Shape};
use crate::forces::spring::MAX_PARTICLES;
use crate::integrate::{INTEGRATORS, IntegratorSpec, NewtonOptions};
use crate::math::{Real, Vec3};
use crate::scene::{Particle, Scene, Spring};

/// What one body adds: its particles and its springs (indices within the body).
struct Body {
    particles: Vec<Particle>,
    springs: Vec<Spring>,
}

/// Where a table is: its span and its key (`"cloth[1]"`).
struct Place<'s, 'a> {
    source: &'s Source<'a>,
    span: Range<usize>,
    key: String,
}

impl Place<'_, '_> {
    /// An error about the table's `field` (the table itself when empty).
    fn error(&self, field: &str, reason: impl Into<String>) -> SceneFileError {
        let key = if field.is_empty() {
            self.key.clone()
        } else {
            format!("{}.{field}", self.key)
        };
        self.source.at(self.span.clone(), &key, reason)
    }
}

pub(super) fn file(
    source: &Source,
    raw: RawFile,
    base: &Path,
) -> Result<SceneFile, SceneFileError> {
    let mut scene = Scene::new();
    let settings = Place {
        source,
        span: 0..0,
        key: "scene".into(),
    };
    let fail = |field: &str, e: crate::SceneError| settings.error(field, e.to_string());
    if let Some(g) = raw.scene.gravity {
        scene.set_gravity(g.0).map_err(|e| fail("gravity", e))?;
    }
    if let Some(d) = raw.scene.drag {
        scene.set_drag(d.0).map_err(|e| fail("drag", e))?;
    }
    if let Some(r) = raw.scene.particle_radius {
        scene
            .set_particle_radius(r.0)
            .map_err(|e| fail("particle_radius", e))?;
    }

    // The bodies, in the order they appear in the file.
    type Make<'r> = Box<dyn FnOnce(&Place) -> Result<Body, SceneFileError> + 'r>;
    let mut bodies: Vec<(Range<usize>, String, Make)> = Vec::new();
    fn collect<'r, T: 'r>(
        bodies: &mut Vec<(Range<usize>, String, Make<'r>)>,
        kind: &str,
        tables: Vec<Spanned<T>>,
        make: impl Fn(&Place, T) -> Result<Body, SceneFileError> + Copy + 'r,
    ) {
        for (i, table) in tables.into_iter().enumerate() {
            let span = table.span();
            let value = table.into_inner();
            bodies.push((
                span,
                format!("{kind}[{i}]"),
                Box::new(move |p| make(p, value)),
            ));
        }
    }
    collect(&mut bodies, "particles", raw.particles, particles);
    collect(&mut bodies, "cloth", raw.cloth, cloth);
    collect(&mut bodies, "chain", raw.chain, chain);
    collect(&mut bodies, "block", raw.block, block);
    collect(&mut bodies, "mesh", raw.mesh, move |p, m| mesh(p, m, base));
    bodies.sort_by_key(|(span, _, _)| span.start);
    for (span, key, make) in bodies {
        let place = Place { source, span, key };
        let body = make(&place)?;
        let offset = scene.particle_count();
        scene
            .add_particles(body.particles)
            .map_err(|e| place.error("", e.to_string()))?;
        let shifted = body.springs.into_iter().map(|mut s| {
            s.a += offset;
            s.b += offset;
            s
        });
        scene
            .add_springs(shifted)
            .map_err(|e| place.error("", e.to_string()))?;
    }

    for (i, table) in raw.springs.into_iter().enumerate() {
        let place = Place {
            source,
            span: table.span(),
            key: format!("springs[{i}]"),
        };
        let list = springs(&place, table.into_inner())?;
        scene
            .add_springs(list)
            .map_err(|e| place.error("", e.to_string()))?;
    }
    for (i, table) in raw.pin.into_iter().enumerate() {
        let place = Place {
            source,
            span: table.span(),
            key: format!("pin[{i}]"),
        };
        for p in pins(&place, table.into_inner(), &scene)? {
            scene.pin(p).map_err(|e| place.error("", e.to_string()))?;
        }
    }
    for (i, table) in raw.collider.into_iter().enumerate() {
        let place = Place {
            source,
            span: table.span(),
            key: format!("collider[{i}]"),
        };
        let c = collider(&place, table.into_inner(), base)?;
        scene
            .add_collider(c)
            .map_err(|e| place.error("", e.to_string()))?;
    }

    let integrator = match raw.integrator {
        Some(table) => Some(integrator(source, table)?),
        None => None,
    };
    let format = match raw.output.format {
        None => OutputFormat::Auto,
        Some(f) => match f.get_ref().as_str() {
            "auto" => OutputFormat::Auto,
            "hdf5" => OutputFormat::Hdf5,
            "npz" => OutputFormat::Npz,
            other => {
                return Err(source.at(
                    f.span(),
                    "output.format",
                    format!("unknown format {other:?}; expected \"auto\", \"hdf5\" or \"npz\""),
                ));
            }
        },
    };
    Ok(SceneFile {
        scene,
        integrator,
        run: RunSettings {
            dt: raw.run.dt.map(|v| v.0),
            duration: raw.run.duration.map(|v| v.0),
            record_every: raw.run.record_every.map_or(1, |c| c.0),
        },
        output: OutputSettings {
            format,
            vtk: raw.output.vtk,
            ply: raw.output.ply,
            render: raw.output.render,
        },
    })
}

/// `count` (none when it overflowed) if a body of that many particles and `springs_each`
/// springs per particle can be had: at most a scene's particles, and memory for them (asked
/// for, then given back, so that a huge count is an error naming `field`, not an abort).
fn room(
    place: &Place,
    field: &str,
    count: Option<usize>,
    springs_each: usize,
) -> Result<usize, SceneFileError> {
    let count = count.filter(|&c| c <= MAX_PARTICLES).ok_or_else(|| {
        place.error(
            field,
            format!("more particles than a scene holds ({MAX_PARTICLES})"),
        )
    })?;
    let fits = Vec::<Particle>::new().try_reserve_exact(count).is_ok()
        && Vec::<Spring>::new()
            .try_reserve_exact(count.saturating_mul(springs_each))
            .is_ok();
    if !fits {
        return Err(place.error(
            field,
            format!("{count} particles need more memory than can be had"),
        ));
    }
    Ok(count)
}

/// The mass of each of `count` particles: `mass` each, or `total_mass` shared.
fn each_mass(
    place: &Place,
    mass: Option<Positive>,
    total: Option<Positive>,
    count: usize,
) -> Result<Real, SceneFileError> {
    match (mass, total) {
        (Some(m), None) => Ok(m.0),
        (None, Some(t)) => Ok(t.0 / count as Real),
        (Some(_), Some(_)) => Err(place.error("mass", "give mass or total_mass, not both")),
        (None, None) => Err(place.error(
            "mass",
            "missing: give mass (per particle, kg) or total_mass (kg)",
        )),
    }
}

/// A generated particle: at `x` with the body's velocity and radius.
fn particle(x: Vec3, mass: Real, velocity: Option<Point>, radius: Option<NonNegative>) -> Particle {
    let p = Particle::new(x)
        .with_mass(mass)
        .with_velocity(velocity.map_or(Vec3::zeros(), |v| v.0));
    match radius {
        Some(r) => p.with_radius(r.0),
        None => p,
    }
}

/// Pins the body's particles `pins` (indices within it).
fn pin_local(place: &Place, body: &mut Body, pins: &[usize]) -> Result<(), SceneFileError> {
    let count = body.particles.len();
    for &p in pins {
        let particle = body.particles.get_mut(p).ok_or_else(|| {
            place.error(
                "pin",
                format!("particle {p} is out of range: the body has {count} particles"),
            )
        })?;
        particle.pinned = true;
    }
    Ok(())
}

/// The length of a per-item list must be the item count.
fn per_item<T: Copy>(
    place: &Place,
    field: &str,
    value: &PerItem<T>,
    count: usize,
    items: &str,
) -> Result<(), SceneFileError> {
    match value.len() {
        Some(n) if n != count => Err(place.error(
            field,
            format!("has {n} values for {count} {items}: give one value or one per {items}"),
        )),
        _ => Ok(()),
    }
}

fn particles(place: &Place, raw: RawParticles) -> Result<Body, SceneFileError> {
    let count = raw.positions.len();
    if let Some(v) = &raw.velocities {
        if v.len() != count {
            return Err(place.error(
                "velocities",
                format!("has {} entries for {count} positions", v.len()),
            ));
        }
    }
    let mass = raw.mass.unwrap_or(PerItem::All(Positive(1.0)));
    per_item(place, "mass", &mass, count, "particles")?;
    if let Some(r) = &raw.radius {
        per_item(place, "radius", r, count, "particles")?;
    }
    let particles = (0..count)
        .map(|i| {
            let velocity = raw.velocities.as_ref().map(|v| v[i]);
            let radius = raw.radius.as_ref().map(|r| r.get(i));
            particle(raw.positions[i].0, mass.get(i).0, velocity, radius)
        })
        .collect();
    let mut body = Body {
        particles,
        springs: Vec::new(),
    };
    pin_local(place, &mut body, &raw.pinned).map_err(|e| rename(e, "pin", "pinned"))?;
    Ok(body)
}

/// The same error about another key.
fn rename(e: SceneFileError, from: &str, to: &str) -> SceneFileError {
    match e {
        SceneFileError::Invalid {
            path,
            line,
            column,
            key,
            reason,
        } => SceneFileError::Invalid {
            path,
            line,
            column,
            key: key.replace(&format!(".{from}"), &format!(".{to}")),
            reason,
        },
        other => other,
    }
}

/// One count or two.
fn pair<T: Copy>(place: &Place, field: &str, value: &PerItem<T>) -> Result<[T; 2], SceneFileError> {
    match value {
        PerItem::All(v) => Ok([*v, *v]),
        PerItem::Each(list) if list.len() == 2 => Ok([list[0], list[1]]),
        PerItem::Each(list) => {
            Err(place.error(field, format!("give one value or two, got {}", list.len())))
        }
    }
}

fn cloth(place: &Place, raw: RawCloth) -> Result<Body, SceneFileError> {
    let [Count(n1), Count(n2)] = pair(place, "n", &raw.n)?;
    if n1 < 2 || n2 < 2 {
        return Err(place.error(
            "n",
            format!("a cloth needs at least 2 x 2 particles, got {n1} x {n2}"),
        ));
    }
    let [Positive(s1), Positive(s2)] = pair(
        place,
        "size",
        &raw.size.unwrap_or(PerItem::All(Positive(1.0))),
    )?;
    let (u, w) = match raw.plane.as_deref().unwrap_or("xz") {
        "xz" => (Vec3::x(), Vec3::z()),
        "xy" => (Vec3::x(), Vec3::y()),
        "yz" => (Vec3::y(), Vec3::z()),
        other => {
            return Err(place.error(
                "plane",
                format!("unknown plane {other:?}; expected \"xz\", \"xy\" or \"yz\""),
            ));
        }
    };
    let count = room(place, "n", n1.checked_mul(n2), 6)?;
    let mass = each_mass(place, raw.mass, raw.total_mass, count)?;
    let origin = raw.origin.map_or(Vec3::zeros(), |o| o.0);
    let (h1, h2) = (s1 / (n1 - 1) as Real, s2 / (n2 - 1) as Real);
    let particles = (0..count)
        .map(|p| {
            let (i, j) = (p / n2, p % n2);
            let x = origin + u * (i as Real * h1) + w * (j as Real * h2);
            particle(x, mass, raw.velocity, raw.radius)
        })
        .collect();
    let kinds = raw
        .springs
        .unwrap_or_else(|| vec!["structural".into(), "shear".into(), "bend".into()]);
    let mut has = [false; 3];
    for kind in &kinds {
        match kind.as_str() {
            "structural" => has[0] = true,
            "shear" => has[1] = true,
            "bend" => has[2] = true,
            other => {
                return Err(place.error(
                    "springs",
                    format!(
                        "unknown kind {other:?}; expected \"structural\", \"shear\" or \"bend\""
                    ),
                ));
            }
        }
    }
    let k = raw.stiffness.0;
    let c = raw.damping.map_or(0.0, |d| d.0);
    let id = |i: usize, j: usize| i * n2 + j;
    let mut springs = Vec::new();
    for i in 0..n1 {
        for j in 0..n2 {
            let mut link = |a: usize, b: usize| {
                springs.push(Spring::new(a.min(b), a.max(b), k).with_damping(c));
            };
            if has[0] && i + 1 < n1 {
                link(id(i, j), id(i + 1, j));
            }
            if has[0] && j + 1 < n2 {
                link(id(i, j), id(i, j + 1));
            }
            if has[1] && i + 1 < n1 && j + 1 < n2 {
                link(id(i, j), id(i + 1, j + 1));
                link(id(i + 1, j), id(i, j + 1));
            }
            if has[2] && i + 2 < n1 {
                link(id(i, j), id(i + 2, j));
            }
            if has[2] && j + 2 < n2 {
                link(id(i, j), id(i, j + 2));
            }
        }
    }
    // By endpoints: the order the force sweep wants, and `problems::cloth`'s.
    springs.sort_by_key(|s| (s.a, s.b));
    let mut body = Body { particles, springs };
    let mut pins = Vec::with_capacity(raw.pin.len());
    for [i, j] in raw.pin {
        if i >= n1 || j >= n2 {
            return Err(place.error(
                "pin",
                format!("grid point [{i}, {j}] is outside the {n1} x {n2} grid"),
            ));
        }
        pins.push(id(i, j));
    }
    pin_local(place, &mut body, &pins)?;
    Ok(body)
}

fn chain(place: &Place, raw: RawChain) -> Result<Body, SceneFileError> {
    let count = room(place, "count", Some(raw.count.0), 1)?;
    let mass = each_mass(place, raw.mass, raw.total_mass, count)?;
    let direction = raw.direction.map_or(-Vec3::y(), |d| d.0);
    let norm = direction.norm();
    if !(norm > 0.0 && norm.is_finite()) {
        return Err(place.error("direction", "must be a non-zero vector"));
    }
    let direction = if norm == 1.0 {
        direction
    } else {
        direction / norm
    };
    let start = raw.start.map_or(Vec3::zeros(), |s| s.0);
    let spacing = raw.spacing.0;
    let particles = (0..count)
        .map(|i| {
            particle(
                start + direction * (i as Real * spacing),
                mass,
                raw.velocity,
                raw.radius,
            )
        })
        .collect();
    let k = raw.stiffness.0;
    let c = raw.damping.map_or(0.0, |d| d.0);
    let springs = (1..count)
        .map(|i| {
            Spring::new(i - 1, i, k)
                .with_damping(c)
                .with_rest_length(spacing)
        })
        .collect();
    let mut body = Body { particles, springs };
    pin_local(place, &mut body, &raw.pin.unwrap_or_else(|| vec![0]))?;
    Ok(body)
}

fn block(place: &Place, raw: RawBlock) -> Result<Body, SceneFileError> {
    let [nx, ny, nz] = raw.count.map(|c| c.0);
    let spacing = match &raw.spacing {
        PerItem::All(s) => Vec3::repeat(s.0),
        PerItem::Each(list) if list.len() == 3 => Vec3::new(list[0].0, list[1].0, list[2].0),
        PerItem::Each(list) => {
            return Err(place.error(
                "spacing",
                format!("give one spacing or three, got {}", list.len()),
            ));
        }
    };
    let count = room(
        place,
        "count",
        nx.checked_mul(ny).and_then(|c| c.checked_mul(nz)),
        0,
    )?;
    let mass = each_mass(place, raw.mass, raw.total_mass, count)?;
    let origin = raw.origin.map_or(Vec3::zeros(), |o| o.0);
    let mut particles = Vec::with_capacity(count);
    for i in 0..nx {
        for j in 0..ny {
            for k in 0..nz {
                let offset = Vec3::new(i as Real, j as Real, k as Real).component_mul(&spacing);
                particles.push(particle(origin + offset, mass, raw.velocity, raw.radius));
            }
        }
    }
    Ok(Body {
        particles,
        springs: Vec::new(),
    })
}

fn mesh(place: &Place, raw: RawMesh, base: &Path) -> Result<Body, SceneFileError> {
    let (vertices, triangles) =
        Shape::read_obj(base.join(&raw.obj)).map_err(|e| place.error("obj", e.to_string()))?;
    if vertices.is_empty() {
        return Err(place.error("obj", format!("{} has no vertices", raw.obj)));
    }
    let mass = each_mass(place, raw.mass, raw.total_mass, vertices.len())?;
    let position = raw.position.map_or(Vec3::zeros(), |p| p.0);
    let scale = raw.scale.map_or(1.0, |s| s.0);
    let particles = vertices
        .iter()
        .map(|v| particle(position + v * scale, mass, raw.velocity, raw.radius))
        .collect();
    let mut edges = crate::collision::shape::edges(&triangles);
    edges.dedup();
    let k = raw.stiffness.0;
    let c = raw.damping.map_or(0.0, |d| d.0);
    let springs = edges
        .into_iter()
        .map(|(a, b)| Spring::new(a, b, k).with_damping(c))
        .collect();
    let mut body = Body { particles, springs };
    pin_local(place, &mut body, &raw.pin)?;
    Ok(body)
}

fn springs(place: &Place, raw: RawSprings) -> Result<Vec<Spring>, SceneFileError> {
    let count = raw.pairs.len();
    per_item(place, "stiffness", &raw.stiffness, count, "pairs")?;
    if let Some(d) = &raw.damping {
        per_item(place, "damping", d, count, "pairs")?;
    }
    if let Some(l) = &raw.rest_length {
        per_item(place, "rest_length", l, count, "pairs")?;
    }
    Ok((0..count)
        .map(|i| {
            let [a, b] = raw.pairs[i];
            let s = Spring::new(a, b, raw.stiffness.get(i).0)
                .with_damping(raw.damping.as_ref().map_or(0.0, |d| d.get(i).0));
            match &raw.rest_length {
                Some(l) => s.with_rest_length(l.get(i).0),
                None => s,
            }
        })
        .collect())
}

fn pins(place: &Place, raw: RawPin, scene: &Scene) -> Result<Vec<usize>, SceneFileError> {
    match (raw.indices, raw.min, raw.max) {
        (Some(indices), None, None) => Ok(indices),
        (None, Some(lo), Some(hi)) => {
            let state = scene.initial_state();
            let inside: Vec<usize> = state
                .positions()
                .iter()
                .enumerate()
                .filter(|(_, x)| (0..3).all(|c| lo.0[c] <= x[c] && x[c] <= hi.0[c]))
                .map(|(i, _)| i)
                .collect();
            if inside.is_empty() {
                return Err(place.error("", "the region min..max holds no particle"));
            }
            Ok(inside)
        }
        _ => Err(place.error("", "give indices, or a region as min and max (both)")),
    }
}

/// The parameters each shape takes.
const SHAPE_PARAMETERS: &[(&str, &[&str])] = &[
    ("half_space", &["normal", "offset"]),
    ("sphere", &["radius"]),
    ("cuboid", &["half_extents"]),
    ("capsule", &["a", "b", "radius"]),
    ("cylinder", &["half_height", "radius"]),
    ("convex_hull", &["points"]),
    ("trimesh", &["vertices", "triangles", "obj"]),
    ("height_field", &["heights", "scale"]),
    ("compound", &["parts"]),
];

fn shape(place: &Place, raw: &RawCollider, base: &Path) -> Result<Shape, SceneFileError> {
    let name = raw.shape.get_ref().as_str();
    let Some((_, allowed)) = SHAPE_PARAMETERS.iter().find(|(n, _)| *n == name) else {
        let names: Vec<&str> = SHAPE_PARAMETERS.iter().map(|(n, _)| *n).collect();
        return Err(place.error(
            "shape",
            format!("unknown shape {name:?}; expected one of {names:?}"),
        ));
    };
    let given = [
        ("normal", raw.normal.is_some()),
        ("offset", raw.offset.is_some()),
        ("radius", raw.radius.is_some()),
        ("half_extents", raw.half_extents.is_some()),
        ("a", raw.a.is_some()),
        ("b", raw.b.is_some()),
        ("half_height", raw.half_height.is_some()),
        ("points", raw.points.is_some()),
        ("vertices", raw.vertices.is_some()),
        ("triangles", raw.triangles.is_some()),
        ("obj", raw.obj.is_some()),
        ("heights", raw.heights.is_some()),
        ("scale", raw.scale.is_some()),
        ("parts", raw.parts.is_some()),
    ];
    if let Some((extra, _)) = given.iter().find(|(p, on)| *on && !allowed.contains(p)) {
        return Err(place.error(
            extra,
            format!("a {name} does not take {extra}; it takes {allowed:?}"),
        ));
    }
    let need = |field: &str| place.error(field, format!("missing: a {name} needs {field}"));
    let v = |p: Option<Point>, field: &str| p.map(|p| p.0).ok_or_else(|| need(field));
    let r = |p: Option<Positive>, field: &str| p.map(|p| p.0).ok_or_else(|| need(field));
    let points = |p: &Option<Vec<Point>>, field: &str| {
        p.as_ref()
            .map(|list| list.iter().map(|p| p.0).collect::<Vec<_>>())
            .ok_or_else(|| need(field))
    };
    let made = match name {
        "half_space" => {
            Shape::half_space(v(raw.normal, "normal")?, raw.offset.map_or(0.0, |o| o.0))
        }
        "sphere" => Shape::sphere(r(raw.radius, "radius")?),
        "cuboid" => Shape::cuboid(v(raw.half_extents, "half_extents")?),
        "capsule" => Shape::capsule(v(raw.a, "a")?, v(raw.b, "b")?, r(raw.radius, "radius")?),
        "cylinder" => Shape::cylinder(r(raw.half_height, "half_height")?, r(raw.radius, "radius")?),
        "convex_hull" => Shape::convex_hull(&points(&raw.points, "points")?),
        "trimesh" => match (&raw.obj, &raw.vertices, &raw.triangles) {
            (Some(obj), None, None) => Shape::trimesh_from_obj(base.join(obj)),
            (None, Some(_), Some(triangles)) => {
                Shape::trimesh(&points(&raw.vertices, "vertices")?, triangles)
            }
            _ => {
                return Err(place.error(
                    "",
                    "a trimesh needs obj (a file), or vertices and triangles",
                ));
            }
        },
        "height_field" => {
            let heights = raw.heights.as_ref().ok_or_else(|| need("heights"))?;
            let heights: Vec<Vec<Real>> = heights
                .iter()
                .map(|row| row.iter().map(|h| h.0).collect())
                .collect();
            Shape::height_field(&heights, v(raw.scale, "scale")?)
        }
        _ => {
            let parts = raw.parts.as_ref().ok_or_else(|| need("parts"))?;
            let mut placed = Vec::with_capacity(parts.len());
            for (i, part) in parts.iter().enumerate() {
                let inner = Place {
                    source: place.source,
                    span: part.span(),
                    key: format!("{}.parts[{i}]", place.key),
                };
                let part = part.get_ref();
                for (field, on) in [
                    ("velocity", part.velocity.is_some()),
                    ("angular_velocity", part.angular_velocity.is_some()),
                    ("material", part.material.is_some()),
                ] {
                    if on {
                        return Err(inner.error(
                            field,
                            "a part moves and responds with its compound: give it on the collider",
                        ));
                    }
                }
                let position = part.position.map_or(Vec3::zeros(), |p| p.0);
                let rotation = part.rotation.map_or(Vec3::zeros(), |p| p.0);
                placed.push((position, rotation, shape(&inner, part, base)?));
            }
            Shape::compound(placed)
        }
    };
    made.map_err(|e| place.error("", e.to_string()))
}

fn material(place: &Place, raw: &RawMaterial) -> Result<Material, SceneFileError> {
    let base = match (raw.sticky, raw.restitution) {
        (true, Some(_)) => {
            return Err(place.error(
                "material",
                "a sticky surface has no restitution: give one of them",
            ));
        }
        (true, None) => Material::sticky(),
        (false, e) => Material::restitution(e.map_or(0.0, |e| e.0)),
    };
    Ok(base.with_friction(raw.friction.map_or(0.0, |f| f.0)))
}

fn collider(place: &Place, raw: RawCollider, base: &Path) -> Result<Collider, SceneFileError> {
    let shape = shape(place, &raw, base)?;
    let material = material(place, &raw.material.unwrap_or_default())?;
    let velocity = raw.velocity.map_or(Vec3::zeros(), |v| v.0);
    let spin = raw.angular_velocity.map_or(Vec3::zeros(), |v| v.0);
    Ok(Collider::new(shape)
        .at(raw.position.map_or(Vec3::zeros(), |p| p.0))
        .rotated(raw.rotation.map_or(Vec3::zeros(), |p| p.0))
        .moving(velocity, spin)
        .with_material(material))
}

fn integrator(
    source: &Source,
    table: Spanned<RawIntegrator>,
) -> Result<IntegratorSpec, SceneFileError> {
    let raw = table.into_inner();
    let name = raw.name.get_ref().as_str();
    let mut spec = IntegratorSpec::by_name(name).ok_or_else(|| {
        let names: Vec<&str> = INTEGRATORS.iter().map(|i| i.name).collect();
        source.at(
            raw.name.span(),
            "integrator.name",
            format!("unknown integrator {name:?}; expected one of {names:?}"),
        )
    })?;
    let refuse = |span: Range<usize>, key: &str, what: &str| {
        source.at(
            span,
            &format!("integrator.{key}"),
            format!("{name} is not {what}"),
        )
    };
    // Adaptive options.
    if let Some(mut o) = spec.adaptive() {
        if let Some(rtol) = &raw.rtol {
            o.tolerance.rtol = rtol.get_ref().0;
        }
        if let Some(atol) = &raw.atol {
            let (p, v) = match atol.get_ref() {
                PerItem::All(a) => (a.0, a.0),
                PerItem::Each(list) if list.len() == 2 => (list[0].0, list[1].0),
                PerItem::Each(_) => {
                    return Err(source.at(
                        atol.span(),
                        "integrator.atol",
                        "give one tolerance, or two: [positions (m), velocities (m/s)]",
                    ));
                }
            };
            o.tolerance.atol_position = p;
            o.tolerance.atol_velocity = v;
        }
        if let Some(m) = &raw.max_steps {
            o.max_steps = m.get_ref().0 as u64;
        }
        spec = with_adaptive(spec, o);
    } else {
        for (key, span) in [
            ("rtol", raw.rtol.as_ref().map(|s| s.span())),
            ("atol", raw.atol.as_ref().map(|s| s.span())),
            ("max_steps", raw.max_steps.as_ref().map(|s| s.span())),
        ] {
            if let Some(span) = span {
                return Err(refuse(span, key, "adaptive (it has no error control)"));
            }
        }
    }
    // Newton options.
    if let Some(mut n) = spec.newton() {
        if raw.linearized.as_ref().is_some_and(|l| *l.get_ref()) {
            n = NewtonOptions::linearized();
        }
        if let Some(t) = &raw.position_tolerance {
            n.position_tolerance = t.get_ref().0;
        }
        if let Some(m) = &raw.max_iterations {
            n.max_iterations = m.get_ref().0;
        }
        if let Some(l) = &raw.line_search {
            n.line_search = *l.get_ref();
        }
        if let Some(r) = &raw.reuse_factor {
            n.reuse_factor = *r.get_ref();
        }
        spec = with_newton(spec, n);
    } else {
        for (key, span) in [
            (
                "position_tolerance",
                raw.position_tolerance.as_ref().map(|s| s.span()),
            ),
            (
                "max_iterations",
                raw.max_iterations.as_ref().map(|s| s.span()),
            ),
            ("line_search", raw.line_search.as_ref().map(|s| s.span())),
            ("linearized", raw.linearized.as_ref().map(|s| s.span())),
            ("reuse_factor", raw.reuse_factor.as_ref().map(|s| s.span())),
        ] {
            if let Some(span) = span {
                return Err(refuse(span, key, "implicit (it solves no system)"));
            }
        }
    }
    Ok(spec)
}

fn with_adaptive(spec: IntegratorSpec, o: crate::integrate::AdaptiveOptions) -> IntegratorSpec {
    match spec {
        IntegratorSpec::Tsit5(_) => IntegratorSpec::Tsit5(o),
        IntegratorSpec::Dop853(_) => IntegratorSpec::Dop853(o),
        IntegratorSpec::TrBdf2(_, n) => IntegratorSpec::TrBdf2(o, n),
        IntegratorSpec::KenCarp4(_, n) => IntegratorSpec::KenCarp4(o, n),
        other => other,
    }
}

fn with_newton(spec: IntegratorSpec, n: NewtonOptions) -> IntegratorSpec {
    match spec {
        IntegratorSpec::BackwardEuler(_) => IntegratorSpec::BackwardEuler(n),
        IntegratorSpec::ImplicitMidpoint(_) => IntegratorSpec::ImplicitMidpoint(n),
        IntegratorSpec::TrBdf2(o, _) => IntegratorSpec::TrBdf2(o, n),
        IntegratorSpec::KenCarp4(o, _) => IntegratorSpec::KenCarp4(o, n),
        other => other,
    }
}
