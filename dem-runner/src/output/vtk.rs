//! VTK XML PolyData (`.vtp`) and collections (`.pvd`), as ParaView reads them.
//!
//! Binary files keep the XML header small and put every array, raw and little-endian, after
//! it in one `<AppendedData encoding="raw">` block: each array is a UInt64 byte count followed
//! by its bytes, and its `offset` attribute counts from the byte after the block's leading
//! `_` (VTK file format, "XML file formats: appended data"). ASCII files hold the numbers as
//! text in the XML (`output.vtk = "ascii"`).

use bemdem_model::case::VtkEncoding;
use std::fmt::Write as _;

/// The values of one data array.
#[derive(Debug, Clone)]
pub(crate) enum Values {
    /// Float64.
    F64(Vec<f64>),
    /// Int32.
    I32(Vec<i32>),
}

impl Values {
    fn vtk_type(&self) -> &'static str {
        match self {
            Self::F64(_) => "Float64",
            Self::I32(_) => "Int32",
        }
    }

    fn append_bytes(&self, out: &mut Vec<u8>) {
        match self {
            Self::F64(v) => v.iter().for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
            Self::I32(v) => v.iter().for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
        }
    }

    fn byte_len(&self) -> usize {
        match self {
            Self::F64(v) => 8 * v.len(),
            Self::I32(v) => 4 * v.len(),
        }
    }

    fn write_text(&self, components: usize, s: &mut String) {
        fn rows<T: std::fmt::Display>(v: &[T], components: usize, s: &mut String) {
            for row in v.chunks(components.max(1)) {
                for (k, x) in row.iter().enumerate() {
                    let _ = write!(s, "{}{x}", if k == 0 { "" } else { " " });
                }
                s.push('\n');
            }
        }
        match self {
            Self::F64(v) => rows(v, components, s),
            Self::I32(v) => rows(v, components, s),
        }
    }
}

/// A named data array of `components` values per point or cell.
#[derive(Debug, Clone)]
pub(crate) struct Array {
    /// Name shown in ParaView.
    pub name: &'static str,
    /// Values per tuple (1 scalar, 3 vector, 9 tensor).
    pub components: usize,
    /// Row-major values.
    pub values: Values,
}

impl Array {
    /// A scalar array.
    pub(crate) fn scalar(name: &'static str, values: Values) -> Self {
        Self { name, components: 1, values }
    }

    /// A 3-vector array from 2D vectors (z = 0).
    pub(crate) fn vector(name: &'static str, v: impl IntoIterator<Item = [f64; 2]>) -> Self {
        let values = v.into_iter().flat_map(|[x, y]| [x, y, 0.0]).collect();
        Self { name, components: 3, values: Values::F64(values) }
    }
}

/// The points, cells and data of one PolyData piece.
#[derive(Debug, Clone, Default)]
pub(crate) struct PolyData {
    /// Point coordinates (z = 0).
    pub points: Vec<[f64; 2]>,
    /// One vertex cell per point.
    pub verts: bool,
    /// Line cells between two points.
    pub lines: Vec<[i32; 2]>,
    /// Point data.
    pub point_data: Vec<Array>,
    /// Cell data (vertex cells first, then lines, as VTK orders them).
    pub cell_data: Vec<Array>,
}

/// Collects the XML and, for binary files, the appended block.
struct Writer {
    encoding: VtkEncoding,
    xml: String,
    appended: Vec<u8>,
}

impl Writer {
    fn array(&mut self, name: Option<&str>, components: usize, values: &Values) {
        let name = name.map(|n| format!(" Name=\"{n}\"")).unwrap_or_default();
        let comps =
            if components > 1 { format!(" NumberOfComponents=\"{components}\"") } else { String::new() };
        let ty = values.vtk_type();
        match self.encoding {
            VtkEncoding::Binary => {
                let offset = self.appended.len();
                let _ = writeln!(
                    self.xml,
                    "<DataArray type=\"{ty}\"{name}{comps} format=\"appended\" offset=\"{offset}\"/>"
                );
                self.appended.extend_from_slice(&(values.byte_len() as u64).to_le_bytes());
                values.append_bytes(&mut self.appended);
            }
            VtkEncoding::Ascii => {
                let _ = writeln!(self.xml, "<DataArray type=\"{ty}\"{name}{comps} format=\"ascii\">");
                values.write_text(components, &mut self.xml);
                self.xml.push_str("</DataArray>\n");
            }
        }
    }

    fn data(&mut self, tag: &str, arrays: &[Array]) {
        if arrays.is_empty() {
            return;
        }
        let _ = writeln!(self.xml, "<{tag}>");
        for a in arrays {
            self.array(Some(a.name), a.components, &a.values);
        }
        let _ = writeln!(self.xml, "</{tag}>");
    }

    /// Int32 indices: half the bytes of Int64, and enough (a case has at most 2e7 particles and
    /// so fewer than 2^31 cells and points).
    fn cells(&mut self, tag: &str, connectivity: Vec<i32>, per_cell: i32) {
        let n = connectivity.len() as i32 / per_cell.max(1);
        let _ = writeln!(self.xml, "<{tag}>");
        self.array(Some("connectivity"), 1, &Values::I32(connectivity));
        self.array(Some("offsets"), 1, &Values::I32((1..=n).map(|c| c * per_cell).collect()));
        let _ = writeln!(self.xml, "</{tag}>");
    }
}

