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

/// Writes the sidecar for the grain snapshots of `h5`, atomically.
pub fn write_grains(path: &Path, h5: &Path, snaps: &[SnapshotInfo]) -> Result<(), IoError> {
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
    s.push_str("  </Grid>\n </Domain>\n</Xdmf>\n");
    atomic_write(path, s.as_bytes())
}
