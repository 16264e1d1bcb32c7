//! XDMF sidecar: a small XML file beside the HDF5 file that tells ParaView (and VisIt) how to read it.
//! The grains appear as a point cloud (Polyvertex topology) over a temporal collection, one grid per
//! snapshot, with `radius`, `velocity` and `id` as point attributes; in ParaView, a Glyph filter with
//! a sphere glyph scaled by `radius` (scale factor 2, since glyphs are sized by diameter) shows them
//! as spheres.

use super::h5::SnapshotInfo;
use super::{atomic_write, IoError};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Sidecar path of an HDF5 file: same name, extension `.xmf`.
pub fn sidecar_path(h5: &Path) -> PathBuf {
    h5.with_extension("xmf")
}

/// What the file holds of the pore-unit assembly.
#[derive(Debug, Clone, PartialEq)]
pub struct PoresInfo {
    pub units: usize,
    /// Cells of the written mesh (0 = no mesh).
    pub cells: usize,
    /// Whether `/flow/pressure` exists.
    pub pressure: bool,
    /// Flow snapshots written so far.
    pub flow_snapshots: Vec<FlowSnapshotInfo>,
}

/// The number type of a dataset, as XDMF names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NumType {
    Float64,
    UInt8,
}

impl NumType {
    /// XDMF `NumberType` and `Precision`.
    fn xdmf(self) -> (&'static str, u32) {
        match self {
            NumType::Float64 => ("Float", 8),
            NumType::UInt8 => ("UChar", 1),
        }
    }
}

/// A flow snapshot in the file: its group under `/flow_snapshots`, time \[s\], number of units
/// and fields. With a field `position` (n x 3) the snapshot carries its own unit positions (an
/// assembly rebuilt since `/pores`); the others are one value per unit.
#[derive(Debug, Clone, PartialEq)]
pub struct FlowSnapshotInfo {
    pub group: String,
    pub time: f64,
    pub units: usize,
    pub fields: Vec<(String, NumType)>,
}