/// The `.vtp` file of `pd`.
pub(crate) fn polydata_file(pd: &PolyData, encoding: VtkEncoding) -> Vec<u8> {
    let n = pd.points.len();
    let verts = if pd.verts { n } else { 0 };
    let header = match encoding {
        VtkEncoding::Binary => " header_type=\"UInt64\"",
        VtkEncoding::Ascii => "",
    };
    let mut w = Writer { encoding, xml: String::with_capacity(4096), appended: Vec::new() };
    let _ = write!(
        w.xml,
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\"{header}>\n<PolyData>\n<Piece NumberOfPoints=\"{n}\" NumberOfVerts=\"{verts}\" NumberOfLines=\"{}\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">\n<Points>\n",
        pd.lines.len()
    );
    let coords = Values::F64(pd.points.iter().flat_map(|&[x, y]| [x, y, 0.0]).collect());
    w.array(None, 3, &coords);
    w.xml.push_str("</Points>\n");
    if pd.verts {
        w.cells("Verts", (0..n as i32).collect(), 1);
    }
    if !pd.lines.is_empty() {
        w.cells("Lines", pd.lines.iter().flatten().copied().collect(), 2);
    }
    w.data("PointData", &pd.point_data);
    w.data("CellData", &pd.cell_data);
    w.xml.push_str("</Piece>\n</PolyData>\n");
    let mut bytes = std::mem::take(&mut w.xml).into_bytes();
    if encoding == VtkEncoding::Binary {
        bytes.extend_from_slice(b"<AppendedData encoding=\"raw\">\n_");
        bytes.extend_from_slice(&w.appended);
        bytes.extend_from_slice(b"\n</AppendedData>\n");
    }
    bytes.extend_from_slice(b"</VTKFile>\n");
    bytes
}

/// A `.pvd` collection of `(time, relative file)`.
pub(crate) fn collection(datasets: &[(f64, String)]) -> String {
    let mut pvd = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n<Collection>\n",
    );
    for (t, file) in datasets {
        let _ = writeln!(pvd, "<DataSet timestep=\"{t}\" file=\"{file}\"/>");
    }
    pvd.push_str("</Collection>\n</VTKFile>\n");
    pvd
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> PolyData {
        PolyData {
            points: vec![[0.0, 0.0], [1.0, 0.5], [2.0, -1.0]],
            verts: true,
            lines: vec![[0, 1], [1, 2]],
            point_data: vec![
                Array::scalar("radius", Values::F64(vec![0.1, 0.2, 0.3])),
                Array::vector("velocity", [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]]),
            ],
            cell_data: vec![Array::scalar("state", Values::I32(vec![0, 0, 0, 1, 2]))],
        }
    }

    /// The appended array at `offset`: its byte count and bytes.
    fn appended_at(file: &[u8], offset: usize) -> &[u8] {
        let start = file.windows(2).position(|w| w == b"\n_").expect("the appended block") + 2;
        let at = start + offset;
        let len = u64::from_le_bytes(file[at..at + 8].try_into().unwrap()) as usize;
        &file[at + 8..at + 8 + len]
    }

    fn offset_of(xml: &str, name: &str) -> usize {
        let at = xml.find(&format!("Name=\"{name}\"")).unwrap();
        let rest = &xml[at..];
        let o = rest.find("offset=\"").unwrap() + 8;
        rest[o..rest[o..].find('"').unwrap() + o].parse().unwrap()
    }

    #[test]
    fn binary_arrays_read_back_from_their_offsets() {
        let file = polydata_file(&sample(), VtkEncoding::Binary);
        let xml_end = file.windows(15).position(|w| w == b"<AppendedData e").unwrap();
        let xml = std::str::from_utf8(&file[..xml_end]).unwrap();
        assert!(xml.contains("header_type=\"UInt64\"") && xml.contains("NumberOfLines=\"2\""));
        let radius: Vec<f64> = appended_at(&file, offset_of(xml, "radius"))
            .chunks(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
            .collect();
        assert_eq!(radius, vec![0.1, 0.2, 0.3]);
        let v: Vec<f64> = appended_at(&file, offset_of(xml, "velocity"))
            .chunks(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
            .collect();
        assert_eq!(v, vec![1.0, 2.0, 0.0, 3.0, 4.0, 0.0, 5.0, 6.0, 0.0]);
        let state: Vec<i32> = appended_at(&file, offset_of(xml, "state"))
            .chunks(4)
            .map(|c| i32::from_le_bytes(c.try_into().unwrap()))
            .collect();
        assert_eq!(state, vec![0, 0, 0, 1, 2]);
        let lines: Vec<i32> = {
            let at = xml.find("<Lines>").unwrap();
            let o = offset_of(&xml[at..], "connectivity");
            appended_at(&file, o).chunks(4).map(|c| i32::from_le_bytes(c.try_into().unwrap())).collect()
        };
        assert_eq!(lines, vec![0, 1, 1, 2]);
        assert!(file.ends_with(b"</AppendedData>\n</VTKFile>\n"));
    }

    #[test]
    fn ascii_holds_the_same_numbers_as_text() {
        let file = String::from_utf8(polydata_file(&sample(), VtkEncoding::Ascii)).unwrap();
        assert!(!file.contains("AppendedData") && !file.contains("header_type"));
        assert!(file.contains("Name=\"radius\" format=\"ascii\">\n0.1\n0.2\n0.3\n</DataArray>"));
        assert!(file.contains("NumberOfComponents=\"3\" format=\"ascii\">\n1 2 0\n3 4 0\n5 6 0\n"));
        assert!(file.contains("Name=\"offsets\" format=\"ascii\">\n2\n4\n</DataArray>"), "{file}");
    }
}
