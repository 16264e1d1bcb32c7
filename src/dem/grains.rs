//! Grain state: a struct of arrays, one entry per spherical grain held by this rank.

use nalgebra::Vector3;

/// Moment of inertia of a solid sphere, I = (2/5) m r^2 [kg m^2].
pub fn sphere_inertia(mass: f64, radius: f64) -> f64 {
    0.4 * mass * radius * radius
}

/// Volume of a sphere, (4/3) pi r^3 [m^3].
pub fn sphere_volume(radius: f64) -> f64 {
    4.0 / 3.0 * std::f64::consts::PI * radius.powi(3)
}

/// The grains of one rank. All arrays have the same length; index i is one grain.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Grains {
    /// Global id, stable for the whole run and across ranks.
    pub id: Vec<u64>,
    /// Centre position [m].
    pub pos: Vec<Vector3<f64>>,
    /// Translational velocity [m/s] (at the half step inside a step, at the full step between steps).
    pub vel: Vec<Vector3<f64>>,
    /// Angular velocity [rad/s].
    pub angvel: Vec<Vector3<f64>>,
    /// Net force of the last force evaluation, contacts plus gravity, before local damping [N].
    pub force: Vec<Vector3<f64>>,
    /// Net torque of the last force evaluation [N m].
    pub torque: Vec<Vector3<f64>>,
    /// Radius [m]; state that may change every step (growth).
    pub radius: Vec<f64>,
    /// Mass [kg].
    pub mass: Vec<f64>,
    /// Moment of inertia about the centre [kg m^2].
    pub inertia: Vec<f64>,
    /// Index into the material table.
    pub material: Vec<u16>,
}

impl Grains {
    pub fn len(&self) -> usize {
        self.id.len()
    }

    pub fn is_empty(&self) -> bool {
        self.id.is_empty()
    }

    /// Appends a grain at rest with mass and inertia from its radius and `density` [kg/m^3].
    pub fn push(&mut self, id: u64, pos: Vector3<f64>, radius: f64, density: f64, material: u16) {
        let mass = density * sphere_volume(radius);
        self.id.push(id);
        self.pos.push(pos);
        self.vel.push(Vector3::zeros());
        self.angvel.push(Vector3::zeros());
        self.force.push(Vector3::zeros());
        self.torque.push(Vector3::zeros());
        self.radius.push(radius);
        self.mass.push(mass);
        self.inertia.push(sphere_inertia(mass, radius));
        self.material.push(material);
    }

    /// Growth hook: sets the radius of grain `i` [m] and scales its mass and inertia with the volume at
    /// the given `density` [kg/m^3] (a swelling SAP bead takes in water of about its own density).
    pub fn set_radius(&mut self, i: usize, radius: f64, density: f64) {
        self.radius[i] = radius;
        self.mass[i] = density * sphere_volume(radius);
        self.inertia[i] = sphere_inertia(self.mass[i], radius);
    }

    /// Largest radius [m] (0 for no grains).
    pub fn max_radius(&self) -> f64 {
        self.radius.iter().copied().fold(0.0, f64::max)
    }

    /// Smallest radius [m] (infinite for no grains).
    pub fn min_radius(&self) -> f64 {
        self.radius.iter().copied().fold(f64::INFINITY, f64::min)
    }

    /// Translational plus rotational kinetic energy [J].
    pub fn kinetic_energy(&self) -> f64 {
        (0..self.len())
            .map(|i| 0.5 * self.mass[i] * self.vel[i].norm_squared() + 0.5 * self.inertia[i] * self.angvel[i].norm_squared())
            .sum()
    }

    /// Total linear momentum [kg m/s].
    pub fn momentum(&self) -> Vector3<f64> {
        (0..self.len()).map(|i| self.vel[i] * self.mass[i]).sum()
    }

    /// Sum of sphere volumes, overlaps not removed [m^3].
    pub fn sphere_volume_sum(&self) -> f64 {
        self.radius.iter().map(|&r| sphere_volume(r)).sum()
    }

    /// Index of the first grain whose state is not finite, if any.
    pub fn first_non_finite(&self) -> Option<usize> {
        (0..self.len()).find(|&i| {
            !(self.pos[i].iter().all(|v| v.is_finite())
                && self.vel[i].iter().all(|v| v.is_finite())
                && self.angvel[i].iter().all(|v| v.is_finite())
                && self.radius[i].is_finite())
        })
    }
}
