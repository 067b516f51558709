//! Gmsh meshes (`geometry.mesh`, issue 14): the closed loops of a Gmsh MSH 4.1 file's line
//! elements (ASCII or binary), each element named by its curve's Physical Curve.
//!
//! Read: `$MeshFormat` (version 4.1, file type 0 ASCII or 1 binary, 8-byte size_t),
//! `$PhysicalNames` (dimension 1), `$Entities` (the physical tags of each curve), `$Nodes`
//! (x, y; z must be 0) and `$Elements` (type 1, two-node lines, on curves; other types are
//! skipped). The line elements are chained into closed loops and at most one open chain, a
//! half-plane's free surface; their edges keep their physical names, so `[load] boundary` and
//! the interface (the loop named `interface`) refer to them. Every problem names the file and
//! the entity: a version other than 4.1, a curve without a physical name, a node where the
//! lines neither form a closed loop nor end the one open chain.

use crate::{Error, Result};
use std::collections::HashMap;
use std::path::Path;

/// Largest mesh file read, bytes.
pub const MAX_MESH_BYTES: u64 = 1 << 30;

/// One closed loop of line elements: its vertices in order and the name of the edge from
/// vertex k to vertex k + 1.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshLoop {
    /// Vertices [x, y].
    pub vertices: Vec<[f64; 2]>,
    /// Physical name of each edge.
    pub edge_names: Vec<String>,
}

fn bad(path: &Path, problem: impl std::fmt::Display) -> Error {
    Error::invalid("geometry.mesh", format!("{}: {problem}", path.display()))
}

/// The closed loops and the open free surface of the line elements of the MSH 4.1 file at
/// `path`.
pub fn read_boundaries(path: &Path) -> Result<MeshBoundaries> {
    let meta = std::fs::metadata(path).map_err(|e| bad(path, format!("cannot read: {e}")))?;
    if meta.len() > MAX_MESH_BYTES {
        return Err(bad(path, format!("{} bytes is more than the {MAX_MESH_BYTES} read", meta.len())));
    }
    let bytes = std::fs::read(path).map_err(|e| bad(path, format!("cannot read: {e}")))?;
    let mesh = parse(&bytes).map_err(|e| bad(path, e))?;
    boundaries(&mesh).map_err(|e| bad(path, e))
}

/// What the reader keeps of a file.
#[derive(Debug, Default)]
struct Msh {
    /// Physical names of dimension 1, by tag.
    names: HashMap<i32, String>,
    /// Physical tags of each curve entity.
    curve_tags: HashMap<i32, Vec<i32>>,
    /// Node coordinates by tag.
    nodes: HashMap<u64, [f64; 2]>,
    /// Two-node lines: (curve entity, first node, second node).
    lines: Vec<(i32, u64, u64)>,
}

/// A cursor over the file: text tokens, or binary values after a text header.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
    binary: bool,
}

impl<'a> Reader<'a> {
    fn skip_space(&mut self) {
        while self.at < self.bytes.len() && self.bytes[self.at].is_ascii_whitespace() {
            self.at += 1;
        }
    }

