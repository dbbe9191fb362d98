//! A triangle mesh read from a Wavefront OBJ file.
//!
//! Read: `v x y z` (extra numbers, such as a `w` or vertex colours, are ignored) and `f` lines;
//! every other statement (`vt`, `vn`, `o`, `g`, `s`, `usemtl`, `mtllib`, `l`, ...) and comments
//! (`#` to the end of the line) are skipped. A face lists at least 3 vertex references, each `i`,
//! `i/t`, `i//n` or `i/t/n`: only `i` is used, 1-based (`1` is the first vertex of the file) or
//! negative (`-1` is the last vertex read so far). A polygon of `k` vertices is cut into the fan
//! `(0, 1, 2), (0, 2, 3), ... (0, k-2, k-1)`: `k - 2` triangles.
//!
//! Built from the triangles:
//! - particles: the vertices that some face uses, in file order (unused vertices are dropped);
//!   each gets a third of the area of every triangle it belongs to times the surface density
//!   (lumped mass, `m_i = density sum_{t ∋ i} A_t / 3`);
//! - structural springs: one per distinct edge (`E` springs);
//! - bend springs (optional): for every edge shared by two triangles, one between their two
//!   opposite vertices (an edge shared by `k > 2` triangles gives one per pair, `k(k-1)/2`);
//! - triangles with rest `(u, v)` in their own plane: `u` along the first edge, counter-clockwise.
//!
//! Errors ([`ObjError`]) name the file and the line: a face index out of range (or 0), a face of
//! fewer than 3 vertices, a malformed number, a degenerate (zero-area) triangle, and a mesh without
//! triangles.

use super::{cross, dot, norm, sub, SpringKind, SpringParams, Structure, Tri};
use std::collections::HashMap;
use std::path::Path;

/// Why an OBJ file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ObjError {
    /// the file could not be read
    #[error("{file}: {source}")]
    Io {
        /// file name
        file: String,
        /// the I/O error
        source: std::io::Error,
    },
    /// a number that does not parse (a coordinate or a face index)
    #[error("{file}: line {line}: malformed number '{token}'")]
    Malformed {
        /// file name
        file: String,
        /// 1-based line number
        line: usize,
        /// the text at fault
        token: String,
    },
    /// a vertex with fewer than 3 coordinates
    #[error("{file}: line {line}: a vertex needs 3 coordinates, found {found}")]
    ShortVertex {
        /// file name
        file: String,
        /// 1-based line number
        line: usize,
        /// coordinates found
        found: usize,
    },
    /// a face index that is 0 or refers to a vertex not defined (yet)
    #[error("{file}: line {line}: face index {index} is out of range ({vertices} vertices defined so far)")]
    BadIndex {
        /// file name
        file: String,
        /// 1-based line number
        line: usize,
        /// the index as written
        index: i64,
        /// vertices defined before this line
        vertices: usize,
    },
    /// a face with fewer than 3 vertices
    #[error("{file}: line {line}: a face needs at least 3 vertices, found {found}")]
    ShortFace {
        /// file name
        file: String,
        /// 1-based line number
        line: usize,
        /// vertices found
        found: usize,
    },
    /// a triangle of zero area (repeated or collinear vertices)
    #[error("{file}: line {line}: degenerate triangle (vertices {} {} {}, 1-based) has zero area", .vertices[0], .vertices[1], .vertices[2])]
    Degenerate {
        /// file name
        file: String,
        /// 1-based line number
        line: usize,
        /// its vertices, 1-based as in the file
        vertices: [usize; 3],
    },
    /// no triangles at all
    #[error("{file}: the mesh has no faces (an OBJ mesh needs at least one triangle)")]
    Empty {
        /// file name
        file: String,
    },
    /// the file or the structure it describes would not fit in memory
    #[error("{file}: {message}")]
    TooLarge {
        /// file name
        file: String,
        /// what is too large
        message: String,
    },
    /// a bad option (density)
    #[error("{file}: {message}")]
    Options {
        /// file name
        file: String,
        /// what is wrong
        message: String,
    },
}

impl ObjError {
    /// The 1-based line at fault, when there is one.
    pub fn line(&self) -> Option<usize> {
        match self {
            ObjError::Malformed { line, .. }
            | ObjError::ShortVertex { line, .. }
            | ObjError::BadIndex { line, .. }
            | ObjError::ShortFace { line, .. }
            | ObjError::Degenerate { line, .. } => Some(*line),
            _ => None,
        }
    }
}

/// How an OBJ mesh becomes a structure.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObjOptions {
    /// surface density (kg/m^2, > 0)
    pub density: f64,
    /// edge springs
    pub structural: SpringParams,
    /// springs across shared edges, or `None` for none
    pub bend: Option<SpringParams>,
}

