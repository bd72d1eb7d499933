//! Loop subdivision of a `loopsubdiv` shape, as pbrt-v4 does it when it loads the scene
//! (Loop 1987; pbrt-v4 §C.3 of the online edition's "Loop subdivision surfaces"): each level
//! splits every triangle into four, moves the old ("even") vertices by the β-weighted mask
//! and places the new ("odd") ones by the 3/8, 1/8 edge mask; boundaries use the 1D cubic
//! B-spline masks. After the last level every vertex is pushed to its limit position.
//! Shading normals are the area-weighted face normals around each vertex (pbrt takes them
//! from the limit tangents; the two agree to the mesh's resolution).

use super::shapes::ObjectMesh;
use glam::Vec3;
use std::collections::HashMap;

/// Most triangles a subdivision may produce.
pub const MAX_SUBDIVIDED_TRIANGLES: usize = 50_000_000;

/// pbrt's β for an interior vertex of valence `n`.
fn beta(n: usize) -> f32 {
    if n == 3 {
        3.0 / 16.0
    } else {
        3.0 / (8.0 * n as f32)
    }
}

/// pbrt's limit-position weight γ for an interior vertex of valence `n`.
fn loop_gamma(n: usize) -> f32 {
    1.0 / (n as f32 + 3.0 / (8.0 * beta(n)))
}

struct Topology {
    /// For each undirected edge (low, high): the vertices opposite it in its faces.
    edges: HashMap<(u32, u32), Vec<u32>>,
    /// Each vertex's neighbours, and the neighbours along boundary edges.
    neighbours: Vec<Vec<u32>>,
    boundary: Vec<Vec<u32>>,
}

fn key(a: u32, b: u32) -> (u32, u32) {
    (a.min(b), a.max(b))
}

fn topology(vertex_count: usize, triangles: &[[u32; 3]]) -> Topology {
    let mut edges: HashMap<(u32, u32), Vec<u32>> = HashMap::with_capacity(triangles.len() * 3 / 2);
    for t in triangles {
        for k in 0..3 {
            let (a, b, c) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
            edges.entry(key(a, b)).or_default().push(c);
        }
    }
    let mut neighbours = vec![Vec::new(); vertex_count];
    let mut boundary = vec![Vec::new(); vertex_count];
    for (&(a, b), opposite) in &edges {
        neighbours[a as usize].push(b);
        neighbours[b as usize].push(a);
        // An edge of one face (or of more than two, non-manifold) is a crease: the
        // boundary rules keep it sharp instead of reading a ring that is not there.
        if opposite.len() != 2 {
            boundary[a as usize].push(b);
            boundary[b as usize].push(a);
        }
    }
    Topology { edges, neighbours, boundary }
}

/// The even-vertex (`limit == false`) or limit-position (`limit == true`) rule at `v`.
fn vertex_rule(v: usize, p: &[Vec3], topo: &Topology, limit: bool) -> Vec3 {
    let ring = &topo.neighbours[v];
    let edge = &topo.boundary[v];
    if ring.is_empty() {
        return p[v];
    }
    if !edge.is_empty() {
        if edge.len() != 2 {
            return p[v]; // a corner of several creases stays put
        }
        let (a, b) = (p[edge[0] as usize], p[edge[1] as usize]);
        let w = if limit { 1.0 / 5.0 } else { 1.0 / 8.0 };
        return (1.0 - 2.0 * w) * p[v] + w * (a + b);
    }
    let n = ring.len();
    let w = if limit { loop_gamma(n) } else { beta(n) };
    let sum: Vec3 = ring.iter().map(|&i| p[i as usize]).sum();
    (1.0 - n as f32 * w) * p[v] + w * sum
}

