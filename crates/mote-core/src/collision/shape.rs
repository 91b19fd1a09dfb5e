//! Collider shapes: parry3d shapes, validated when built, with a rule for what "inside" means.

use std::fmt;
use std::path::Path;
use std::sync::Arc;

use parry3d_f64::math::{Pose, Rot3, Vector};
use parry3d_f64::query::Ray;
use parry3d_f64::shape::{SharedShape, TriMeshFlags};
use parry3d_f64::utils::Array2;

pub use crate::error::ShapeError;
use crate::math::{Real, Vec3};

/// What "inside" means for a shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Interior {
    /// A closed solid: convex shapes, half-spaces, closed meshes, compounds of these.
    Solid,
    /// An open surface with two sides and no inside (an open triangle mesh).
    TwoSided,
    /// Below the surface of a height field (local `-y`).
    BelowHeightField,
}

/// The shape of a collider, in its own frame (the collider's pose places it).
///
/// ```
/// use mote_core::{Shape, Vec3};
/// # fn main() -> Result<(), mote_core::ShapeError> {
/// let ground = Shape::half_space(Vec3::y(), 0.0)?;
/// let ball = Shape::sphere(0.5)?;
/// let crate_ = Shape::cuboid(Vec3::new(1.0, 0.5, 0.5))?;
/// # let _ = (ground, ball, crate_);
/// # Ok(()) }
/// ```
#[derive(Clone)]
pub struct Shape {
    pub(crate) shape: SharedShape,
    /// Where the parry shape sits in the shape's frame (a half-space's offset).
    pub(crate) local: Pose,
    pub(crate) interior: Interior,
    kind: &'static str,
    /// For a half-space: its unit outward normal in the shape's frame (the collision pass
    /// answers these analytically).
    pub(crate) plane: Option<Vec3>,
    /// The arguments it was made from.
    params: Arc<ShapeParams>,
}

/// The arguments a [`Shape`] was made from, as its constructor took them (what a scene
/// file writes for it, [`Shape::params`]).
#[derive(Debug, Clone)]
pub enum ShapeParams {
    /// [`Shape::half_space`]: outward normal (as given) and offset \[m\].
    HalfSpace {
        /// Outward normal, not necessarily of unit length.
        normal: Vec3,
        /// Offset along the unit normal \[m\].
        offset: Real,
    },
    /// [`Shape::sphere`].
    Sphere {
        /// Radius \[m\].
        radius: Real,
    },
    /// [`Shape::cuboid`].
    Cuboid {
        /// Half extents \[m\].
        half_extents: Vec3,
    },
    /// [`Shape::capsule`].
    Capsule {
        /// One end of the axis \[m\].
        a: Vec3,
        /// The other end \[m\].
        b: Vec3,
        /// Radius \[m\].
        radius: Real,
    },
    /// [`Shape::cylinder`].
    Cylinder {
        /// Half height along `y` \[m\].
        half_height: Real,
        /// Radius \[m\].
        radius: Real,
    },
    /// [`Shape::convex_hull`].
    ConvexHull {
        /// The points \[m\].
        points: Vec<Vec3>,
    },
    /// [`Shape::trimesh`] (and [`Shape::trimesh_from_obj`]).
    TriMesh {
        /// Vertices \[m\].
        vertices: Vec<Vec3>,
        /// Triangles, as vertex indices.
        triangles: Vec<[usize; 3]>,
    },
    /// [`Shape::height_field`].
    HeightField {
        /// `heights[i][j]`, row `i` along `z`, column `j` along `x`.
        heights: Vec<Vec<Real>>,
        /// Extent in `x` and `z` and the height scale \[m\].
        scale: Vec3,
    },
    /// [`Shape::compound`].
    Compound {
        /// Each part's position \[m\], rotation (axis times angle \[rad\]) and shape.
        parts: Vec<(Vec3, Vec3, Shape)>,
    },
}

impl fmt::Debug for Shape {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Shape({}, {:?})", self.kind, self.interior)
    }
}