impl Default for ObjOptions {
    fn default() -> Self {
        ObjOptions {
            density: 1.0,
            structural: SpringParams::default(),
            bend: None,
        }
    }
}

/// Reads the OBJ file at `path` (see the module documentation).
pub fn read_obj(path: &Path, opts: &ObjOptions) -> Result<Structure, ObjError> {
    let file = path.display().to_string();
    let text = crate::limits::read_input(path).map_err(|source| ObjError::Io {
        file: file.clone(),
        source,
    })?;
    parse_obj(&text, &file, opts)
}

/// Parses OBJ `text`; `file` names it in errors.
pub fn parse_obj(text: &str, file: &str, opts: &ObjOptions) -> Result<Structure, ObjError> {
    if !(opts.density.is_finite() && opts.density > 0.0) {
        return Err(ObjError::Options {
            file: file.to_string(),
            message: format!("density must be > 0 kg/m^2, found {}", opts.density),
        });
    }
    let (verts, tris) = read_statements(text, file)?;
    if tris.is_empty() {
        return Err(ObjError::Empty {
            file: file.to_string(),
        });
    }
    let (mut s, map) = used_vertices(&verts, &tris, opts);
    let edges = add_triangles(&mut s, &tris, &map, opts.density);
    check_size(&s, &edges.list, &edges.triangles, opts, file)?;
    add_springs(&mut s, &edges, opts);
    Ok(s)
}

/// What an OBJ file says: its vertices and the triangles of its faces (0-based file vertex
/// indices), in file order.
type Statements = (Vec<[f64; 3]>, Vec<[usize; 3]>);

/// The vertices (`v`) and the triangles of the faces (`f`, cut into fans) of OBJ `text`; other
/// statements are skipped.
fn read_statements(text: &str, file: &str) -> Result<Statements, ObjError> {
    let mut verts: Vec<[f64; 3]> = Vec::new();
    let mut tris: Vec<[usize; 3]> = Vec::new();
    for (ln, raw) in text.lines().enumerate() {
        let line = ln + 1;
        let body = raw.split('#').next().unwrap_or("");
        let mut tokens = body.split_whitespace();
        match tokens.next() {
            Some("v") => verts.push(vertex(tokens, file, line)?),
            Some("f") => {
                let idx = face(tokens, verts.len(), file, line)?;
                fan(&idx, &verts, file, line, &mut tris)?;
            }
            _ => {}
        }
    }
    Ok((verts, tris))
}

/// A `v x y z` statement's first three numbers (finite).
fn vertex<'a>(tokens: impl Iterator<Item = &'a str>, file: &str, line: usize) -> Result<[f64; 3], ObjError> {
    let mut q = [0.0; 3];
    let mut found = 0;
    for tok in tokens.take(3) {
        q[found] = tok
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(|| ObjError::Malformed {
                file: file.to_string(),
                line,
                token: tok.to_string(),
            })?;
        found += 1;
    }
    if found < 3 {
        return Err(ObjError::ShortVertex {
            file: file.to_string(),
            line,
            found,
        });
    }
    Ok(q)
}

/// An `f` statement's vertex references (`i`, `i/t`, `i//n`, `i/t/n`; 1-based or negative) as
/// 0-based indices among the `n_verts` vertices read so far; at least 3.
fn face<'a>(
    tokens: impl Iterator<Item = &'a str>,
    n_verts: usize,
    file: &str,
    line: usize,
) -> Result<Vec<usize>, ObjError> {
    let mut idx = Vec::new();
    for tok in tokens {
        let first = tok.split('/').next().unwrap_or("");
        let i: i64 = first.parse().map_err(|_| ObjError::Malformed {
            file: file.to_string(),
            line,
            token: tok.to_string(),
        })?;
        let n = n_verts as i64;
        let r = if i > 0 { i - 1 } else { n + i };
        if i == 0 || r < 0 || r >= n {
            return Err(ObjError::BadIndex {
                file: file.to_string(),
                line,
                index: i,
                vertices: n_verts,
            });
        }
        idx.push(r as usize);
    }
    if idx.len() < 3 {
        return Err(ObjError::ShortFace {
            file: file.to_string(),
            line,
            found: idx.len(),
        });
    }
    Ok(idx)
}

/// The fan `(0, 1, 2), (0, 2, 3), ...` of a face, each triangle checked for a non-zero area.
fn fan(
    idx: &[usize],
    verts: &[[f64; 3]],
    file: &str,
    line: usize,
    tris: &mut Vec<[usize; 3]>,
) -> Result<(), ObjError> {
    for k in 1..idx.len() - 1 {
        let t = [idx[0], idx[k], idx[k + 1]];
        let (a, b, c) = (verts[t[0]], verts[t[1]], verts[t[2]]);
        let area2 = norm(cross(sub(b, a), sub(c, a)));
        let lmax = norm(sub(b, a)).max(norm(sub(c, b))).max(norm(sub(a, c)));
        if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] || area2.is_nan() || area2 <= 1e-12 * lmax * lmax {
            return Err(ObjError::Degenerate {
                file: file.to_string(),
                line,
                vertices: t.map(|p| p + 1),
            });
        }
        tris.push(t);
    }
    Ok(())
}

