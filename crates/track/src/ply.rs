//! The map as a PLY mesh: one small coloured sphere per located object,
//! optionally with a merged point cloud, viewable in any point-cloud viewer
//! (MeshLab, CloudCompare, Open3D).
//!
//! Layout: `element vertex` (float x, y, z; uchar red, green, blue) holds the
//! spheres' vertices first, then the cloud's points; `element face` (uchar count,
//! int indices) holds the spheres' triangles. Spheres are icospheres (a subdivided
//! icosahedron: 42 vertices and 80 triangles at the default subdivision 1), which
//! have near-uniform triangles, unlike latitude-longitude spheres. Each object
//! gets a distinct colour from its id (golden-angle hues), so the same id has the
//! same colour in every export.

use crate::io::write_atomic;
use crate::map::ObjectMap;
use nalgebra::Vector3;
use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// A point of a merged cloud.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ColouredPoint {
    pub position: [f32; 3],
    pub colour: [u8; 3],
}

/// ASCII (readable, large) or binary little-endian (compact) PLY.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlyFormat {
    Ascii,
    BinaryLittleEndian,
}

/// What the PLY export draws.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlyOptions {
    /// Sphere radius, metres (a cherry-to-round tomato is 1.5-4 cm in radius).
    pub sphere_radius: f64,
    /// Icosphere subdivisions: 0 = icosahedron (12 vertices), 1 = 42, 2 = 162; at most
    /// [`MAX_SUBDIVISIONS`].
    pub subdivisions: u32,
    /// Objects with fewer hits are left out (1 keeps every located object).
    pub min_hits: u32,
    pub format: PlyFormat,
}

impl Default for PlyOptions {
    fn default() -> Self {
        Self {
            sphere_radius: 0.03,
            subdivisions: 1,
            min_hits: 1,
            format: PlyFormat::BinaryLittleEndian,
        }
    }
}

/// The most icosphere subdivisions a PLY is drawn with: 6 gives 40,962 vertices and 81,920
/// triangles a sphere, far smoother than a sphere of a few centimetres needs. Each step
/// quadruples the triangles, so an unchecked 16 asked for 20 x 4^16 (86 billion) of them:
/// out of memory, and vertex numbers beyond `u32`.
pub const MAX_SUBDIVISIONS: u32 = 6;

/// Why a map could not be drawn as a PLY: a setting out of range, or a number the file's
/// 32-bit floats and indices cannot hold (written, it would be `inf` or a wrapped index).
#[derive(Debug, Error)]
pub enum PlyError {
    #[error("subdivisions {0} is above the most, {MAX_SUBDIVISIONS}")]
    Subdivisions(u32),
    #[error("sphere radius {0} must be finite and > 0")]
    SphereRadius(f64),
    #[error(
        "map object {id}: position {position:?} (sphere radius {radius} m) is beyond the \
         range of the PLY's 32-bit floats"
    )]
    OutOfRange {
        id: u64,
        position: [f64; 3],
        radius: f64,
    },
    #[error("cloud point {index}: position {position:?} is not finite")]
    CloudPoint { index: usize, position: [f32; 3] },
    #[error("{vertices} vertices are more than the PLY's 32-bit vertex indices can number")]
    TooManyVertices { vertices: usize },
}

/// A unit icosphere: vertices on the unit sphere and triangles (outward winding). The
/// counts grow fourfold a subdivision: callers bound it ([`MAX_SUBDIVISIONS`]).
pub fn unit_icosphere(subdivisions: u32) -> (Vec<Vector3<f64>>, Vec<[u32; 3]>) {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut vertices: Vec<Vector3<f64>> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| Vector3::new(x, y, z).normalize())
    .collect();
    let mut faces: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..subdivisions {
        let mut midpoint: HashMap<(u32, u32), u32> = HashMap::new();
        let mut mid = |a: u32, b: u32, vertices: &mut Vec<Vector3<f64>>| -> u32 {
            let key = (a.min(b), a.max(b));
            *midpoint.entry(key).or_insert_with(|| {
                vertices.push(((vertices[a as usize] + vertices[b as usize]) / 2.0).normalize());
                (vertices.len() - 1) as u32
            })
        };
        let mut next = Vec::with_capacity(faces.len() * 4);
        for [a, b, c] in faces {
            let ab = mid(a, b, &mut vertices);
            let bc = mid(b, c, &mut vertices);
            let ca = mid(c, a, &mut vertices);
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        faces = next;
    }
    (vertices, faces)
}