/// Checks that the components `v` of `parameter` are finite and within
/// [`Shape::MAX_EXTENT`].
fn finite(shape: &'static str, parameter: &str, v: &[Real]) -> Result<(), ShapeError> {
    if !v.iter().all(|c| c.is_finite()) {
        return Err(ShapeError::NonFinite {
            shape,
            parameter: parameter.to_string(),
        });
    }
    let value = v.iter().fold(0.0, |m: Real, c| m.max(c.abs()));
    if value > Shape::MAX_EXTENT {
        return Err(ShapeError::TooLarge {
            shape,
            parameter: parameter.to_string(),
            value,
        });
    }
    Ok(())
}

fn positive(shape: &'static str, parameter: &'static str, value: Real) -> Result<(), ShapeError> {
    finite(shape, parameter, &[value])?;
    if value > 0.0 {
        Ok(())
    } else {
        Err(ShapeError::NotPositive {
            shape,
            parameter,
            value,
        })
    }
}

fn degenerate(shape: &'static str, reason: impl Into<String>) -> ShapeError {
    ShapeError::Degenerate {
        shape,
        reason: reason.into(),
    }
}

impl Shape {
    /// The largest coordinate or length a shape may have \[m\]: the collision queries
    /// square and multiply them (parry's contact search indexed out of bounds on a height
    /// field of 1e200 m heights), and 1e100 m leaves room for both, far beyond any scene.
    pub const MAX_EXTENT: Real = 1e100;

    fn solid(kind: &'static str, shape: SharedShape, params: ShapeParams) -> Self {
        Shape {
            shape,
            local: Pose::identity(),
            interior: Interior::Solid,
            kind,
            plane: None,
            params: Arc::new(params),
        }
    }

    /// The arguments the shape was made from.
    pub fn params(&self) -> &ShapeParams {
        &self.params
    }

