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
    /// Flow snapshots: group under `/flow_snapshots`, time \[s\], field names.
    pub flow_snapshots: Vec<(String, f64, Vec<String>)>,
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
        let attr = |s: &mut String, name: &str, center: &str, len: usize, path: &str| {
            let _ = write!(
                s,
                "   <Attribute Name=\"{name}\" AttributeType=\"Scalar\" Center=\"{center}\">\n\
                 \x20   <DataItem Dimensions=\"{len}\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">{file}:{path}</DataItem>\n\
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
        for (name, ds) in [("volume", "unit_volume"), ("n", "unit_n"), ("body_radius", "unit_body_radius"), ("threshold_pressure", "unit_threshold_pressure"), ("cells", "unit_cells")] {
            attr(&mut s, name, "Node", n, &format!("/pores/{ds}"));
        }
        if p.pressure {
            attr(&mut s, "pressure", "Node", n, "/flow/pressure");
        }
        s.push_str("  </Grid>\n");
        if !p.flow_snapshots.is_empty() {
            // The two-phase state on the pore units over time: one grid per flow snapshot.
            s.push_str("  <Grid Name=\"pore_units_flow\" GridType=\"Collection\" CollectionType=\"Temporal\">\n");
            for (g, t, fields) in &p.flow_snapshots {
                let _ = write!(
                    s,
                    "   <Grid Name=\"{g}\" GridType=\"Uniform\">\n\
                     \x20   <Time Value=\"{t:?}\"/>\n\
                     \x20   <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"{n}\" NodesPerElement=\"1\"/>\n\
                     \x20   <Geometry GeometryType=\"XYZ\">\n\
                     \x20    <DataItem Dimensions=\"{n} 3\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">{file}:/pores/unit_position</DataItem>\n\
                     \x20   </Geometry>\n"
                );
                for f in fields {
                    attr(&mut s, f, "Node", n, &format!("/flow_snapshots/{g}/{f}"));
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
            for (name, ds) in [("void_volume", "cell_void_volume"), ("unit", "cell_unit")] {
                attr(&mut s, name, "Cell", c, &format!("/pores/{ds}"));
            }
            s.push_str("  </Grid>\n");
        }
    }
    s.push_str(" </Domain>\n</Xdmf>\n");
    atomic_write(path, s.as_bytes())
}