    /// The next whitespace-separated token (text), or a quoted string with its quotes.
    fn token(&mut self) -> std::result::Result<&'a str, String> {
        self.skip_space();
        let start = self.at;
        if self.bytes.get(self.at) == Some(&b'"') {
            self.at += 1;
            while self.at < self.bytes.len() && self.bytes[self.at] != b'"' {
                self.at += 1;
            }
            self.at = (self.at + 1).min(self.bytes.len());
        } else {
            while self.at < self.bytes.len() && !self.bytes[self.at].is_ascii_whitespace() {
                self.at += 1;
            }
        }
        if start == self.at {
            return Err("the file ends early".into());
        }
        std::str::from_utf8(&self.bytes[start..self.at]).map_err(|_| "text that is not UTF-8".to_string())
    }

    fn number<T: std::str::FromStr>(&mut self, what: &str) -> std::result::Result<T, String> {
        let t = self.token()?;
        t.parse().map_err(|_| format!("expected {what}, got \"{t}\""))
    }

    fn raw<const N: usize>(&mut self) -> std::result::Result<[u8; N], String> {
        let b = self.bytes.get(self.at..self.at + N).ok_or("the file ends early in binary data")?;
        self.at += N;
        Ok(b.try_into().expect("N bytes"))
    }

    /// An int (4 bytes in binary).
    fn int(&mut self, what: &str) -> std::result::Result<i32, String> {
        if self.binary { Ok(i32::from_le_bytes(self.raw()?)) } else { self.number(what) }
    }

    /// A size_t (8 bytes in binary).
    fn size(&mut self, what: &str) -> std::result::Result<u64, String> {
        if self.binary { Ok(u64::from_le_bytes(self.raw()?)) } else { self.number(what) }
    }

    /// A double (8 bytes in binary).
    fn double(&mut self, what: &str) -> std::result::Result<f64, String> {
        if self.binary { Ok(f64::from_le_bytes(self.raw()?)) } else { self.number(what) }
    }

    /// A count, bounded by what the rest of the file could hold.
    fn count(&mut self, what: &str) -> std::result::Result<usize, String> {
        let n = self.size(what)?;
        if n as usize > self.bytes.len() {
            return Err(format!("{what} {n} is more than the file could hold"));
        }
        Ok(n as usize)
    }

    /// Skips to the line after `$End{section}`.
    fn end(&mut self, section: &str) -> std::result::Result<(), String> {
        let tag = format!("$End{section}");
        let rest = &self.bytes[self.at..];
        let k = rest.windows(tag.len()).position(|w| w == tag.as_bytes()).ok_or(format!("no {tag}"))?;
        self.at += k + tag.len();
        Ok(())
    }

    /// Moves past the newline that ends a text header line (binary data follows it).
    fn line_end(&mut self) {
        while self.at < self.bytes.len() && self.bytes[self.at] != b'\n' {
            self.at += 1;
        }
        self.at = (self.at + 1).min(self.bytes.len());
    }
}

fn parse(bytes: &[u8]) -> std::result::Result<Msh, String> {
    let mut r = Reader { bytes, at: 0, binary: false };
    let mut msh = Msh::default();
    let mut format_seen = false;
    loop {
        r.skip_space();
        if r.at >= bytes.len() {
            break;
        }
        let section = r.token()?.to_owned();
        match section.as_str() {
            "$MeshFormat" => {
                let version = r.token()?.to_owned();
                let file_type: i32 = r.number("the file type")?;
                let size: i32 = r.number("the data size")?;
                if version != "4.1" {
                    return Err(format!("MSH version {version}; bemdem reads 4.1 (gmsh -format msh41)"));
                }
                if size != 8 {
                    return Err(format!("data size {size}; bemdem reads 8-byte size_t"));
                }
                r.binary = file_type == 1;
                if r.binary {
                    r.line_end();
                    if r.int("the endianness mark")? != 1 {
                        return Err("a big-endian binary file".into());
                    }
                }
                format_seen = true;
                r.end("MeshFormat")?;
            }
            _ if !format_seen => return Err(format!("expected $MeshFormat first, got \"{section}\"")),
            "$PhysicalNames" => {
                // Always text.
                let n: usize = r.number("the number of physical names")?;
                for _ in 0..n {
                    let dim: i32 = r.number("a physical dimension")?;
                    let tag: i32 = r.number("a physical tag")?;
                    let name = r.token()?.trim_matches('"').to_owned();
                    if dim == 1 {
                        msh.names.insert(tag, name);
                    }
                }
                r.end("PhysicalNames")?;
            }
            "$Entities" | "$Nodes" | "$Elements" => {
                if r.binary {
                    r.line_end(); // binary data follows the header line
                }
                let name = &section[1..];
                match name {
                    "Entities" => entities(&mut r, &mut msh)?,
                    "Nodes" => nodes(&mut r, &mut msh)?,
                    _ => elements(&mut r, &mut msh)?,
                }
                r.end(name)?;
            }
            other => {
                let name = other.strip_prefix('$').ok_or(format!("unexpected \"{other}\""))?.to_owned();
                r.end(&name)?;
            }
        }
    }
    if !format_seen {
        return Err("not a Gmsh mesh (no $MeshFormat)".into());
    }
    Ok(msh)
}