    /// The name of the kind of shape (`"sphere"`, `"triangle mesh"`, …).
    pub fn kind(&self) -> &'static str {
        self.kind
    }

    /// Whether the shape has an inside (closed solids and height fields do; an open mesh is
    /// a two-sided surface).
    pub fn has_interior(&self) -> bool {
        self.interior != Interior::TwoSided
    }

    /// The half-space `n . x <= offset` with outward normal `n` (normalised here): the ground
    /// is `half_space(Vec3::y(), 0.0)`.
    pub fn half_space(normal: Vec3, offset: Real) -> Result<Self, ShapeError> {
        if !normal.iter().all(|c| c.is_finite()) {
            return Err(ShapeError::NonFinite {
                shape: "half-space",
                parameter: "normal".into(),
            });
        }
        finite("half-space", "offset", &[offset])?;
        // Scaled by its largest component first, so that neither 1e308 nor 1e-200 components
        // overflow or underflow the norm.
        let largest = normal.amax();
        if largest == 0.0 {
            return Err(degenerate("half-space", "normal is zero"));
        }
        let scaled = normal / largest;
        // parry's half-space passes through its frame's origin: shift it by the offset.
        let n = scaled / scaled.norm();
        let mut plane = Shape::solid(
            "half-space",
            SharedShape::halfspace(glam(&n)),
            ShapeParams::HalfSpace { normal, offset },
        );
        plane.local = Pose::from_translation(glam(&(n * offset)));
        plane.plane = Some(n);
        Ok(plane)
    }

    /// A sphere of `radius` \[m\] centred on the collider's origin.
    pub fn sphere(radius: Real) -> Result<Self, ShapeError> {
        positive("sphere", "radius", radius)?;
        Ok(Shape::solid(
            "sphere",
            SharedShape::ball(radius),
            ShapeParams::Sphere { radius },
        ))
    }

    /// A box with `half_extents` \[m\] along the collider's axes.
    pub fn cuboid(half_extents: Vec3) -> Result<Self, ShapeError> {
        for (c, name) in
            half_extents
                .iter()
                .zip(["half_extents.x", "half_extents.y", "half_extents.z"])
        {
            positive("cuboid", name, *c)?;
        }
        Ok(Shape::solid(
            "cuboid",
            SharedShape::cuboid(half_extents.x, half_extents.y, half_extents.z),
            ShapeParams::Cuboid { half_extents },
        ))
    }

    /// A capsule: the points within `radius` of the segment from `a` to `b` \[m\].
    pub fn capsule(a: Vec3, b: Vec3, radius: Real) -> Result<Self, ShapeError> {
        finite("capsule", "a", a.as_slice())?;
        finite("capsule", "b", b.as_slice())?;
        positive("capsule", "radius", radius)?;
        Ok(Shape::solid(
            "capsule",
            SharedShape::capsule(glam(&a), glam(&b), radius),
            ShapeParams::Capsule { a, b, radius },
        ))
    }

    /// A cylinder along the collider's `y` axis, `half_height` and `radius` \[m\].
    pub fn cylinder(half_height: Real, radius: Real) -> Result<Self, ShapeError> {
        positive("cylinder", "half_height", half_height)?;
        positive("cylinder", "radius", radius)?;
        Ok(Shape::solid(
            "cylinder",
            SharedShape::cylinder(half_height, radius),
            ShapeParams::Cylinder {
                half_height,
                radius,
            },
        ))
    }

    /// The convex hull of `points` \[m\] (at least four, not all in one plane).
    pub fn convex_hull(points: &[Vec3]) -> Result<Self, ShapeError> {
        for (i, p) in points.iter().enumerate() {
            finite("convex hull", &format!("points[{i}]"), p.as_slice())?;
        }
        if !spans_volume(points) {
            return Err(degenerate(
                "convex hull",
                "needs at least four points not all in one plane",
            ));
        }
        let params = ShapeParams::ConvexHull {
            points: points.to_vec(),
        };
        let points: Vec<Vector> = points.iter().map(glam).collect();
        let hull = SharedShape::convex_hull(&points).ok_or_else(|| {
            degenerate(
                "convex hull",
                "needs at least four points not all in one plane",
            )
        })?;
        Ok(Shape::solid("convex hull", hull, params))
    }

    /// A triangle mesh from `vertices` \[m\] and `triangles` (vertex indices).
    ///
    /// A closed mesh (every edge shared by exactly two triangles) is a solid: it is oriented
    /// here so that its normals point outwards (its signed volume made positive), and a point
    /// inside it is inside the collider. An open mesh is a two-sided surface with no inside.
    pub fn trimesh(vertices: &[Vec3], triangles: &[[usize; 3]]) -> Result<Self, ShapeError> {
        const SHAPE: &str = "triangle mesh";
        for (i, v) in vertices.iter().enumerate() {
            finite(SHAPE, &format!("vertices[{i}]"), v.as_slice())?;
        }
        if triangles.is_empty() {
            return Err(degenerate(SHAPE, "no triangles"));
        }
        let mut indices = Vec::with_capacity(triangles.len());
        for (t, tri) in triangles.iter().enumerate() {
            for &index in tri {
                if index >= vertices.len() {
                    return Err(ShapeError::IndexOutOfRange {
                        triangle: t,
                        index,
                        vertex_count: vertices.len(),
                    });
                }
            }
            let [a, b, c] = tri.map(|i| vertices[i]);
            if (b - a).cross(&(c - a)).norm() == 0.0 {
                return Err(degenerate(SHAPE, format!("triangles[{t}] has zero area")));
            }
            indices.push(tri.map(|i| i as u32));
        }
        let closed = is_closed(triangles);
        if closed && signed_volume(vertices, triangles) < 0.0 {
            for tri in &mut indices {
                tri.swap(1, 2);
            }
        }
        let params = ShapeParams::TriMesh {
            vertices: vertices.to_vec(),
            triangles: triangles.to_vec(),
        };
        let vertices: Vec<Vector> = vertices.iter().map(glam).collect();
        let flags = if closed {
            TriMeshFlags::ORIENTED | TriMeshFlags::HALF_EDGE_TOPOLOGY
        } else {
            TriMeshFlags::empty()
        };
        let mesh = SharedShape::trimesh_with_flags(vertices, indices, flags)
            .map_err(|e| degenerate(SHAPE, e.to_string()))?;
        Ok(Shape {
            shape: mesh,
            local: Pose::identity(),
            interior: if closed {
                Interior::Solid
            } else {
                Interior::TwoSided
            },
            kind: SHAPE,
            plane: None,
            params: Arc::new(params),
        })
    }

    /// A triangle mesh read from a Wavefront OBJ file (its `v` and `f` lines; polygons are
    /// fanned into triangles, every object and group goes into one mesh).
    pub fn trimesh_from_obj(path: impl AsRef<Path>) -> Result<Self, ShapeError> {
        let (vertices, triangles) = Shape::read_obj(path)?;
        Shape::trimesh(&vertices, &triangles)
    }

    /// The vertices \[m\] and triangles (fanned polygons) of a Wavefront OBJ file, as
    /// [`Shape::trimesh_from_obj`] reads them.
    pub fn read_obj(path: impl AsRef<Path>) -> Result<(Vec<Vec3>, Vec<[usize; 3]>), ShapeError> {
        let path = path.as_ref();
        let fail = |reason: String| ShapeError::Obj {
            path: path.display().to_string(),
            reason,
        };
        let text = std::fs::read_to_string(path).map_err(|e| fail(e.to_string()))?;
        parse_obj(&text).map_err(fail)
    }

    /// A height field over the collider's `x`-`z` plane: `heights[i][j]` (row `i` along `z`,
    /// column `j` along `x`, at least 2x2) times `scale.y` is the surface height; the field
    /// spans `scale.x` by `scale.z` \[m\] centred on the origin. Below the surface is inside.
    pub fn height_field(heights: &[Vec<Real>], scale: Vec3) -> Result<Self, ShapeError> {
        const SHAPE: &str = "height field";
        for (c, name) in scale.iter().zip(["scale.x", "scale.y", "scale.z"]) {
            positive(SHAPE, name, *c)?;
        }
        let rows = heights.len();
        let cols = heights.first().map_or(0, Vec::len);
        if rows < 2 || cols < 2 {
            return Err(degenerate(
                SHAPE,
                format!("needs at least 2x2 heights, got {rows}x{cols}"),
            ));
        }
        let mut data = vec![0.0; rows * cols];
        for (i, row) in heights.iter().enumerate() {
            if row.len() != cols {
                return Err(degenerate(
                    SHAPE,
                    format!(
                        "heights[{i}] has {} values, heights[0] has {cols}",
                        row.len()
                    ),
                ));
            }
            for (j, &h) in row.iter().enumerate() {
                finite(SHAPE, &format!("heights[{i}][{j}]"), &[h])?;
                finite(
                    SHAPE,
                    &format!("heights[{i}][{j}] * scale.y"),
                    &[h * scale.y],
                )?;
                // parry's array is column-major.
                data[i + j * rows] = h;
            }
        }
        Ok(Shape {
            shape: SharedShape::heightfield(Array2::new(rows, cols, data), glam(&scale)),
            local: Pose::identity(),
            interior: Interior::BelowHeightField,
            kind: SHAPE,
            plane: None,
            params: Arc::new(ShapeParams::HeightField {
                heights: heights.to_vec(),
                scale,
            }),
        })
    }

    /// Several solid shapes, each placed at a position \[m\] and rotation (axis times angle,
    /// \[rad\]) in the collider's frame. The parts must have an inside (no open meshes or
    /// height fields).
    pub fn compound(parts: Vec<(Vec3, Vec3, Shape)>) -> Result<Self, ShapeError> {
        const SHAPE: &str = "compound";
        if parts.is_empty() {
            return Err(degenerate(SHAPE, "no parts"));
        }
        let mut placed = Vec::with_capacity(parts.len());
        for (i, (position, axis_angle, part)) in parts.iter().enumerate() {
            finite(SHAPE, &format!("parts[{i}].position"), position.as_slice())?;
            finite(
                SHAPE,
                &format!("parts[{i}].rotation"),
                axis_angle.as_slice(),
            )?;
            if part.interior != Interior::Solid {
                return Err(degenerate(
                    SHAPE,
                    format!("parts[{i}] is a {} without an inside", part.kind),
                ));
            }
            if part.shape.as_composite_shape().is_some() {
                // parry queries panic on a composite shape inside a compound.
                return Err(degenerate(
                    SHAPE,
                    format!(
                        "parts[{i}] is a {}, which cannot be a part (no nested meshes or compounds): add it as a collider of its own",
                        part.kind
                    ),
                ));
            }
            let pose = Pose::from_parts(glam(position), rotation(axis_angle));
            placed.push((pose * part.local, part.shape.clone()));
        }
        Ok(Shape::solid(
            SHAPE,
            SharedShape::compound(placed),
            ShapeParams::Compound { parts },
        ))
    }
}

