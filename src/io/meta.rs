//! The `units` and `description` attributes of every dataset of the run file: one table, looked
//! up by group and dataset name, so that the file explains itself to h5py, ParaView or `h5dump`
//! (`docs/postprocessing.md` lists the same table).

/// What a dataset holds: its unit (SI, `-` for a pure number, `count` for counts, `id` for
/// indices and bit masks) and one line of description.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Meta {
    pub units: &'static str,
    pub description: &'static str,
}

const fn m(units: &'static str, description: &'static str) -> Option<Meta> {
    Some(Meta { units, description })
}

/// The group key of an HDF5 path: `/flow_snapshots/f000003` -> `flow_snapshots`.
pub fn group_key(group_path: &str) -> &str {
    group_path.trim_start_matches('/').split('/').next().unwrap_or("")
}

/// The attributes of dataset `name` in group `group` (a key of [`group_key`]); `None` for a name
/// this table does not know (a test reads every dataset of real runs and fails on such a name).
pub fn describe(group: &str, name: &str) -> Option<Meta> {
    // Group-specific meanings first.
    let specific = match (group, name) {
        ("timeseries", "porosity") => m("-", "porosity of the DEM box: 1 - solid volume / box volume"),
        ("timeseries", "box_size") => m("m", "box edge lengths x, y, z (columns) between the walls"),
        ("timeseries", "contacts") => m("count", "grain-grain and grain-wall contacts"),
        ("swelling_series", "wetted_fraction") => m("-", "mean over the grains of their wetted fraction f_w (Eq. 12)"),
        ("coupled_series", "porosity") => m("-", "porosity of the pore network: cell void volume / cell volume"),
        ("coupled_series", "interval") => m("s", "length of the coupled interval that ended at this row"),
        ("coupled_series", "flow_steps") => m("count", "flow steps of the interval that ended at this row"),
        ("coupled_series", "water_balance_error") => m("-", "largest relative water balance error of any flow step so far"),
        ("flow_series", "water_balance_error") => m("-", "largest relative water balance error of any flow step so far"),
        ("flow_series", "dt") => m("s", "flow time step of the last step"),
        ("flow_series", "time") => m("s", "simulated time of the flow model"),
        ("flow_curve", "saturation") => m("-", "water saturation of the quasi-static drainage at this capillary pressure"),
        ("flow_curve", "pc") => m("Pa", "imposed capillary pressure of the quasi-static drainage"),
        ("flow_curve", "pc_dimensionless") => m("-", "capillary pressure times mean grain radius / surface tension"),
        ("flow_curve", "invaded_units") => m("count", "units invaded by air at this capillary pressure"),
        ("snapshots", "id") => m("id", "grain id (row = id)"),
        ("snapshots", "position") => m("m", "grain centre x, y, z (columns)"),
        ("snapshots", "velocity") => m("m/s", "grain velocity x, y, z (columns)"),
        ("snapshots", "radius") => m("m", "grain radius"),
        ("flow_snapshots", "position") => m("m", "pore-unit position x, y, z (columns): power centre of its representative cell of the assembly at this snapshot"),
        ("flow_snapshots", "volume") => m("m^3", "pore-unit void volume at this snapshot"),
        ("flow_snapshots", "pressure") => m("Pa", "water pressure of the pore unit"),
        ("flow_snapshots", "saturation") => m("-", "water saturation of the pore unit"),
        ("flow_snapshots", "phase") => m("id", "phase of the pore unit: 0 saturated, 1 air-water interface, 2 drained"),
        ("flow_snapshots", "interface") => m("-", "1 where the unit holds an air-water interface that is not drained, else 0"),
        ("flow_snapshots", "air_filled") => m("-", "1 where the unit is drained (air-filled), else 0"),
        ("flow", "pressure") => m("Pa", "water pressure of the saturated solve per pore unit"),
        ("flow", "excluded") => m("-", "1 for a unit left out of the saturated system (a floating cluster), else 0"),
        _ => None,
    };
    if specific.is_some() {
        return specific;
    }
    match name {
        // Time-series columns shared by several groups.
        "time" => m("s", "simulated time"),
        "step" => m("count", "DEM step (time step of the run)"),
        "kinetic_energy" => m("J", "kinetic energy of the grains"),
        "elastic_energy" => m("J", "elastic energy stored in the contacts"),
        "unbalanced" => m("-", "unbalanced force ratio: mean net force / mean contact force"),
        "wall_stress" => m("Pa", "normal stress on the walls x_min, x_max, y_min, y_max, z_min, z_max (columns)"),
        "absorption_ratio" => m("-", "mass of water absorbed / dry grain mass, g/g"),
        "mean_radius_ratio" => m("-", "mean grain radius / mean dry radius"),
        "normalised_swelling_rate" => m("-", "(1 / (k0 R0)) dR/dt, R the mean radius (the paper's Fig. 7)"),
        "wetted_fraction" => m("-", "wetted grain surface / total grain surface, f_w of Eq. 12 (the paper's Fig. 11)"),
        "bed_height" => m("m", "height of the bed: top of the highest grain above the z_min wall"),
        "dem_substeps" => m("count", "DEM steps of the interval that ended at this row"),
        "saturation" => m("-", "water saturation of the pore space: water volume / void volume"),
        "capillary_pressure" => m("Pa", "capillary pressure: air pressure - mean water pressure of the interface units"),
        "capillary_pressure_interface_avg" => m("Pa", "capillary pressure: air pressure - mean water pressure of the interface units"),
        "capillary_pressure_volume_avg" => m("Pa", "capillary pressure: air pressure - water-volume mean water pressure"),
        "water_pressure_interface_avg" => m("Pa", "mean water pressure of the interface units"),
        "water_pressure_volume_avg" => m("Pa", "water-volume weighted mean water pressure"),
        "interfacial_area" => m("m^2", "air-water interfacial area of the pore units"),
        "interface_units" => m("count", "pore units holding an air-water interface"),
        "drained_units" => m("count", "pore units drained to air"),
        "invasions" => m("count", "air invasions of pore units so far"),
        "rejected_steps" => m("count", "flow steps rejected and redone so far"),
        "void_volume" => m("m^3", "void volume of the pore network"),
        "water_volume" => m("m^3", "water volume in the pore network"),
        "water_out" => m("m^3", "water that left through the walls x_min, x_max, y_min, y_max, z_min, z_max (columns) so far"),
        "absorbed" => m("m^3", "water absorbed by the grains so far"),
        "truncated_removed" => m("m^3", "water removed by truncation of saturations to [0, 1] so far"),
        "truncated_added" => m("m^3", "water added by truncation of saturations to [0, 1] so far"),
        "grain_water_balance_error" => m("-", "largest relative error between grain volume growth and water absorbed"),
        "retriangulations" => m("count", "rebuilds of the triangulation and pore units so far"),
        "overlap_excess_relative" => m("-", "largest grain overlap / grain radius"),
        "fluid_overpressure" => m("Pa", "largest water pressure above the air's that the grains felt at the interval's start (0 without fluid forces)"),
        // The pore-unit assembly of the first build.
        "unit_position" => m("m", "pore-unit position x, y, z (columns): power centre of its representative cell"),
        "unit_volume" => m("m^3", "pore-unit void volume"),
        "unit_cells" => m("count", "tetrahedral cells merged into the unit"),
        "unit_n" => m("count", "throats of the unit: n of Eq. 1 (its shape selector), at least 4"),
        "unit_body_radius" => m("m", "radius of the unit's inscribed pore body"),
        "unit_threshold_pressure" => m("Pa", "capillary pressure at which the unit's drainage starts (Eq. 1)"),
        "unit_threshold_saturation" => m("-", "saturation at the unit's threshold pressure"),
        "unit_walls" => m("id", "bit mask of the walls the unit touches: 1 x_min, 2 x_max, 4 y_min, 8 y_max, 16 z_min, 32 z_max"),
        "unit_wall_area" => m("m^2", "void area of the unit on the walls x_min ... z_max (columns)"),
        "throat_units" => m("id", "the two pore units a throat joins (row indices of the unit datasets)"),
        "throat_radius" => m("m", "inscribed radius of the throat"),
        "throat_entry_pressure" => m("Pa", "capillary pressure at which air enters through the throat"),
        "throat_fluid_area" => m("m^2", "fluid cross-section of the throat"),
        "throat_conductance_factor" => m("m^3", "saturated conductance times viscosity, sum over the facets of A R_h^2 / (2 L)"),
        "throat_facets" => m("count", "triangle facets merged into the throat"),
        "cell_vertices" => m("m", "tetrahedron corners x, y, z (columns), four rows per cell"),
        "cell_connectivity" => m("id", "rows of cell_vertices of each tetrahedron (four columns)"),
        "cell_void_volume" => m("m^3", "void volume of the cell (tetrahedron minus grain sectors)"),
        "cell_tet_volume" => m("m^3", "volume of the tetrahedron"),
        "cell_unit" => m("id", "pore unit the cell belongs to (-1: none)"),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn group_keys() {
        assert_eq!(group_key("/flow_snapshots/f000003"), "flow_snapshots");
        assert_eq!(group_key("/pores"), "pores");
        assert_eq!(group_key("timeseries"), "timeseries");
    }

    #[test]
    fn specific_before_shared() {
        assert_eq!(describe("flow_curve", "saturation").unwrap().units, "-");
        assert!(describe("coupled_series", "porosity").unwrap().description.contains("network"));
        assert!(describe("timeseries", "porosity").unwrap().description.contains("DEM box"));
        assert!(describe("pores", "nonsense").is_none());
    }
}
