//! Pore-unit shape library and capillary pressure-saturation law.
