//! Triangulation of a scene (or one plant) and PLY export with vertex colours.
//!
//! Every analytic primitive becomes triangles: a spheroid a UV sphere, a capsule a
//! cylinder with hemispherical caps, a triangle itself; the infinite floor a square of
//! [`FLOOR_HALF_SIZE`]. Colours are the unlit base colours of the materials (sRGB).
//! The exported mesh is what the benchmark has Open3D ray-cast from the same cameras.
//!
//! PLY is written by hand (binary little-endian, `x y z` float, `red green blue` uchar,
//! faces as `list uchar int`): the format is a 10-line header, a PLY crate would be a
//! dependency for that alone.

use std::io::{BufRead, BufReader, Read, Write};
use std::path::Path;

use crate::plant::Plant;
use crate::primitive::{Shape, V3};
use crate::scene::{FLOOR_Z, Material, Scene, SceneBuilder};
use crate::shading::ripeness_colour;

/// Half the side of the floor square in the mesh (m): past the 3 m depth range.
pub const FLOOR_HALF_SIZE: f32 = 8.0;

/// Tessellation levels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tessellation {
    /// Spheroid: latitude rings and longitude segments.
    pub sphere_rings: u32,
    pub sphere_segments: u32,
    /// Capsule: sides around the axis and latitude rings per hemispherical cap.
    pub capsule_sides: u32,
    pub cap_rings: u32,
}

impl Default for Tessellation {
    fn default() -> Self {
        Self {
            sphere_rings: 16,
            sphere_segments: 28,
            capsule_sides: 10,
            cap_rings: 2,
        }
    }
}

/// An indexed triangle mesh with per-vertex sRGB colours.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TriMesh {
    pub vertices: Vec<[f32; 3]>,
    pub colours: Vec<[u8; 3]>,
    pub faces: Vec<[u32; 3]>,
}

/// Why a PLY file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum PlyError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: line {line} of the header: {message}")]
    Header {
        path: String,
        line: usize,
        message: String,
    },
    #[error("{path}: body: {message}")]
    Body { path: String, message: String },
}

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> PlyError + '_ {
    move |source| PlyError::Io {
        path: path.display().to_string(),
        source,
    }
}

fn srgb(c: V3) -> [u8; 3] {
    let e = |x: f32| {
        let x = x.clamp(0.0, 1.0);
        let s = if x <= 0.003_130_8 {
            12.92 * x
        } else {
            1.055 * x.powf(1.0 / 2.4) - 0.055
        };
        (s * 255.0).round() as u8
    };
    [e(c.x), e(c.y), e(c.z)]
}

/// Unlit base colour of a material (for mesh viewers).
pub fn material_colour(m: &Material) -> [u8; 3] {
    srgb(match *m {
        Material::Leaf { .. } => V3::new(0.05, 0.14, 0.03),
        Material::Stem { .. } => V3::new(0.08, 0.17, 0.04),
        Material::Tomato { ripeness, .. } => ripeness_colour(ripeness),
        Material::Calyx => V3::new(0.045, 0.12, 0.025),
        Material::Floor => V3::new(0.6, 0.6, 0.6),
        Material::Rockwool => V3::new(0.62, 0.62, 0.6),
        Material::Twine => V3::new(0.55, 0.52, 0.42),
    })
}

impl TriMesh {
    /// The whole scene, floor included.
    pub fn from_scene(scene: &Scene, tess: &Tessellation) -> TriMesh {
        let mut m = TriMesh::default();
        for (shape, surf) in scene.shapes.iter().zip(&scene.surfaces) {
            m.push_shape(shape, material_colour(&surf.material), tess);
        }
        if scene.floor {
            let c = material_colour(&Material::Floor);
            let s = FLOOR_HALF_SIZE;
            let base = m.vertices.len() as u32;
            for (x, y) in [(-s, -s), (s, -s), (s, s), (-s, s)] {
                m.vertices.push([x, y, FLOOR_Z]);
                m.colours.push(c);
            }
            m.faces.push([base, base + 1, base + 2]);
            m.faces.push([base, base + 2, base + 3]);
        }
        m
    }

    /// One plant alone (plant frame).
    pub fn from_plant(plant: &Plant, tess: &Tessellation) -> TriMesh {
        let mut b = SceneBuilder::new();
        b.push_plant(plant, true);
        TriMesh::from_scene(&b.build(), tess)
    }

