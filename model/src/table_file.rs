//! Load tables from files (`load.file`, issue 14): the points of a piecewise-linear time factor
//! g(t), one `t, g` pair per line, separated by a comma or by blanks; `#` starts a comment; a
//! first line that is not two numbers is a header (`t,factor`). A blast pressure history from a
//! measurement or another code is read as it comes.

use crate::{Error, Result};
use std::path::Path;

/// Largest table file read, bytes.
pub const MAX_TABLE_BYTES: u64 = 256 << 20;

fn bad(path: &Path, line: usize, problem: impl std::fmt::Display) -> Error {
    Error::invalid("load.file", format!("{}: line {line}: {problem}", path.display()))
}

/// The (t, g) points of a table file, in file order (checked by `History::table`).
pub fn read_table(path: &Path) -> Result<Vec<(f64, f64)>> {
    let text = crate::files::read_text_capped(path, MAX_TABLE_BYTES)
        .map_err(|e| Error::invalid("load.file", format!("{}: {e}", path.display())))?;
    let mut points = vec![];
    let mut header_allowed = true;
    for (no, line) in text.lines().enumerate().map(|(k, l)| (k + 1, l)) {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let fields: Vec<&str> =
            line.split(|c: char| c == ',' || c.is_whitespace()).filter(|f| !f.is_empty()).collect();
        let numbers: Vec<Option<f64>> = fields.iter().map(|f| f.parse::<f64>().ok()).collect();
        if std::mem::take(&mut header_allowed) && numbers.iter().any(Option::is_none) {
            continue;
        }
        match numbers.as_slice() {
            [Some(t), Some(g)] if t.is_finite() && g.is_finite() => points.push((*t, *g)),
            [Some(_), Some(_)] => return Err(bad(path, no, format!("\"{line}\" is not finite"))),
            _ => return Err(bad(path, no, format!("expected two numbers \"t, factor\", got \"{line}\""))),
        }
    }
    if points.is_empty() {
        return Err(Error::invalid("load.file", format!("{}: no points in the file", path.display())));
    }
    Ok(points)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(text: &str) -> (tempfile::TempDir, std::path::PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("blast.csv");
        std::fs::write(&path, text).unwrap();
        (dir, path)
    }

    #[test]
    fn a_header_comments_commas_and_blanks_are_read() {
        let (_d, p) = write("# from the gauge\nt,factor\n0, 0\n1e-3 1.0 # peak\n\n3e-3,0\n");
        assert_eq!(read_table(&p).unwrap(), vec![(0.0, 0.0), (1e-3, 1.0), (3e-3, 0.0)]);
    }

    #[test]
    fn bad_rows_name_the_file_the_line_and_the_key() {
        for (text, says) in [
            ("t,g\n0,0\n1e-3,x\n", "line 3: expected two numbers"),
            ("0,0,1\n", "line 1: expected two numbers"),
            ("0,0\n1,inf\n", "line 2: \"1,inf\" is not finite"),
            ("# nothing\n", "no points"),
        ] {
            let (_d, p) = write(text);
            let e = read_table(&p).unwrap_err().to_string();
            assert!(e.contains("load.file") && e.contains("blast.csv") && e.contains(says), "{text:?}: {e}");
        }
        let e = read_table(Path::new("/nonexistent/blast.csv")).unwrap_err().to_string();
        assert!(e.contains("load.file") && e.contains("cannot read"), "{e}");
    }
}
