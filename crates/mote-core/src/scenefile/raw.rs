//! The file's tables as serde reads them. Every table refuses unknown keys, and the numbers
//! are checked as they are read (finite, positive, …), so that a bad value is reported at its
//! own line.

use serde::Deserialize;
use serde::de::{self, Deserializer, SeqAccess, Visitor};
use toml::Spanned;

use crate::math::{Real, Vec3};

/// A finite number.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Finite(pub Real);

/// A finite number >= 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct NonNegative(pub Real);

/// A finite number > 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Positive(pub Real);

/// Three finite numbers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Point(pub Vec3);

/// A whole number >= 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Count(pub usize);

fn checked<'de, D: Deserializer<'de>>(
    d: D,
    ok: fn(Real) -> bool,
    rule: &str,
) -> Result<Real, D::Error> {
    let value = Real::deserialize(d)?;
    if ok(value) {
        Ok(value)
    } else {
        Err(de::Error::custom(format!("must be {rule}, got {value}")))
    }
}

impl<'de> Deserialize<'de> for Finite {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        checked(d, Real::is_finite, "finite").map(Finite)
    }
}

impl<'de> Deserialize<'de> for NonNegative {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        checked(d, |v| v.is_finite() && v >= 0.0, "finite and >= 0").map(NonNegative)
    }
}

impl<'de> Deserialize<'de> for Positive {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        checked(d, |v| v.is_finite() && v > 0.0, "finite and > 0").map(Positive)
    }
}

impl<'de> Deserialize<'de> for Point {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let [x, y, z] = <[Finite; 3]>::deserialize(d)?;
        Ok(Point(Vec3::new(x.0, y.0, z.0)))
    }
}

impl<'de> Deserialize<'de> for Count {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let n = usize::deserialize(d)?;
        if n == 0 {
            return Err(de::Error::custom("must be >= 1, got 0"));
        }
        Ok(Count(n))
    }
}

/// One value for all, or one per item: `mass = 0.1` or `mass = [0.1, 0.2]`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum PerItem<T> {
    All(T),
    Each(Vec<T>),
}

impl<T: Copy> PerItem<T> {
    /// The value of item `i` (the list's length is checked before).
    pub(crate) fn get(&self, i: usize) -> T {
        match self {
            PerItem::All(v) => *v,
            PerItem::Each(list) => list[i],
        }
    }

    /// The list's length, if it is one.
    pub(crate) fn len(&self) -> Option<usize> {
        match self {
            PerItem::All(_) => None,
            PerItem::Each(list) => Some(list.len()),
        }
    }
}

impl<'de, T: Deserialize<'de>> Deserialize<'de> for PerItem<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V<T>(std::marker::PhantomData<T>);
        impl<'de, T: Deserialize<'de>> Visitor<'de> for V<T> {
            type Value = PerItem<T>;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a number or a list of numbers")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
                let mut list = Vec::with_capacity(seq.size_hint().unwrap_or(0));
                while let Some(v) = seq.next_element()? {
                    list.push(v);
                }
                Ok(PerItem::Each(list))
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<Self::Value, E> {
                T::deserialize(de::value::F64Deserializer::new(v)).map(PerItem::All)
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Self::Value, E> {
                T::deserialize(de::value::I64Deserializer::new(v)).map(PerItem::All)
            }
        }
        d.deserialize_any(V(std::marker::PhantomData))
    }
}

/// `[scene]`.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawScene {
    pub gravity: Option<Point>,
    pub drag: Option<NonNegative>,
    pub particle_radius: Option<NonNegative>,
}

/// `[[particles]]`: particles listed one by one.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawParticles {
    pub positions: Vec<Point>,
    pub velocities: Option<Vec<Point>>,
    pub mass: Option<PerItem<Positive>>,
    pub radius: Option<PerItem<NonNegative>>,
    #[serde(default)]
    pub pinned: Vec<usize>,
}

/// `[[cloth]]`: a rectangular grid with structural, shear and bend springs.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawCloth {
    pub n: PerItem<Count>,
    pub size: Option<PerItem<Positive>>,
    pub origin: Option<Point>,
    pub plane: Option<String>,
    pub mass: Option<Positive>,
    pub total_mass: Option<Positive>,
    pub stiffness: NonNegative,
    pub damping: Option<NonNegative>,
    pub springs: Option<Vec<String>>,
    #[serde(default)]
    pub pin: Vec<[usize; 2]>,
    pub velocity: Option<Point>,
    pub radius: Option<NonNegative>,
}

/// `[[chain]]`: particles on a line, each joined to the next.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawChain {
    pub count: Count,
    pub spacing: Positive,
    pub start: Option<Point>,
    pub direction: Option<Point>,
    pub mass: Option<Positive>,
    pub total_mass: Option<Positive>,
    pub stiffness: NonNegative,
    pub damping: Option<NonNegative>,
    pub pin: Option<Vec<usize>>,
    pub velocity: Option<Point>,
    pub radius: Option<NonNegative>,
}