    pub fn push_shape(&mut self, shape: &Shape, colour: [u8; 3], tess: &Tessellation) {
        match *shape {
            Shape::Triangle { v0, v1, v2, .. } => {
                let b = self.vertices.len() as u32;
                for v in [v0, v1, v2] {
                    self.vertices.push(v.into());
                    self.colours.push(colour);
                }
                self.faces.push([b, b + 1, b + 2]);
            }
            Shape::Spheroid {
                centre,
                radius,
                flatten,
            } => {
                let axis = V3::z();
                let (u, v) = (V3::x(), V3::y());
                self.push_lathe(
                    centre,
                    centre,
                    radius,
                    (u, v, axis),
                    flatten,
                    tess.sphere_rings / 2,
                    tess.sphere_segments,
                    colour,
                );
            }
            Shape::Capsule { a, b, radius } => {
                let d = b - a;
                let axis = d.try_normalize(1e-12).unwrap_or(V3::z());
                let helper = if axis.x.abs() < 0.9 { V3::x() } else { V3::y() };
                let u = axis.cross(&helper).normalize();
                let v = axis.cross(&u);
                self.push_lathe(
                    a,
                    b,
                    radius,
                    (u, v, axis),
                    1.0,
                    tess.cap_rings,
                    tess.capsule_sides,
                    colour,
                );
            }
        }
    }

    /// A capsule-like lathe: hemisphere of `cap_rings` rings at `a` (towards -axis), the
    /// same at `b` (towards +axis), joined by the cylinder; `squash` scales the axial
    /// extent of the caps (a spheroid is `a == b`).
    #[allow(clippy::too_many_arguments)]
    fn push_lathe(
        &mut self,
        a: V3,
        b: V3,
        r: f32,
        (u, v, axis): (V3, V3, V3),
        squash: f32,
        cap_rings: u32,
        sides: u32,
        colour: [u8; 3],
    ) {
        let base = self.vertices.len() as u32;
        let rings = cap_rings.max(1);
        let sides = sides.max(3);
        let push = |p: V3, m: &mut TriMesh| {
            m.vertices.push(p.into());
            m.colours.push(colour);
        };
        // Bottom pole, rings from the bottom pole up to the equator at `a`, then from the
        // equator at `b` up to the top pole.
        push(a - axis * (r * squash), self);
        let mut ring_count = 0u32;
        for half in 0..2 {
            let centre = if half == 0 { a } else { b };
            for k in 0..=rings {
                // Polar angle measured from the equator: -90..0 (bottom), 0..90 (top).
                let t = if half == 0 {
                    k as f32 / rings as f32 - 1.0
                } else {
                    k as f32 / rings as f32
                };
                if (half == 0 && k == 0) || (half == 1 && k == rings) {
                    continue; // the poles
                }
                if half == 1 && k == 0 && a == b {
                    continue; // a spheroid has one equator
                }
                let phi = t * std::f32::consts::FRAC_PI_2;
                let (s, c) = phi.sin_cos();
                for j in 0..sides {
                    let th = j as f32 / sides as f32 * std::f32::consts::TAU;
                    let radial = u * th.cos() + v * th.sin();
                    push(centre + radial * (r * c) + axis * (r * squash * s), self);
                }
                ring_count += 1;
            }
        }
        push(b + axis * (r * squash), self);
        let top = base + 1 + ring_count * sides;
        let ring = |i: u32, j: u32| base + 1 + i * sides + (j % sides);
        for j in 0..sides {
            self.faces.push([base, ring(0, j + 1), ring(0, j)]);
            self.faces
                .push([top, ring(ring_count - 1, j), ring(ring_count - 1, j + 1)]);
        }
        for i in 0..ring_count - 1 {
            for j in 0..sides {
                self.faces
                    .push([ring(i, j), ring(i, j + 1), ring(i + 1, j + 1)]);
                self.faces
                    .push([ring(i, j), ring(i + 1, j + 1), ring(i + 1, j)]);
            }
        }
    }