fn entities(r: &mut Reader<'_>, msh: &mut Msh) -> std::result::Result<(), String> {
    let counts = [r.count("points")?, r.count("curves")?, r.count("surfaces")?, r.count("volumes")?];
    for _ in 0..counts[0] {
        r.int("a point tag")?;
        for _ in 0..3 {
            r.double("a coordinate")?;
        }
        let n = r.count("physical tags")?;
        for _ in 0..n {
            r.int("a physical tag")?;
        }
    }
    for (dim, &count) in counts.iter().enumerate().skip(1) {
        for _ in 0..count {
            let tag = r.int("an entity tag")?;
            for _ in 0..6 {
                r.double("a bounding box")?;
            }
            let n = r.count("physical tags")?;
            let tags = (0..n).map(|_| r.int("a physical tag")).collect::<std::result::Result<Vec<_>, _>>()?;
            if dim == 1 {
                msh.curve_tags.insert(tag, tags);
            }
            let b = r.count("bounding entities")?;
            for _ in 0..b {
                r.int("a bounding entity")?;
            }
        }
    }
    Ok(())
}

fn nodes(r: &mut Reader<'_>, msh: &mut Msh) -> std::result::Result<(), String> {
    let blocks = r.count("node blocks")?;
    for _ in 0..3 {
        r.size("a node count")?;
    }
    for _ in 0..blocks {
        let (_dim, _tag, parametric) = (r.int("a dimension")?, r.int("an entity")?, r.int("parametric")?);
        if parametric != 0 {
            return Err("parametric node coordinates (save without Mesh.SaveParametric)".into());
        }
        let n = r.count("nodes in a block")?;
        let tags = (0..n).map(|_| r.size("a node tag")).collect::<std::result::Result<Vec<_>, _>>()?;
        for t in tags {
            let (x, y, z) = (r.double("x")?, r.double("y")?, r.double("z")?);
            if z != 0.0 || !x.is_finite() || !y.is_finite() {
                return Err(format!("node {t} at ({x}, {y}, {z}): the mesh must lie in the plane z = 0"));
            }
            msh.nodes.insert(t, [x, y]);
        }
    }
    Ok(())
}

fn elements(r: &mut Reader<'_>, msh: &mut Msh) -> std::result::Result<(), String> {
    let blocks = r.count("element blocks")?;
    for _ in 0..3 {
        r.size("an element count")?;
    }
    for _ in 0..blocks {
        let (dim, entity, kind) = (r.int("a dimension")?, r.int("an entity")?, r.int("an element type")?);
        let n = r.count("elements in a block")?;
        // Nodes per element of the types a 2D mesh has: point, line, triangle, quadrangle.
        let per = match kind {
            15 => 1,
            1 => 2,
            2 => 3,
            3 => 4,
            8 => 3,
            other => return Err(format!("element type {other} (bemdem reads 2-node lines)")),
        };
        for _ in 0..n {
            r.size("an element tag")?;
            let v = (0..per).map(|_| r.size("a node tag")).collect::<std::result::Result<Vec<_>, _>>()?;
            if kind == 8 {
                return Err(format!("3-node lines on curve {entity} (mesh with Mesh.ElementOrder = 1)"));
            }
            if kind == 1 && dim == 1 {
                msh.lines.push((entity, v[0], v[1]));
            }
        }
    }
    Ok(())
}

/// The physical name of curve `entity`'s elements.
fn curve_name(msh: &Msh, entity: i32) -> std::result::Result<String, String> {
    let tags = msh.curve_tags.get(&entity).map(Vec::as_slice).unwrap_or(&[]);
    match tags {
        [] => Err(format!("curve {entity} has line elements but no Physical Curve name")),
        [t] => msh.names.get(t).cloned().ok_or(format!("curve {entity}: physical tag {t} has no name")),
        _ => Err(format!("curve {entity} is in {} physical groups; give it one", tags.len())),
    }
}

/// A mesh's boundaries: its closed loops and at most one open chain, the free surface.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshBoundaries {
    /// The closed loops.
    pub loops: Vec<MeshLoop>,
    /// The open chain, from its end of smaller x (then smaller y) to the other, so that the
    /// ground below a surface y = f(x) is on its right: vertices (one more than the edges) and
    /// the physical name of each edge.
    pub surface: Option<MeshLoop>,
}

/// Adjacent lines of each node: (line, the node at its other end).
type Adjacency = HashMap<u64, Vec<(usize, u64)>>;

/// The chain from `start` along lines not `used` yet: its vertices (with the last one unless
/// `closed`) and the name of each edge.
fn walk(
    msh: &Msh,
    next: &Adjacency,
    used: &mut [bool],
    start: u64,
    closed: bool,
) -> std::result::Result<MeshLoop, String> {
    let (mut vertices, mut edge_names) = (vec![], vec![]);
    let mut here = start;
    while let Some(&(k, to)) = next[&here].iter().find(|&&(k, _)| !used[k]) {
        used[k] = true;
        vertices.push(msh.nodes[&here]);
        edge_names.push(curve_name(msh, msh.lines[k].0)?);
        here = to;
    }
    if !closed {
        vertices.push(msh.nodes[&here]);
    }
    Ok(MeshLoop { vertices, edge_names })
}

