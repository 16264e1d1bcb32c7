//! Packings as plain text: one grain per line, `x y z r` in metres, `#` starts a comment. A header
//! line `# box x0 y0 z0 x1 y1 z1` records the box. Numbers are written in Rust's shortest
//! round-trip form, so writing and reading a packing gives back the same bits.

use super::{atomic_write, IoError};
use crate::dem::DemError;
use nalgebra::Vector3;
use std::fmt::Write as _;
use std::path::Path;

/// A packing read from text.
#[derive(Debug, Clone, PartialEq)]
pub struct TextPacking {
    /// Centres \[m\].
    pub pos: Vec<Vector3<f64>>,
    /// Radii \[m\].
    pub radius: Vec<f64>,
    /// Box corners (lower, upper) \[m\], if the file has a `# box` line.
    pub bounds: Option<([f64; 3], [f64; 3])>,
    /// Line of the file (1-based) of each grain, for messages.
    pub line: Vec<usize>,
    /// Line of the `# box` line, if any.
    pub bounds_line: Option<usize>,
}

/// Writes grains (already in id order) and the box to `path`, atomically.
pub fn write(path: &Path, pos: &[Vector3<f64>], radius: &[f64], bounds: ([f64; 3], [f64; 3])) -> Result<(), IoError> {
    let mut s = String::with_capacity(80 * pos.len() + 200);
    s.push_str("# swell-hpc packing: x y z r [m], one grain per line, in grain-id order\n");
    let (lo, hi) = bounds;
    let _ = writeln!(s, "# box {:?} {:?} {:?} {:?} {:?} {:?}", lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]);
    for (x, r) in pos.iter().zip(radius) {
        let _ = writeln!(s, "{:?} {:?} {:?} {:?}", x.x, x.y, x.z, r);
    }
    atomic_write(path, s.as_bytes())
}

/// Reads a packing text file. Refuses non-finite numbers and non-positive radii with the line number.
pub fn read(path: &Path) -> Result<TextPacking, DemError> {
    let err = |line: usize, message: String| DemError::PackingFile { path: path.display().to_string(), line, message };
    let text = std::fs::read_to_string(path).map_err(|e| err(0, e.to_string()))?;
    let mut out = TextPacking { pos: Vec::new(), radius: Vec::new(), bounds: None, line: Vec::new(), bounds_line: None };
    for (k, line) in text.lines().enumerate() {
        let ln = k + 1;
        let line = line.trim();
        if let Some(rest) = line.strip_prefix('#') {
            let rest = rest.trim();
            if let Some(b) = rest.strip_prefix("box") {
                let v: Result<Vec<f64>, _> = b.split_whitespace().map(str::parse::<f64>).collect();
                let v = v.map_err(|e| err(ln, format!("bad box line: {e}")))?;
                if v.len() != 6 || v.iter().any(|x| !x.is_finite()) || (0..3).any(|a| v[a + 3] <= v[a]) {
                    return Err(err(ln, "box line needs six finite numbers x0 y0 z0 x1 y1 z1 with x1 > x0 etc.".into()));
                }
                out.bounds = Some(([v[0], v[1], v[2]], [v[3], v[4], v[5]]));
                out.bounds_line = Some(ln);
            }
            continue;
        }
        if line.is_empty() {
            continue;
        }
        let v: Result<Vec<f64>, _> = line.split_whitespace().map(str::parse::<f64>).collect();
        let v = v.map_err(|e| err(ln, format!("expected four numbers `x y z r`: {e}")))?;
        if v.len() != 4 {
            return Err(err(ln, format!("expected four numbers `x y z r`, found {}", v.len())));
        }
        if v.iter().any(|x| !x.is_finite()) || v[3] <= 0.0 {
            return Err(err(ln, format!("values must be finite and the radius > 0, found {v:?}")));
        }
        out.pos.push(Vector3::new(v[0], v[1], v[2]));
        out.radius.push(v[3]);
        out.line.push(ln);
    }
    if out.pos.is_empty() {
        return Err(err(0, "no grains in the file".into()));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_is_bitwise() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("p.txt");
        let pos = vec![Vector3::new(0.1, 1.0 / 3.0, 2e-7), Vector3::new(std::f64::consts::PI, -0.0, 1e300)];
        let r = vec![230e-6, 1.0 / 7.0];
        write(&p, &pos, &r, ([0.0; 3], [1.0, 2.0, 3.0])).unwrap();
        let back = read(&p).unwrap();
        assert_eq!(back.pos, pos);
        assert_eq!(back.radius, r);
        assert_eq!(back.bounds, Some(([0.0; 3], [1.0, 2.0, 3.0])));
    }

    #[test]
    fn bad_line_names_its_number() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("p.txt");
        std::fs::write(&p, "# c\n0 0 0 1\n0 0 nan 1\n").unwrap();
        let e = read(&p).unwrap_err().to_string();
        assert!(e.contains("line 3"), "{e}");
    }
}