    /// Writes binary little-endian PLY (temp file + rename).
    pub fn write_ply(&self, path: &Path) -> Result<(), PlyError> {
        let tmp = path.with_extension("ply.tmp");
        let mut out = Vec::with_capacity(64 + self.vertices.len() * 15 + self.faces.len() * 13);
        write!(
            out,
            "ply\nformat binary_little_endian 1.0\ncomment motdetr-synth scene mesh (metres, plant frame)\n\
             element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
             property uchar red\nproperty uchar green\nproperty uchar blue\n\
             element face {}\nproperty list uchar int vertex_indices\nend_header\n",
            self.vertices.len(),
            self.faces.len()
        )
        .map_err(io_err(path))?;
        for (p, c) in self.vertices.iter().zip(&self.colours) {
            for x in p {
                out.extend_from_slice(&x.to_le_bytes());
            }
            out.extend_from_slice(c);
        }
        for f in &self.faces {
            out.push(3);
            for i in f {
                out.extend_from_slice(&(*i as i32).to_le_bytes());
            }
        }
        let mut file = std::fs::File::create(&tmp).map_err(io_err(&tmp))?;
        file.write_all(&out).map_err(io_err(&tmp))?;
        file.sync_all().map_err(io_err(&tmp))?;
        std::fs::rename(&tmp, path).map_err(io_err(path))
    }

    /// Reads back a PLY written by [`TriMesh::write_ply`] (that exact layout).
    pub fn read_ply(path: &Path) -> Result<TriMesh, PlyError> {
        let file = std::fs::File::open(path).map_err(io_err(path))?;
        let mut r = BufReader::new(file);
        let p = path.display().to_string();
        let header_err = |line: usize, message: &str| PlyError::Header {
            path: p.clone(),
            line,
            message: message.into(),
        };
        let (mut nv, mut nf) = (None, None);
        let mut line_no = 0;
        loop {
            let mut line = String::new();
            line_no += 1;
            if r.read_line(&mut line).map_err(io_err(path))? == 0 {
                return Err(header_err(line_no, "file ended before `end_header`"));
            }
            let line = line.trim_end();
            if line_no == 1 && line != "ply" {
                return Err(header_err(1, "not a PLY file (no `ply` magic)"));
            }
            if line_no == 2 && line != "format binary_little_endian 1.0" {
                return Err(header_err(2, "only binary_little_endian 1.0 is read"));
            }
            let words: Vec<&str> = line.split_whitespace().collect();
            if words.len() == 3 && words[0] == "element" {
                let n: usize = words[2]
                    .parse()
                    .map_err(|_| header_err(line_no, "element count is not a number"))?;
                match words[1] {
                    "vertex" => nv = Some(n),
                    "face" => nf = Some(n),
                    _ => return Err(header_err(line_no, "unknown element")),
                }
            }
            if line == "end_header" {
                break;
            }
        }
        let (nv, nf) = match (nv, nf) {
            (Some(v), Some(f)) => (v, f),
            _ => {
                return Err(header_err(
                    line_no,
                    "missing `element vertex` or `element face`",
                ));
            }
        };
        let mut body = Vec::new();
        r.read_to_end(&mut body).map_err(io_err(path))?;
        let want = nv * 15 + nf * 13;
        if body.len() != want {
            return Err(PlyError::Body {
                path: p,
                message: format!(
                    "{} bytes, expected {want} for {nv} vertices and {nf} faces",
                    body.len()
                ),
            });
        }
        let f32_at = |o: usize| f32::from_le_bytes(body[o..o + 4].try_into().unwrap());
        let mut m = TriMesh::default();
        for k in 0..nv {
            let o = k * 15;
            m.vertices.push([f32_at(o), f32_at(o + 4), f32_at(o + 8)]);
            m.colours.push([body[o + 12], body[o + 13], body[o + 14]]);
        }
        for k in 0..nf {
            let o = nv * 15 + k * 13;
            if body[o] != 3 {
                return Err(PlyError::Body {
                    path: p,
                    message: format!("face {k} has {} vertices, expected 3", body[o]),
                });
            }
            let idx = |j: usize| {
                i32::from_le_bytes(body[o + 1 + 4 * j..o + 5 + 4 * j].try_into().unwrap())
            };
            let f = [idx(0), idx(1), idx(2)];
            if f.iter().any(|&i| i < 0 || i as usize >= nv) {
                return Err(PlyError::Body {
                    path: p,
                    message: format!("face {k} indexes a vertex outside 0..{nv}"),
                });
            }
            m.faces.push(f.map(|i| i as u32));
        }
        Ok(m)
    }
}