/// Writes the sidecar for the grain snapshots of `h5` (and its pore units and mesh, if any),
/// atomically.
pub fn write_grains(path: &Path, h5: &Path, snaps: &[SnapshotInfo], pores: Option<&PoresInfo>) -> Result<(), IoError> {
    let pores = pores.filter(|p| p.units > 0);
    let file = h5.file_name().and_then(|f| f.to_str()).unwrap_or("run.h5");
    let mut s = String::new();
    s.push_str("<?xml version=\"1.0\" ?>\n<!DOCTYPE Xdmf SYSTEM \"Xdmf.dtd\" []>\n<Xdmf Version=\"3.0\">\n <Domain>\n");
    s.push_str("  <Grid Name=\"grains\" GridType=\"Collection\" CollectionType=\"Temporal\">\n");
    for sn in snaps {
        let n = sn.count;
        let g = &sn.group;
        let _ = write!(
            s,
            "   <Grid Name=\"{g}\" GridType=\"Uniform\">\n\
             \x20   <Time Value=\"{t:?}\"/>\n\
             \x20   <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"{n}\" NodesPerElement=\"1\"/>\n\
             \x20   <Geometry GeometryType=\"XYZ\">\n\
             \x20    <DataItem Dimensions=\"{n} 3\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">{file}:/snapshots/{g}/position</DataItem>\n\
             \x20   </Geometry>\n\
             \x20   <Attribute Name=\"radius\" AttributeType=\"Scalar\" Center=\"Node\">\n\
             \x20    <DataItem Dimensions=\"{n}\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">{file}:/snapshots/{g}/radius</DataItem>\n\
             \x20   </Attribute>\n\
             \x20   <Attribute Name=\"velocity\" AttributeType=\"Vector\" Center=\"Node\">\n\
             \x20    <DataItem Dimensions=\"{n} 3\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">{file}:/snapshots/{g}/velocity</DataItem>\n\
             \x20   </Attribute>\n\
             \x20   <Attribute Name=\"id\" AttributeType=\"Scalar\" Center=\"Node\">\n\
             \x20    <DataItem Dimensions=\"{n}\" NumberType=\"UInt\" Precision=\"8\" Format=\"HDF\">{file}:/snapshots/{g}/id</DataItem>\n\
             \x20   </Attribute>\n\
             \x20  </Grid>\n",
            t = sn.time
        );
    }
    s.push_str("  </Grid>\n");
    if let Some(p) = pores {
        let n = p.units;
        // One scalar attribute: `center` Node or Cell, `len` values at `path` in the file.
        // `ty` is the XDMF NumberType of a dataset of 8-byte numbers: Float, UInt or Int.
        let attr = |s: &mut String, name: &str, center: &str, len: usize, path: &str, ty: &str| {
            let _ = write!(
                s,
                "   <Attribute Name=\"{name}\" AttributeType=\"Scalar\" Center=\"{center}\">\n\
                 \x20   <DataItem Dimensions=\"{len}\" NumberType=\"{ty}\" Precision=\"8\" Format=\"HDF\">{file}:{path}</DataItem>\n\
                 \x20  </Attribute>\n"
            );
        };
        let _ = write!(
            s,
            "  <Grid Name=\"pore_units\" GridType=\"Uniform\">\n\
             \x20  <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"{n}\" NodesPerElement=\"1\"/>\n\
             \x20  <Geometry GeometryType=\"XYZ\">\n\
             \x20   <DataItem Dimensions=\"{n} 3\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">{file}:/pores/unit_position</DataItem>\n\
             \x20  </Geometry>\n"
        );
        for (name, ds, ty) in [
            ("volume", "unit_volume", "Float"),
            ("n", "unit_n", "UInt"),
            ("body_radius", "unit_body_radius", "Float"),
            ("threshold_pressure", "unit_threshold_pressure", "Float"),
            ("cells", "unit_cells", "UInt"),
        ] {
            attr(&mut s, name, "Node", n, &format!("/pores/{ds}"), ty);
        }
        if p.pressure {
            attr(&mut s, "pressure", "Node", n, "/flow/pressure", "Float");
        }
        s.push_str("  </Grid>\n");
        if !p.flow_snapshots.is_empty() {
            // The two-phase state on the pore units over time: one grid per flow snapshot.
            s.push_str("  <Grid Name=\"pore_units_flow\" GridType=\"Collection\" CollectionType=\"Temporal\">\n");
            for fs in &p.flow_snapshots {
                let (g, t, n) = (&fs.group, fs.time, fs.units);
                let own = fs.fields.iter().any(|(f, _)| f == "position");
                let geometry = if own { format!("/flow_snapshots/{g}/position") } else { "/pores/unit_position".to_string() };
                let _ = write!(
                    s,
                    "   <Grid Name=\"{g}\" GridType=\"Uniform\">\n\
                     \x20   <Time Value=\"{t:?}\"/>\n\
                     \x20   <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"{n}\" NodesPerElement=\"1\"/>\n\
                     \x20   <Geometry GeometryType=\"XYZ\">\n\
                     \x20    <DataItem Dimensions=\"{n} 3\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">{file}:{geometry}</DataItem>\n\
                     \x20   </Geometry>\n"
                );
                for (f, ty) in fs.fields.iter().filter(|(f, _)| f != "position") {
                    let (nt, prec) = ty.xdmf();
                    let _ = write!(
                        s,
                        "   <Attribute Name=\"{f}\" AttributeType=\"Scalar\" Center=\"Node\">\n\
                         \x20   <DataItem Dimensions=\"{n}\" NumberType=\"{nt}\" Precision=\"{prec}\" Format=\"HDF\">{file}:/flow_snapshots/{g}/{f}</DataItem>\n\
                         \x20  </Attribute>\n"
                    );
                }
                s.push_str("   </Grid>\n");
            }
            s.push_str("  </Grid>\n");
        }
        if p.cells > 0 {
            let c = p.cells;
            let _ = write!(
                s,
                "  <Grid Name=\"cells\" GridType=\"Uniform\">\n\
                 \x20  <Topology TopologyType=\"Tetrahedron\" NumberOfElements=\"{c}\">\n\
                 \x20   <DataItem Dimensions=\"{c} 4\" NumberType=\"UInt\" Precision=\"8\" Format=\"HDF\">{file}:/pores/cell_connectivity</DataItem>\n\
                 \x20  </Topology>\n\
                 \x20  <Geometry GeometryType=\"XYZ\">\n\
                 \x20   <DataItem Dimensions=\"{v} 3\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">{file}:/pores/cell_vertices</DataItem>\n\
                 \x20  </Geometry>\n",
                v = 4 * c
            );
            for (name, ds, ty) in [("void_volume", "cell_void_volume", "Float"), ("unit", "cell_unit", "Int")] {
                attr(&mut s, name, "Cell", c, &format!("/pores/{ds}"), ty);
            }
            s.push_str("  </Grid>\n");
        }
    }
    s.push_str(" </Domain>\n</Xdmf>\n");
    atomic_write(path, s.as_bytes())
}