/// Whether the points are not all on one plane (nor line, nor point), to rounding.
fn spans_volume(points: &[Vec3]) -> bool {
    let Some(&a) = points.first() else {
        return false;
    };
    let farthest = |f: &dyn Fn(&Vec3) -> Real| {
        points
            .iter()
            .copied()
            .max_by(|p, q| f(p).total_cmp(&f(q)))
            .unwrap_or(a)
    };
    let b = farthest(&|p| (p - a).norm());
    let scale = (b - a).norm();
    let axis = (b - a) / scale;
    let c = farthest(&|p| (p - a).cross(&axis).norm());
    let normal = (c - a).cross(&axis);
    if scale == 0.0 || normal.norm() <= 1e-12 * scale {
        return false;
    }
    let normal = normal.normalize();
    let d = farthest(&|p| (p - a).dot(&normal).abs());
    (d - a).dot(&normal).abs() > 1e-12 * scale
}

/// The triangles' edges as `(lower, higher)` vertex pairs, sorted, one per triangle side (an
/// edge two triangles share is there twice).
pub(crate) fn edges(triangles: &[[usize; 3]]) -> Vec<(usize, usize)> {
    let mut edges: Vec<(usize, usize)> = triangles
        .iter()
        .flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])])
        .map(|(a, b)| (a.min(b), a.max(b)))
        .collect();
    edges.sort_unstable();
    edges
}