/// Subdivides `control` `levels` times (0: the control mesh pushed to its limit surface).
pub fn subdivide(control: &ObjectMesh, levels: u32) -> Result<ObjectMesh, String> {
    let mut expected = control.triangles.len();
    for _ in 0..levels {
        expected = expected.saturating_mul(4);
    }
    if expected > MAX_SUBDIVIDED_TRIANGLES {
        return Err(format!(
            "{levels} levels of subdivision of {} triangles make {expected}, over the limit of \
             {MAX_SUBDIVIDED_TRIANGLES}",
            control.triangles.len()
        ));
    }
    let mut p = control.positions.clone();
    let mut triangles = control.triangles.clone();
    for _ in 0..levels {
        let topo = topology(p.len(), &triangles);
        let mut next: Vec<Vec3> = (0..p.len()).map(|v| vertex_rule(v, &p, &topo, false)).collect();
        let mut odd: HashMap<(u32, u32), u32> = HashMap::with_capacity(topo.edges.len());
        for (&(a, b), opposite) in &topo.edges {
            let (pa, pb) = (p[a as usize], p[b as usize]);
            let q = if opposite.len() == 2 {
                0.375 * (pa + pb) + 0.125 * (p[opposite[0] as usize] + p[opposite[1] as usize])
            } else {
                0.5 * (pa + pb)
            };
            odd.insert((a, b), next.len() as u32);
            next.push(q);
        }
        let mut split = Vec::with_capacity(triangles.len() * 4);
        for t in &triangles {
            let [a, b, c] = *t;
            let m = |x: u32, y: u32| odd[&key(x, y)];
            let (ab, bc, ca) = (m(a, b), m(b, c), m(c, a));
            split.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        p = next;
        triangles = split;
    }
    let topo = topology(p.len(), &triangles);
    let limit: Vec<Vec3> = (0..p.len()).map(|v| vertex_rule(v, &p, &topo, true)).collect();
    let mut normals = vec![Vec3::ZERO; limit.len()];
    for t in &triangles {
        let [a, b, c] = t.map(|i| limit[i as usize]);
        let n = (b - a).cross(c - a);
        for &i in t {
            normals[i as usize] += n;
        }
    }
    let normals = normals.into_iter().map(|n| n.normalize_or_zero()).collect();
    Ok(ObjectMesh { positions: limit, normals: Some(normals), triangles })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn octahedron() -> ObjectMesh {
        let positions = vec![Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z];
        let triangles = vec![
            [0, 2, 4],
            [2, 1, 4],
            [1, 3, 4],
            [3, 0, 4],
            [2, 0, 5],
            [1, 2, 5],
            [3, 1, 5],
            [0, 3, 5],
        ];
        ObjectMesh { positions, normals: None, triangles }
    }

    #[test]
    fn each_level_quadruples_the_triangles_and_keeps_a_closed_mesh_closed() {
        let m = subdivide(&octahedron(), 3).unwrap();
        assert_eq!(m.triangles.len(), 8 * 64);
        // Euler characteristic of a sphere: V − E + F = 2, with E = 3F/2.
        let f = m.triangles.len() as i64;
        assert_eq!(m.positions.len() as i64 - 3 * f / 2 + f, 2);
        // The limit surface lies inside the control polyhedron.
        for p in &m.positions {
            assert!(p.x.abs() + p.y.abs() + p.z.abs() <= 1.0 + 1e-5, "{p}");
        }
        // A vertex's limit position does not depend on how often the mesh was subdivided
        // first (the even and limit masks must agree for that): for the octahedron's
        // valence-4 corners, γ = 1/8, so (1 − 4/8)·X + (Y − Y + Z − Z)/8 = X/2.
        for levels in 0..4 {
            let m = subdivide(&octahedron(), levels).unwrap();
            assert!(
                (m.positions[0] - Vec3::new(0.5, 0.0, 0.0)).length() < 1e-5,
                "{}",
                m.positions[0]
            );
        }
        // Normals point outwards.
        for (p, n) in m.positions.iter().zip(m.normals.as_ref().unwrap()) {
            assert!(p.dot(*n) > 0.0);
        }
    }

    #[test]
    fn a_flat_patch_stays_flat_and_its_boundary_stays_on_its_edge() {
        let square = ObjectMesh {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y],
            normals: None,
            triangles: vec![[0, 1, 2], [0, 2, 3]],
        };
        let m = subdivide(&square, 2).unwrap();
        assert_eq!(m.triangles.len(), 32);
        // pbrt's counts: each level adds one vertex per edge (V' = V + E, E' = 2E + 3F):
        // 4 + 5 = 9 vertices and 16 edges after one level, 9 + 16 = 25 after two.
        assert_eq!(subdivide(&square, 1).unwrap().positions.len(), 9);
        assert_eq!(m.positions.len(), 25);
        assert!(m.positions.iter().all(|p| p.z == 0.0));
        assert!(m.positions.iter().all(|p| p.x >= 0.0 && p.x <= 1.0 && p.y >= 0.0 && p.y <= 1.0));
    }

    #[test]
    fn absurd_levels_are_refused_before_any_work() {
        let e = subdivide(&octahedron(), 20).unwrap_err();
        assert!(e.contains("over the limit"), "{e}");
    }
}