/// A distinct, saturated colour for an id (golden-angle hue steps).
pub fn id_colour(id: u64) -> [u8; 3] {
    let hue = (id as f64 * 137.507_764_050_037_85).rem_euclid(360.0) / 60.0;
    let (s, v) = (0.85, 0.95);
    let c = v * s;
    let x = c * (1.0 - (hue % 2.0 - 1.0).abs());
    let (r, g, b) = match hue as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    let to_u8 = |f: f64| ((f + m) * 255.0).round().clamp(0.0, 255.0) as u8;
    [to_u8(r), to_u8(g), to_u8(b)]
}

/// The PLY file's bytes. Refuses (naming the map object or cloud point) what the file's
/// 32-bit floats and indices cannot hold, rather than writing `inf` or wrapped indices.
pub fn map_to_ply(
    map: &ObjectMap,
    cloud: &[ColouredPoint],
    options: &PlyOptions,
) -> Result<Vec<u8>, PlyError> {
    if options.subdivisions > MAX_SUBDIVISIONS {
        return Err(PlyError::Subdivisions(options.subdivisions));
    }
    let radius = options.sphere_radius;
    if !(radius.is_finite() && radius > 0.0) {
        return Err(PlyError::SphereRadius(radius));
    }
    let (unit_v, unit_f) = unit_icosphere(options.subdivisions);
    let objects: Vec<(u64, Vector3<f64>)> = map
        .objects
        .iter()
        .filter(|o| o.hits >= options.min_hits)
        .filter_map(|o| o.position_vector().map(|p| (o.id, p)))
        .collect();
    let n_vertex = objects.len() * unit_v.len() + cloud.len();
    let n_face = objects.len() * unit_f.len();
    if i32::try_from(n_vertex).is_err() {
        return Err(PlyError::TooManyVertices { vertices: n_vertex });
    }
    // Every sphere vertex as the file's f32, checked: a finite f64 beyond f32's range
    // would become `inf`.
    let mut sphere_vertices = Vec::with_capacity(objects.len() * unit_v.len());
    for &(id, centre) in &objects {
        let colour = id_colour(id);
        for u in &unit_v {
            let p = centre + u * radius;
            let p32 = [p.x as f32, p.y as f32, p.z as f32];
            if !p32.iter().all(|v| v.is_finite()) {
                return Err(PlyError::OutOfRange {
                    id,
                    position: centre.into(),
                    radius,
                });
            }
            sphere_vertices.push((p32, colour));
        }
    }
    if let Some(index) = cloud
        .iter()
        .position(|p| !p.position.iter().all(|v| v.is_finite()))
    {
        return Err(PlyError::CloudPoint {
            index,
            position: cloud[index].position,
        });
    }

    let mut header = String::new();
    let format = match options.format {
        PlyFormat::Ascii => "ascii",
        PlyFormat::BinaryLittleEndian => "binary_little_endian",
    };
    let _ = writeln!(header, "ply\nformat {format} 1.0");
    let _ = writeln!(
        header,
        "comment motdetr-track map of tracker {}: {} objects as spheres of radius {} m, {} cloud points",
        map.tracker,
        objects.len(),
        options.sphere_radius,
        cloud.len()
    );
    let _ = writeln!(
        header,
        "element vertex {n_vertex}\nproperty float x\nproperty float y\nproperty float z\n\
         property uchar red\nproperty uchar green\nproperty uchar blue"
    );
    let _ = writeln!(
        header,
        "element face {n_face}\nproperty list uchar int vertex_indices\nend_header"
    );

    let sphere_vertices = sphere_vertices.into_iter();
    let cloud_vertices = cloud.iter().map(|p| (p.position, p.colour));
    let faces = (0..objects.len()).flat_map(|k| {
        let base = (k * unit_v.len()) as u32;
        unit_f
            .iter()
            .map(move |f| [base + f[0], base + f[1], base + f[2]])
    });

    let mut out = header.into_bytes();
    match options.format {
        PlyFormat::Ascii => {
            let mut body = String::new();
            for (p, c) in sphere_vertices.chain(cloud_vertices) {
                let _ = writeln!(
                    body,
                    "{} {} {} {} {} {}",
                    p[0], p[1], p[2], c[0], c[1], c[2]
                );
            }
            for f in faces {
                let _ = writeln!(body, "3 {} {} {}", f[0], f[1], f[2]);
            }
            out.extend_from_slice(body.as_bytes());
        }
        PlyFormat::BinaryLittleEndian => {
            out.reserve(n_vertex * 15 + n_face * 13);
            for (p, c) in sphere_vertices.chain(cloud_vertices) {
                for v in p {
                    out.extend_from_slice(&v.to_le_bytes());
                }
                out.extend_from_slice(&c);
            }
            for f in faces {
                out.push(3);
                for i in f {
                    out.extend_from_slice(&(i as i32).to_le_bytes());
                }
            }
        }
    }
    Ok(out)
}