/// Whether every undirected edge is shared by exactly two triangles.
fn is_closed(triangles: &[[usize; 3]]) -> bool {
    let edges = edges(triangles);
    let mut i = 0;
    while i < edges.len() {
        let mut j = i;
        while j < edges.len() && edges[j] == edges[i] {
            j += 1;
        }
        if j - i != 2 {
            return false;
        }
        i = j;
    }
    true
}

/// Six times the signed volume enclosed by the triangles (positive for outward normals).
fn signed_volume(vertices: &[Vec3], triangles: &[[usize; 3]]) -> Real {
    triangles
        .iter()
        .map(|t| vertices[t[0]].dot(&vertices[t[1]].cross(&vertices[t[2]])))
        .sum()
}

/// The vertices and triangles of an OBJ text.
fn parse_obj(text: &str) -> Result<(Vec<Vec3>, Vec<[usize; 3]>), String> {
    let mut vertices = Vec::new();
    let mut triangles = Vec::new();
    // The file line of each triangle, to name it in an error.
    let mut face_lines = Vec::new();
    // A UTF-8 byte-order mark would otherwise hide the first line's keyword.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    for (number, line) in text.lines().enumerate() {
        let at = |what: &str| format!("line {}: {what}", number + 1);
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                let c: Vec<Real> = words
                    .take(3)
                    .map(|w| w.parse::<Real>())
                    .collect::<Result<_, _>>()
                    .map_err(|e| at(&format!("bad coordinate ({e})")))?;
                if c.len() != 3 {
                    return Err(at("a vertex needs three coordinates"));
                }
                vertices.push(Vec3::new(c[0], c[1], c[2]));
            }
            Some("f") => {
                let mut face = Vec::new();
                for w in words {
                    // `i`, `i/t`, `i//n` or `i/t/n`; negative indices count from the end.
                    let first = w.split('/').next().unwrap_or("");
                    let i: i64 = first
                        .parse()
                        .map_err(|_| at(&format!("bad vertex reference {w:?}")))?;
                    let index = match i {
                        1.. => i - 1,
                        ..0 => vertices.len() as i64 + i,
                        0 => return Err(at("vertex index 0 (OBJ counts from 1)")),
                    };
                    if index < 0 {
                        return Err(at(&format!("vertex reference {w} before the first vertex")));
                    }
                    face.push(index as usize);
                }
                if face.len() < 3 {
                    return Err(at("a face needs at least three vertices"));
                }
                for k in 1..face.len() - 1 {
                    triangles.push([face[0], face[k], face[k + 1]]);
                    face_lines.push(number + 1);
                }
            }
            _ => {}
        }
    }
    for (triangle, line) in triangles.iter().zip(&face_lines) {
        if let Some(&index) = triangle.iter().find(|&&i| i >= vertices.len()) {
            return Err(format!(
                "line {line}: vertex reference {} beyond the {} vertices",
                index + 1,
                vertices.len()
            ));
        }
    }
    Ok((vertices, triangles))
}