fn boundaries(msh: &Msh) -> std::result::Result<MeshBoundaries, String> {
    if msh.lines.is_empty() {
        return Err("no line elements on curves (give the boundaries Physical Curve names)".into());
    }
    // Each node of a closed loop starts one line and ends another, whatever the orientation
    // of each curve: adjacency without direction. An open chain's two ends have one line.
    let mut next: Adjacency = HashMap::new();
    for (k, &(_, a, b)) in msh.lines.iter().enumerate() {
        for n in [a, b] {
            if !msh.nodes.contains_key(&n) {
                return Err(format!("line element {k} uses node {n}, which $Nodes does not list"));
            }
        }
        next.entry(a).or_default().push((k, b));
        next.entry(b).or_default().push((k, a));
    }
    let mut nodes: Vec<u64> = next.keys().copied().collect();
    nodes.sort_unstable();
    if let Some(n) = nodes.iter().find(|n| next[n].len() > 2) {
        let [x, y] = msh.nodes[n];
        return Err(format!(
            "node {n} at ({x}, {y}) ends {} line elements: the boundaries must be closed loops and at most one open free surface",
            next[n].len()
        ));
    }
    let ends: Vec<u64> = nodes.iter().copied().filter(|n| next[n].len() == 1).collect();
    if ends.len() > 2 {
        let at: Vec<String> =
            ends.iter().map(|n| format!("{n} ({}, {})", msh.nodes[n][0], msh.nodes[n][1])).collect();
        return Err(format!(
            "{} open ends of lines at nodes {}: the boundaries must be closed loops and at most one open free surface",
            ends.len(),
            at.join(", ")
        ));
    }
    let mut used = vec![false; msh.lines.len()];
    let surface = match ends.as_slice() {
        [a, b] => {
            let key = |n: &u64| (msh.nodes[n][0], msh.nodes[n][1]);
            let start = if key(a) <= key(b) { *a } else { *b };
            Some(walk(msh, &next, &mut used, start, false)?)
        }
        _ => None,
    };
    let mut loops = vec![];
    for &start in &nodes {
        if next[&start].iter().all(|&(k, _)| used[k]) {
            continue;
        }
        loops.push(walk(msh, &next, &mut used, start, true)?);
    }
    Ok(MeshBoundaries { loops, surface })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A square with a square hole, written by hand in MSH 4.1 ASCII: the outer loop named
    /// "interface", the hole's four sides "wall".
    pub(crate) const SQUARES: &str = "$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$PhysicalNames\n2\n1 1 \"interface\"\n1 2 \"wall\"\n$EndPhysicalNames\n\
$Entities\n0 2 0 0\n1 -2 -2 0 2 2 0 1 1 0\n2 -1 -1 0 1 1 0 1 2 0\n$EndEntities\n\
$Nodes\n2 8 1 8\n1 1 0 4\n1\n2\n3\n4\n-2 -2 0\n2 -2 0\n2 2 0\n-2 2 0\n1 2 0 4\n5\n6\n7\n8\n-1 -1 0\n1 -1 0\n1 1 0\n-1 1 0\n$EndNodes\n\
$Elements\n2 8 1 8\n1 1 1 4\n1 1 2\n2 2 3\n3 3 4\n4 4 1\n1 2 1 4\n5 5 6\n6 6 7\n7 7 8\n8 8 5\n$EndElements\n";

    #[test]
    fn a_hand_written_mesh_gives_its_two_loops_with_their_names() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("squares.msh");
        std::fs::write(&path, SQUARES).unwrap();
        let loops = read_boundaries(&path).unwrap().loops;
        assert_eq!(loops.len(), 2);
        assert_eq!(loops[0].vertices, [[-2.0, -2.0], [2.0, -2.0], [2.0, 2.0], [-2.0, 2.0]]);
        assert!(loops[0].edge_names.iter().all(|n| n == "interface"));
        assert_eq!(loops[1].vertices.len(), 4);
        assert!(loops[1].edge_names.iter().all(|n| n == "wall"));
    }

    /// A coupled domain from a mesh: the loop named "interface" bounds the DEM region, the
    /// other is a hole whose edges keep their names, and the case reads back without the file.
    #[test]
    fn a_case_reads_its_loops_from_the_mesh_it_names() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("meshes")).unwrap();
        std::fs::write(dir.path().join("meshes/squares.msh"), SQUARES).unwrap();
        let case_path = dir.path().join("squares.toml");
        std::fs::write(
            &case_path,
            r#"[model]
name = "squares"
[material]
young = 1e5
poisson = 0.0
density = 1000
[geometry]
kind = "domain"
mesh = "meshes/squares.msh"
[packing]
kind = "regular"
d_ref = 0.1
[contact]
f_e = 20.0
eta = 1.0
normal_cohesion = "inf"
shear_cohesion = "inf"
friction_angle = 30.0
[time]
dt = 1e-3
duration = 0.01
[load]
kind = "pressure"
boundary = "wall"
magnitude = 1e3
history = "step"
"#,
        )
        .unwrap();
        let case = crate::case::Case::load(&case_path, &[]).unwrap();
        let region = case.region().unwrap().unwrap();
        assert!((region.area() - 12.0).abs() < 1e-12);
        let crate::geometry::Curve::Polygon { edge_names, .. } = &region.holes[0] else {
            panic!("a polygon")
        };
        assert_eq!(edge_names, &["wall"; 4]);
        let again = crate::case::Case::from_toml(&case.to_toml(), &[]).unwrap();
        assert_eq!(again.region().unwrap(), Some(region));
        // Without the file: the text alone cannot say where the loops are.
        let text = std::fs::read_to_string(&case_path).unwrap();
        let unread = crate::case::Case::from_toml(&text, &[]).unwrap();
        assert!(unread.region().unwrap().is_none());
    }

    /// Lines of one curve named "s" through `nodes` [x, y], as (node a, node b) pairs.
    fn msh_of(nodes: &[[f64; 2]], lines: &[(u64, u64)]) -> Msh {
        Msh {
            names: HashMap::from([(1, "s".to_owned())]),
            curve_tags: HashMap::from([(1, vec![1])]),
            nodes: nodes.iter().enumerate().map(|(k, &p)| (k as u64 + 1, p)).collect(),
            lines: lines.iter().map(|&(a, b)| (1, a, b)).collect(),
        }
    }

    #[test]
    fn an_open_chain_is_the_free_surface_from_its_end_of_smaller_x_and_two_are_refused() {
        // A chain 3 -> 2 -> 1 written right to left, and a triangle.
        let pts = [[-1.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, -2.0], [1.0, -3.0], [-1.0, -3.0]];
        let b = boundaries(&msh_of(&pts, &[(3, 2), (2, 1), (4, 5), (5, 6), (6, 4)])).unwrap();
        assert_eq!(b.surface.unwrap().vertices, [[-1.0, 0.0], [0.0, 0.0], [1.0, 0.0]]);
        assert_eq!(b.loops.len(), 1);
        assert_eq!(b.loops[0].vertices.len(), 3);
        let e = boundaries(&msh_of(&pts, &[(1, 2), (3, 4)])).unwrap_err();
        assert!(e.contains("4 open ends") && e.contains("at most one open free surface"), "{e}");
    }

    #[test]
    fn bad_meshes_are_refused_naming_the_file_and_the_entity() {
        let dir = tempfile::tempdir().unwrap();
        let cases = [
            (SQUARES.replace("4.1 0 8", "2.2 0 8"), "version 2.2"),
            (SQUARES.replace("2 -1 -1 0 1 1 0 1 2 0", "2 -1 -1 0 1 1 0 0 0"), "no Physical Curve name"),
            (SQUARES.replace("8 8 5\n", "8 8 6\n"), "closed loops"),
            (SQUARES.replace("-1 1 0\n$EndNodes", "-1 1 0.5\n$EndNodes"), "plane z = 0"),
            (
                SQUARES.replace("$Elements\n2 8 1 8", "$Elements\n2 8"),
                "expected a node tag, got \"$EndElements\"",
            ),
            ("hello".to_string(), "expected $MeshFormat first"),
        ];
        for (k, (text, says)) in cases.iter().enumerate() {
            let path = dir.path().join(format!("bad{k}.msh"));
            std::fs::write(&path, text).unwrap();
            let e = read_boundaries(&path).unwrap_err().to_string();
            assert!(
                e.starts_with("geometry.mesh") && e.contains(&format!("bad{k}.msh")) && e.contains(says),
                "{k}: {e}"
            );
        }
    }
}
