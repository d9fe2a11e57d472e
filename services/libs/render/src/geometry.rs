//! Unit primitive meshes, drawn instanced with a per-instance rotation, translation and scale.
//!
//! Every mesh is closed with counter-clockwise front faces seen from outside, in its own frame:
//! the box spans [-1, 1]³ (scaled by half extents), the sphere has radius 1 and the cylinder
//! radius 1 along z from -1 to 1 (scaled by radius and half length). Capsules are a cylinder and
//! two spheres.

use bytemuck::{Pod, Zeroable};

/// One vertex of a unit mesh.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct Vertex {
    /// Position in the mesh frame.
    pub position: [f32; 3],
    /// Outward unit normal in the mesh frame.
    pub normal: [f32; 3],
}

/// Which unit mesh an instance draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Primitive {
    /// [-1, 1]³.
    Box,
    /// Radius 1.
    Sphere,
    /// Radius 1, z from -1 to 1.
    Cylinder,
}

impl Primitive {
    /// Every primitive in draw order.
    pub const ALL: [Primitive; 3] = [Primitive::Box, Primitive::Sphere, Primitive::Cylinder];
}

/// A unit mesh: vertices and triangle indices.
#[derive(Debug, Clone, Default)]
pub struct Mesh {
    /// Vertices.
    pub vertices: Vec<Vertex>,
    /// Triangles, three indices each, counter-clockwise seen from outside.
    pub indices: Vec<u32>,
}

impl Mesh {
    /// The unit mesh of `primitive`.
    pub fn of(primitive: Primitive) -> Mesh {
        match primitive {
            Primitive::Box => unit_box(),
            Primitive::Sphere => unit_sphere(12, 8),
            Primitive::Cylinder => unit_cylinder(14),
        }
    }

    fn push(&mut self, position: [f32; 3], normal: [f32; 3]) -> u32 {
        self.vertices.push(Vertex { position, normal });
        (self.vertices.len() - 1) as u32
    }
}

fn unit_box() -> Mesh {
    let mut mesh = Mesh::default();
    // Each face: its normal axis and sign; the two in-face axes (u, v) chosen so u × v = normal.
    for axis in 0..3 {
        for sign in [1.0_f32, -1.0] {
            let (u_axis, v_axis) = ((axis + 1) % 3, (axis + 2) % 3);
            let mut normal = [0.0; 3];
            normal[axis] = sign;
            let corner = |u: f32, v: f32| {
                let mut p = [0.0; 3];
                p[axis] = sign;
                p[u_axis] = u;
                p[v_axis] = v * sign;
                p
            };
            let a = mesh.push(corner(-1.0, -1.0), normal);
            let b = mesh.push(corner(1.0, -1.0), normal);
            let c = mesh.push(corner(1.0, 1.0), normal);
            let d = mesh.push(corner(-1.0, 1.0), normal);
            mesh.indices.extend([a, b, c, a, c, d]);
        }
    }
    mesh
}

fn unit_sphere(segments: u32, rings: u32) -> Mesh {
    let mut mesh = Mesh::default();
    for ring in 0..=rings {
        let polar = std::f32::consts::PI * ring as f32 / rings as f32;
        for seg in 0..=segments {
            let azimuth = std::f32::consts::TAU * seg as f32 / segments as f32;
            let p = [
                polar.sin() * azimuth.cos(),
                polar.sin() * azimuth.sin(),
                polar.cos(),
            ];
            mesh.push(p, p);
        }
    }
    let row = segments + 1;
    for ring in 0..rings {
        for seg in 0..segments {
            let a = ring * row + seg;
            let b = a + row;
            // Rings go from +z down; azimuth grows counter-clockwise about z.
            mesh.indices.extend([a, b, a + 1, a + 1, b, b + 1]);
        }
    }
    mesh
}

fn unit_cylinder(segments: u32) -> Mesh {
    let mut mesh = Mesh::default();
    for seg in 0..=segments {
        let azimuth = std::f32::consts::TAU * seg as f32 / segments as f32;
        let (s, c) = azimuth.sin_cos();
        mesh.push([c, s, -1.0], [c, s, 0.0]);
        mesh.push([c, s, 1.0], [c, s, 0.0]);
    }
    for seg in 0..segments {
        let a = 2 * seg;
        mesh.indices.extend([a, a + 2, a + 1, a + 1, a + 2, a + 3]);
    }
    for (z, normal) in [(1.0_f32, [0.0, 0.0, 1.0]), (-1.0, [0.0, 0.0, -1.0])] {
        let centre = mesh.push([0.0, 0.0, z], normal);
        let first = mesh.vertices.len() as u32;
        for seg in 0..segments {
            let azimuth = std::f32::consts::TAU * seg as f32 / segments as f32;
            let (s, c) = azimuth.sin_cos();
            mesh.push([c, s, z], normal);
        }
        for seg in 0..segments {
            let a = first + seg;
            let b = first + (seg + 1) % segments;
            if z > 0.0 {
                mesh.indices.extend([centre, a, b]);
            } else {
                mesh.indices.extend([centre, b, a]);
            }
        }
    }
    mesh
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
        [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
    }

    fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    }

    /// Back-face culling drops triangles wound the wrong way: every face must turn outwards.
    #[test]
    fn every_triangle_faces_outwards() {
        for primitive in Primitive::ALL {
            let mesh = Mesh::of(primitive);
            assert_eq!(mesh.indices.len() % 3, 0);
            for tri in mesh.indices.chunks(3) {
                let [a, b, c] = [0, 1, 2].map(|k| mesh.vertices[tri[k] as usize].position);
                let n = cross(sub(b, a), sub(c, a));
                let area2 = n.iter().map(|v| v * v).sum::<f32>();
                if area2 < 1e-12 {
                    continue; // Degenerate triangles at the sphere's poles.
                }
                let centroid = [0, 1, 2].map(|k| (a[k] + b[k] + c[k]) / 3.0);
                let outward = n.iter().zip(centroid).map(|(n, p)| n * p).sum::<f32>();
                assert!(
                    outward > 0.0,
                    "{primitive:?} triangle {tri:?} faces inwards"
                );
            }
        }
    }
}