/// `[[block]]`: a box of particles on a lattice, without springs.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawBlock {
    pub count: [Count; 3],
    pub spacing: PerItem<Positive>,
    pub origin: Option<Point>,
    pub mass: Option<Positive>,
    pub total_mass: Option<Positive>,
    pub velocity: Option<Point>,
    pub radius: Option<NonNegative>,
}

/// `[[mesh]]`: an OBJ file's vertices as particles and its edges as springs.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawMesh {
    pub obj: String,
    pub position: Option<Point>,
    pub scale: Option<Positive>,
    pub mass: Option<Positive>,
    pub total_mass: Option<Positive>,
    pub stiffness: NonNegative,
    pub damping: Option<NonNegative>,
    #[serde(default)]
    pub pin: Vec<usize>,
    pub velocity: Option<Point>,
    pub radius: Option<NonNegative>,
}

/// `[[springs]]`: springs listed by their endpoints (particle indices of the whole file).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawSprings {
    pub pairs: Vec<[usize; 2]>,
    pub stiffness: PerItem<NonNegative>,
    pub damping: Option<PerItem<NonNegative>>,
    pub rest_length: Option<PerItem<Positive>>,
}

/// `[[pin]]`: particles pinned by index or by a box region.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawPin {
    pub indices: Option<Vec<usize>>,
    pub min: Option<Point>,
    pub max: Option<Point>,
}

/// A collider's surface.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawMaterial {
    #[serde(default)]
    pub sticky: bool,
    pub restitution: Option<NonNegative>,
    pub friction: Option<NonNegative>,
}

/// `[[collider]]` (and a part of a compound): a shape, its pose, its motion, its material.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawCollider {
    pub shape: Spanned<String>,
    // The shapes' parameters; which ones a shape takes is checked when it is built.
    pub normal: Option<Point>,
    pub offset: Option<Finite>,
    pub radius: Option<Positive>,
    pub half_extents: Option<Point>,
    pub a: Option<Point>,
    pub b: Option<Point>,
    pub half_height: Option<Positive>,
    pub points: Option<Vec<Point>>,
    pub vertices: Option<Vec<Point>>,
    pub triangles: Option<Vec<[usize; 3]>>,
    pub obj: Option<String>,
    pub heights: Option<Vec<Vec<Finite>>>,
    pub scale: Option<Point>,
    pub parts: Option<Vec<Spanned<RawCollider>>>,
    // Pose, motion and surface.
    pub position: Option<Point>,
    pub rotation: Option<Point>,
    pub velocity: Option<Point>,
    pub angular_velocity: Option<Point>,
    pub material: Option<RawMaterial>,
}

/// `[integrator]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawIntegrator {
    pub name: Spanned<String>,
    // Adaptive methods.
    pub rtol: Option<Spanned<Positive>>,
    pub atol: Option<Spanned<PerItem<Positive>>>,
    pub max_steps: Option<Spanned<Count>>,
    // Implicit methods (Newton).
    pub position_tolerance: Option<Spanned<NonNegative>>,
    pub max_iterations: Option<Spanned<Count>>,
    pub line_search: Option<Spanned<bool>>,
    pub linearized: Option<Spanned<bool>>,
    pub reuse_factor: Option<Spanned<bool>>,
}

/// `[run]`.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawRun {
    pub dt: Option<Positive>,
    pub duration: Option<Positive>,
    pub record_every: Option<Count>,
}

/// `[output]`.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawOutput {
    pub format: Option<Spanned<String>>,
    #[serde(default)]
    pub vtk: bool,
    #[serde(default)]
    pub ply: bool,
    #[serde(default)]
    pub render: bool,
}

/// The whole file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawFile {
    #[serde(default)]
    pub scene: RawScene,
    #[serde(default)]
    pub particles: Vec<Spanned<RawParticles>>,
    #[serde(default)]
    pub cloth: Vec<Spanned<RawCloth>>,
    #[serde(default)]
    pub chain: Vec<Spanned<RawChain>>,
    #[serde(default)]
    pub block: Vec<Spanned<RawBlock>>,
    #[serde(default)]
    pub mesh: Vec<Spanned<RawMesh>>,
    #[serde(default)]
    pub springs: Vec<Spanned<RawSprings>>,
    #[serde(default)]
    pub pin: Vec<Spanned<RawPin>>,
    #[serde(default)]
    pub collider: Vec<Spanned<RawCollider>>,
    pub integrator: Option<Spanned<RawIntegrator>>,
    #[serde(default)]
    pub run: RawRun,
    #[serde(default)]
    pub output: RawOutput,
}
