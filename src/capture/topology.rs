//! Mesh topology: every undirected edge with the triangles that use it.
//! One triangle: a boundary edge; two: interior; three or more: non-manifold.

/// Marks a triangle side that has no edge (a side joining a vertex to itself).
pub const NO_EDGE: u32 = u32::MAX;

/// Undirected edges in a compressed layout: edge `e` joins `vertices[e]`
/// (smaller index first) and is used by `incident(e)`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EdgeTable {
    /// Edge endpoints, sorted, smaller vertex first.
    pub vertices: Vec<[u32; 2]>,
    offsets: Vec<u32>,
    incident: Vec<u32>,
    /// Per triangle, the edge of each side: side `k` joins corners `k` and `(k+1) % 3`.
    pub triangle_edges: Vec<[u32; 3]>,
}

impl EdgeTable {
    /// Builds the table; a triangle using the same edge twice is listed once.
    pub fn new(triangles: &[[u32; 3]]) -> EdgeTable {
        let mut sides: Vec<([u32; 2], u32, u8)> = Vec::with_capacity(triangles.len() * 3);
        for (t, tri) in triangles.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                if a != b {
                    sides.push(([a.min(b), a.max(b)], t as u32, k as u8));
                }
            }
        }
        sides.sort_unstable();
        let mut vertices = Vec::new();
        let mut offsets = vec![0u32];
        let mut incident = Vec::new();
        let mut triangle_edges = vec![[NO_EDGE; 3]; triangles.len()];
        for (i, &(key, t, k)) in sides.iter().enumerate() {
            if i == 0 || sides[i - 1].0 != key {
                if i > 0 {
                    offsets.push(incident.len() as u32);
                }
                vertices.push(key);
            }
            let e = (vertices.len() - 1) as u32;
            triangle_edges[t as usize][k as usize] = e;
            if incident.last() != Some(&t) || offsets.last() == Some(&(incident.len() as u32)) {
                incident.push(t);
            }
        }
        if !vertices.is_empty() {
            offsets.push(incident.len() as u32);
        }
        EdgeTable {
            vertices,
            offsets,
            incident,
            triangle_edges,
        }
    }

    /// Number of edges.
    pub fn len(&self) -> usize {
        self.vertices.len()
    }

    /// Whether the table has no edges.
    pub fn is_empty(&self) -> bool {
        self.vertices.is_empty()
    }

    /// The triangles that use edge `e`, in increasing order.
    pub fn incident(&self, e: usize) -> &[u32] {
        &self.incident[self.offsets[e] as usize..self.offsets[e + 1] as usize]
    }

    /// Edges used by exactly one triangle.
    pub fn boundary_count(&self) -> usize {
        (0..self.len())
            .filter(|&e| self.incident(e).len() == 1)
            .count()
    }

    /// Edges used by exactly two triangles.
    pub fn interior_count(&self) -> usize {
        (0..self.len())
            .filter(|&e| self.incident(e).len() == 2)
            .count()
    }

    /// Edges used by three or more triangles.
    pub fn non_manifold_count(&self) -> usize {
        (0..self.len())
            .filter(|&e| self.incident(e).len() >= 3)
            .count()
    }
}