/// Writes the PLY atomically; a map [`map_to_ply`] refuses is an
/// [`std::io::ErrorKind::InvalidData`] error carrying its [`PlyError`], and nothing is
/// written.
pub fn write_map_ply(
    path: &Path,
    map: &ObjectMap,
    cloud: &[ColouredPoint],
    options: &PlyOptions,
) -> std::io::Result<()> {
    write_atomic(path, &map_to_ply_io(map, cloud, options)?)
}

/// [`map_to_ply`] for writers that return [`std::io::Error`].
pub(crate) fn map_to_ply_io(
    map: &ObjectMap,
    cloud: &[ColouredPoint],
    options: &PlyOptions,
) -> std::io::Result<Vec<u8>> {
    map_to_ply(map, cloud, options)
        .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidData, format!("map.ply: {e}")))
}

/// Why a point-cloud text file could not be read.
#[derive(Debug, Error)]
pub enum CloudFileError {
    #[error("{path}: {error}")]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{path}, line {line}: {message}")]
    Line {
        path: PathBuf,
        line: usize,
        message: String,
    },
}

/// Reads an `.xyzrgb` text cloud: one point per line, `x y z r g b`, separated by
/// spaces or commas, colours as integers 0-255; blank lines and `#` comments are
/// skipped. (Open3D and CloudCompare read and write this format.)
pub fn read_xyzrgb(path: &Path) -> Result<Vec<ColouredPoint>, CloudFileError> {
    let text = std::fs::read_to_string(path).map_err(|error| CloudFileError::Io {
        path: path.to_path_buf(),
        error,
    })?;
    let mut points = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let line_no = k + 1;
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let err = |message: String| CloudFileError::Line {
            path: path.to_path_buf(),
            line: line_no,
            message,
        };
        let fields: Vec<&str> = line
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|s| !s.is_empty())
            .collect();
        if fields.len() != 6 {
            return Err(err(format!(
                "expected 6 values (x y z r g b), found {}",
                fields.len()
            )));
        }
        let mut position = [0f32; 3];
        for (i, f) in fields[..3].iter().enumerate() {
            let v: f32 = f
                .parse()
                .map_err(|_| err(format!("coordinate {:?} is not a number", f)))?;
            if !v.is_finite() {
                return Err(err(format!("coordinate {v} is not finite")));
            }
            position[i] = v;
        }
        let mut colour = [0u8; 3];
        for (i, f) in fields[3..].iter().enumerate() {
            colour[i] = f
                .parse()
                .map_err(|_| err(format!("colour {:?} is not an integer 0-255", f)))?;
        }
        points.push(ColouredPoint { position, colour });
    }
    Ok(points)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::MapObject;

    fn map_of(n: usize) -> ObjectMap {
        ObjectMap {
            tracker: "test".into(),
            objects: (0..n)
                .map(|i| MapObject {
                    id: i as u64 + 1,
                    position: Some([i as f64, 0.0, 1.0]),
                    covariance: None,
                    hits: 2,
                    first_frame: 1,
                    last_frame: 2,
                })
                .collect(),
        }
    }

    #[test]
    fn icosphere_counts_and_radius() {
        for (s, v, f) in [(0, 12, 20), (1, 42, 80), (2, 162, 320)] {
            let (vs, fs) = unit_icosphere(s);
            assert_eq!((vs.len(), fs.len()), (v, f));
            assert!(vs.iter().all(|p| (p.norm() - 1.0).abs() < 1e-12));
            // Outward winding: each face normal points away from the centre.
            for [a, b, c] in fs {
                let (a, b, c) = (vs[a as usize], vs[b as usize], vs[c as usize]);
                assert!((b - a).cross(&(c - a)).dot(&(a + b + c)) > 0.0);
            }
        }
    }

    #[test]
    fn ascii_ply_has_declared_counts() {
        let cloud = [ColouredPoint {
            position: [0.5, 0.5, 0.5],
            colour: [10, 20, 30],
        }];
        let opts = PlyOptions {
            format: PlyFormat::Ascii,
            ..PlyOptions::default()
        };
        let text = String::from_utf8(map_to_ply(&map_of(3), &cloud, &opts).unwrap()).unwrap();
        assert!(text.contains("element vertex 127\n"));
        assert!(text.contains("element face 240\n"));
        let body: Vec<&str> = text.split("end_header\n").nth(1).unwrap().lines().collect();
        assert_eq!(body.len(), 127 + 240);
        assert_eq!(body[126], "0.5 0.5 0.5 10 20 30");
        assert!(body[127].starts_with("3 "));
    }

    #[test]
    fn binary_ply_size() {
        let bytes = map_to_ply(&map_of(2), &[], &PlyOptions::default()).unwrap();
        let header_end = bytes
            .windows(11)
            .position(|w| w == b"end_header\n")
            .unwrap()
            + 11;
        assert_eq!(bytes.len() - header_end, 84 * 15 + 160 * 13);
    }

    /// A finite f64 beyond f32's range would be written as `inf`; too many subdivisions
    /// would run out of memory: both are refused, naming the object or the setting.
    #[test]
    fn what_the_plys_32_bit_numbers_cannot_hold_is_refused() {
        let mut map = map_of(2);
        map.objects[1].position = Some([1e39, 0.0, 1.0]);
        let e = map_to_ply(&map, &[], &PlyOptions::default()).unwrap_err();
        assert!(
            matches!(e, PlyError::OutOfRange { id: 2, .. })
                && e.to_string().contains("map object 2"),
            "{e}"
        );
        // Within range once the sphere is added (f32::MAX minus a radius) is fine.
        map.objects[1].position = Some([3.0e38, 0.0, 1.0]);
        map_to_ply(&map, &[], &PlyOptions::default()).unwrap();

        let too_fine = PlyOptions {
            subdivisions: MAX_SUBDIVISIONS + 1,
            ..PlyOptions::default()
        };
        let e = map_to_ply(&map_of(1), &[], &too_fine).unwrap_err();
        assert!(matches!(e, PlyError::Subdivisions(7)), "{e}");
        let finest = PlyOptions {
            subdivisions: MAX_SUBDIVISIONS,
            ..PlyOptions::default()
        };
        assert!(map_to_ply(&map_of(1), &[], &finest).is_ok());

        let bad_cloud = [ColouredPoint {
            position: [0.0, f32::INFINITY, 0.0],
            colour: [0, 0, 0],
        }];
        let e = map_to_ply(&map_of(1), &bad_cloud, &PlyOptions::default()).unwrap_err();
        assert!(matches!(e, PlyError::CloudPoint { index: 0, .. }), "{e}");

        // Through the writer: an InvalidData error naming the object, and no file.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("map.ply");
        map.objects[1].position = Some([0.0, -1e300, 1.0]);
        let e = write_map_ply(&path, &map, &[], &PlyOptions::default()).unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::InvalidData);
        assert!(e.to_string().contains("map object 2"), "{e}");
        assert!(!path.exists() && !dir.path().join("map.ply.tmp").exists());
    }

    #[test]
    fn colours_differ_between_neighbouring_ids() {
        let c: Vec<[u8; 3]> = (1..=10).map(id_colour).collect();
        for i in 0..c.len() {
            for j in i + 1..c.len() {
                assert_ne!(c[i], c[j]);
            }
        }
    }

    #[test]
    fn xyzrgb_reader_errors_name_the_line() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.xyzrgb");
        std::fs::write(&p, "# cloud\n0 0 1 255 0 0\n\n1,2,3,4,5,6\n1 2 3 4 5\n").unwrap();
        match read_xyzrgb(&p) {
            Err(CloudFileError::Line { line: 5, .. }) => {}
            other => panic!("{other:?}"),
        }
        std::fs::write(&p, "0 0 1 255 0 0\n1,2,3,4,5,6\n").unwrap();
        assert_eq!(read_xyzrgb(&p).unwrap().len(), 2);
    }
}