impl Shape {
    /// The distance from `p` (in the parry shape's own frame) to the surface, negative inside
    /// a solid or below a height field (an open mesh has no inside).
    pub(crate) fn local_signed_distance(&self, p: Vector) -> Real {
        self.local_signed_distance_and_normal(p).0
    }

    /// [`Shape::local_signed_distance`] and the unit normal at the nearest surface point
    /// pointing out of the solid (for an open mesh, towards `p`); `None` on the surface.
    pub(crate) fn local_signed_distance_and_normal(&self, p: Vector) -> (Real, Option<Vector>) {
        let shape = &*self.shape;
        let offset = p - shape.project_local_point(p, false).point;
        let distance = offset.length();
        let inside = match self.interior {
            Interior::Solid => shape.project_local_point(p, true).is_inside,
            Interior::TwoSided => false,
            Interior::BelowHeightField => below_height_field(shape, p),
        };
        let normal = (distance > 0.0 && distance.is_finite()).then(|| offset / distance);
        if inside {
            (-distance, normal.map(|n| -n))
        } else {
            (distance, normal)
        }
    }
}

/// Whether local point `p` is below the surface of a height field.
pub(crate) fn below_height_field(shape: &dyn parry3d_f64::shape::Shape, p: Vector) -> bool {
    let top = shape.compute_local_aabb().maxs.y;
    if p.y > top {
        return false;
    }
    let from = Vector::new(p.x, top + 1.0, p.z);
    let down = Ray::new(from, Vector::new(0.0, -1.0, 0.0));
    match shape.cast_local_ray(&down, Real::MAX, false) {
        Some(toi) => p.y < from.y - toi,
        None => false,
    }
}

/// nalgebra to parry (glam) vector: the one place the two meet.
#[inline]
pub(crate) fn glam(v: &Vec3) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

/// parry (glam) to nalgebra vector.
#[inline]
pub(crate) fn nalgebra(v: Vector) -> Vec3 {
    Vec3::new(v.x, v.y, v.z)
}

/// The rotation by `axis_angle` (axis times angle \[rad\]).
#[inline]
pub(crate) fn rotation(axis_angle: &Vec3) -> Rot3 {
    Rot3::from_scaled_axis(glam(axis_angle))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn obj_faces_are_fanned_and_relative_indices_resolved() {
        let text = "# quad\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1/1/1 2//2 3 -1\n";
        let (v, t) = parse_obj(text).unwrap();
        assert_eq!(v.len(), 4);
        assert_eq!(t, vec![[0, 1, 2], [0, 2, 3]]);
        assert!(parse_obj("v 0 0\n").unwrap_err().starts_with("line 1"));
        // A byte-order mark keeps the first vertex.
        let (v, _) = parse_obj("\u{feff}v 1 2 3\nv 0 0 0\n").unwrap();
        assert_eq!(v, [Vec3::new(1.0, 2.0, 3.0), Vec3::zeros()]);
        assert!(parse_obj("v 0 0 0\nf 1 2 0\n").is_err());
        // A reference past the vertices is named by its line and its 1-based number.
        let error = parse_obj("v 0 0 0\nv 1 0 0\nv 0 1 0\n\nf 1 2 4\n").unwrap_err();
        assert_eq!(error, "line 5: vertex reference 4 beyond the 3 vertices");
    }

    #[test]
    fn closedness_is_per_edge() {
        let tetra = [[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]];
        assert!(is_closed(&tetra));
        assert!(!is_closed(&tetra[..3]));
    }
}