/// A structure holding the vertices some triangle uses, in file order (mass 0 so far), and the
/// map from file vertex to particle (`usize::MAX` for the unused ones).
fn used_vertices(verts: &[[f64; 3]], tris: &[[usize; 3]], opts: &ObjOptions) -> (Structure, Vec<usize>) {
    let mut used = vec![false; verts.len()];
    for t in tris {
        for &p in t {
            used[p] = true;
        }
    }
    let mut map = vec![usize::MAX; verts.len()];
    let mut s = Structure::new(3);
    s.set_param(SpringKind::Structural, opts.structural);
    if let Some(b) = opts.bend {
        s.set_param(SpringKind::Bend, b);
    }
    for (p, q) in verts.iter().enumerate() {
        if used[p] {
            map[p] = s.push_particle(q, 0.0);
        }
    }
    (s, map)
}

/// The distinct edges of a mesh in order of first appearance, and for each the index in that
/// list and the vertices opposite it in its triangles.
struct Edges {
    list: Vec<[usize; 2]>,
    triangles: HashMap<[usize; 2], (usize, Vec<usize>)>,
}

/// Adds the triangles (rest `(u, v)`: `u` along the first edge) and their lumped masses to `s`;
/// returns the edges.
fn add_triangles(s: &mut Structure, tris: &[[usize; 3]], map: &[usize], density: f64) -> Edges {
    let mut edges = Edges {
        list: Vec::new(),
        triangles: HashMap::new(),
    };
    for t in tris {
        let t = t.map(|p| map[p]);
        let (a, b, c) = (s.point3(t[0]), s.point3(t[1]), s.point3(t[2]));
        let (e1, e2) = (sub(b, a), sub(c, a));
        let area = 0.5 * norm(cross(e1, e2));
        for &p in &t {
            s.mass[p] += density * area / 3.0;
        }
        let l1 = norm(e1);
        let u1 = [e1[0] / l1, e1[1] / l1, e1[2] / l1];
        let cu = dot(e2, u1);
        let cv = norm(cross(u1, e2));
        s.triangles.push(Tri {
            v: t,
            uv: [[0.0, 0.0], [l1, 0.0], [cu, cv]],
        });
        for (k, &opp) in t.iter().enumerate() {
            let (p, q) = (t[(k + 1) % 3], t[(k + 2) % 3]);
            let key = [p.min(q), p.max(q)];
            let n_edges = edges.list.len();
            let entry = edges
                .triangles
                .entry(key)
                .or_insert_with(|| (n_edges, Vec::new()));
            if entry.0 == n_edges {
                edges.list.push(key);
            }
            entry.1.push(opp);
        }
    }
    edges
}

/// One structural spring per edge, then (with `opts.bend`) one bend spring per pair of triangles
/// sharing an edge, between their opposite vertices.
fn add_springs(s: &mut Structure, edges: &Edges, opts: &ObjOptions) {
    for e in &edges.list {
        s.push_spring(e[0], e[1], SpringKind::Structural);
    }
    if opts.bend.is_some() {
        for e in &edges.list {
            let opp = &edges.triangles[e].1;
            for i in 0..opp.len() {
                for j in i + 1..opp.len() {
                    if opp[i] != opp[j] {
                        s.push_spring(opp[i], opp[j], SpringKind::Bend);
                    }
                }
            }
        }
    }
}

/// Refuses a mesh whose structure would not fit in memory, counted before it is made: an edge
/// shared by `k` triangles gives `k (k - 1) / 2` bend springs.
fn check_size(
    s: &Structure,
    edges: &[[usize; 2]],
    edge_tris: &HashMap<[usize; 2], (usize, Vec<usize>)>,
    opts: &ObjOptions,
    file: &str,
) -> Result<(), ObjError> {
    let bends = if opts.bend.is_some() {
        edges.iter().try_fold(0usize, |acc, e| {
            let k = edge_tris[e].1.len();
            acc.checked_add(k.checked_mul(k.saturating_sub(1))? / 2)
        })
    } else {
        Some(0)
    };
    let size = bends.and_then(|b| {
        Some(super::Size {
            particles: s.n_particles(),
            springs: edges.len().checked_add(b)?,
            triangles: s.triangles.len(),
            tetrahedra: 0,
        })
    });
    super::Size::check(size, "the mesh", 0.0, crate::limits::max_memory()).map_err(|message| {
        ObjError::TooLarge {
            file: file.to_string(),
            message,
        }
    })?;
    Ok(())
}
