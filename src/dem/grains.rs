//! Grain state: a struct of arrays, one entry per spherical grain held by this rank. The first
//! `owned` entries are the grains this rank owns and integrates; the rest are ghosts, copies of
//! grains owned by a neighbouring rank that lie within interaction range of this rank's slab.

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
    /// Centre position \[m\].
    pub pos: Vec<Vector3<f64>>,
    /// Translational velocity [m/s] (at the half step inside a step, at the full step between steps).
    pub vel: Vec<Vector3<f64>>,
    /// Angular velocity [rad/s].
    pub angvel: Vec<Vector3<f64>>,
    /// Net force of the last force evaluation, contacts plus gravity, before local damping \[N\].
    pub force: Vec<Vector3<f64>>,
    /// Net torque of the last force evaluation [N m].
    pub torque: Vec<Vector3<f64>>,
    /// Radius \[m\]; state that may change every step (growth).
    pub radius: Vec<f64>,
    /// Mass \[kg\].
    pub mass: Vec<f64>,
    /// Moment of inertia about the centre [kg m^2].
    pub inertia: Vec<f64>,
    /// Index into the material table.
    pub material: Vec<u16>,
    /// Dry radius R0 \[m\]: the radius the grain was given (a swelling grain grows from it towards
    /// `swelling.max_radius_ratio` R0). Owned grains; a ghost's is 0.
    pub dry_radius: Vec<f64>,
    /// Number of owned grains; entries [owned, len) are ghosts.
    pub owned: usize,
}

/// Numbers in one migration record (a whole owned grain): id, pos, vel, angvel, force, torque,
/// radius, mass, inertia, material, dry radius.
pub const MIGRATE_LEN: usize = 21;
/// Numbers in one ghost record: id, pos, vel, angvel, radius, mass, inertia, material.
pub const GHOST_LEN: usize = 14;
/// Numbers in one per-step ghost update: pos, vel, angvel, radius, mass, inertia.
pub const UPDATE_LEN: usize = 12;

impl Grains {
    pub fn len(&self) -> usize {
        self.id.len()
    }

    pub fn is_empty(&self) -> bool {
        self.id.is_empty()
    }

    /// Appends an owned grain at rest with mass and inertia from its radius and `density` [kg/m^3].
    /// Only while there are no ghosts.
    pub fn push(&mut self, id: u64, pos: Vector3<f64>, radius: f64, density: f64, material: u16) {
        assert_eq!(self.owned, self.len(), "owned grains are added before ghosts");
        self.owned += 1;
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
        self.dry_radius.push(radius);
    }

    /// Growth hook: sets the radius of grain `i` \[m\] and scales its mass and inertia with the volume at
    /// the given `density` [kg/m^3] (a swelling SAP bead takes in water of about its own density).
    pub fn set_radius(&mut self, i: usize, radius: f64, density: f64) {
        self.radius[i] = radius;
        self.mass[i] = density * sphere_volume(radius);
        self.inertia[i] = sphere_inertia(self.mass[i], radius);
    }

    /// Largest radius of the owned grains \[m\] (0 for none).
    pub fn max_radius(&self) -> f64 {
        self.radius[..self.owned].iter().copied().fold(0.0, f64::max)
    }

    /// Smallest radius of the owned grains \[m\] (infinite for none).
    pub fn min_radius(&self) -> f64 {
        self.radius[..self.owned].iter().copied().fold(f64::INFINITY, f64::min)
    }

    /// Kinetic energy of owned grain `i`, translational plus rotational \[J\].
    pub fn kinetic_energy_of(&self, i: usize) -> f64 {
        0.5 * self.mass[i] * self.vel[i].norm_squared() + 0.5 * self.inertia[i] * self.angvel[i].norm_squared()
    }

    /// Kinetic energy of the owned grains \[J\] (a local sum; see `sim::measure` for the global one).
    pub fn kinetic_energy(&self) -> f64 {
        (0..self.owned).map(|i| self.kinetic_energy_of(i)).sum()
    }

    /// Index of the first owned grain whose state is not finite, if any.
    pub fn first_non_finite(&self) -> Option<usize> {
        (0..self.owned).find(|&i| {
            !(self.pos[i].iter().all(|v| v.is_finite())
                && self.vel[i].iter().all(|v| v.is_finite())
                && self.angvel[i].iter().all(|v| v.is_finite())
                && self.radius[i].is_finite())
        })
    }
}

impl Grains {
    /// Drops every ghost.
    pub fn clear_ghosts(&mut self) {
        let n = self.owned;
        self.id.truncate(n);
        self.pos.truncate(n);
        self.vel.truncate(n);
        self.angvel.truncate(n);
        self.force.truncate(n);
        self.torque.truncate(n);
        self.radius.truncate(n);
        self.mass.truncate(n);
        self.inertia.truncate(n);
        self.material.truncate(n);
        self.dry_radius.truncate(n);
    }

    /// Keeps the owned grains with `keep[i]` (in their order); only without ghosts.
    pub fn retain_owned(&mut self, keep: &[bool]) {
        assert_eq!(self.owned, self.len(), "retain_owned needs the ghosts cleared");
        fn retain<T: Copy>(v: &mut Vec<T>, keep: &[bool]) {
            let mut k = 0;
            v.retain(|_| {
                k += 1;
                keep[k - 1]
            });
        }
        retain(&mut self.id, keep);
        retain(&mut self.pos, keep);
        retain(&mut self.vel, keep);
        retain(&mut self.angvel, keep);
        retain(&mut self.force, keep);
        retain(&mut self.torque, keep);
        retain(&mut self.radius, keep);
        retain(&mut self.mass, keep);
        retain(&mut self.inertia, keep);
        retain(&mut self.material, keep);
        retain(&mut self.dry_radius, keep);
        self.owned = self.id.len();
    }

    /// Orders the owned grains by id; only without ghosts.
    pub fn sort_owned_by_id(&mut self) {
        assert_eq!(self.owned, self.len(), "sort_owned_by_id needs the ghosts cleared");
        if self.id.is_sorted() {
            return;
        }
        let mut perm: Vec<usize> = (0..self.owned).collect();
        perm.sort_unstable_by_key(|&i| self.id[i]);
        fn apply<T: Copy>(v: &mut Vec<T>, perm: &[usize]) {
            let old = std::mem::take(v);
            v.extend(perm.iter().map(|&i| old[i]));
        }
        apply(&mut self.id, &perm);
        apply(&mut self.pos, &perm);
        apply(&mut self.vel, &perm);
        apply(&mut self.angvel, &perm);
        apply(&mut self.force, &perm);
        apply(&mut self.torque, &perm);
        apply(&mut self.radius, &perm);
        apply(&mut self.mass, &perm);
        apply(&mut self.inertia, &perm);
        apply(&mut self.material, &perm);
        apply(&mut self.dry_radius, &perm);
    }

    /// Appends the whole state of grain `i` to `buf` ([`MIGRATE_LEN`] numbers; the id travels as bits).
    pub fn pack_migrate(&self, i: usize, buf: &mut Vec<f64>) {
        buf.push(f64::from_bits(self.id[i]));
        for v in [&self.pos[i], &self.vel[i], &self.angvel[i], &self.force[i], &self.torque[i]] {
            buf.extend_from_slice(v.as_slice());
        }
        buf.extend_from_slice(&[self.radius[i], self.mass[i], self.inertia[i], self.material[i] as f64, self.dry_radius[i]]);
    }

    /// Appends an owned grain from a migration record; only without ghosts.
    pub fn unpack_migrate(&mut self, r: &[f64]) {
        assert_eq!(self.owned, self.len(), "owned grains are added before ghosts");
        let v = |k: usize| Vector3::new(r[k], r[k + 1], r[k + 2]);
        self.id.push(r[0].to_bits());
        self.pos.push(v(1));
        self.vel.push(v(4));
        self.angvel.push(v(7));
        self.force.push(v(10));
        self.torque.push(v(13));
        self.radius.push(r[16]);
        self.mass.push(r[17]);
        self.inertia.push(r[18]);
        self.material.push(r[19] as u16);
        self.dry_radius.push(r[20]);
        self.owned += 1;
    }

    /// Appends what a neighbour needs of grain `i` as a ghost ([`GHOST_LEN`] numbers).
    pub fn pack_ghost(&self, i: usize, buf: &mut Vec<f64>) {
        buf.push(f64::from_bits(self.id[i]));
        self.pack_update(i, buf);
        buf.push(self.material[i] as f64);
    }

    /// Appends a ghost from a ghost record.
    pub fn unpack_ghost(&mut self, r: &[f64]) {
        self.id.push(r[0].to_bits());
        self.pos.push(Vector3::zeros());
        self.vel.push(Vector3::zeros());
        self.angvel.push(Vector3::zeros());
        self.force.push(Vector3::zeros());
        self.torque.push(Vector3::zeros());
        self.radius.push(0.0);
        self.mass.push(0.0);
        self.inertia.push(0.0);
        self.material.push(r[13] as u16);
        self.dry_radius.push(0.0);
        let k = self.len() - 1;
        self.unpack_update(k, &r[1..1 + UPDATE_LEN]);
    }

    /// Appends the moving part of grain `i`'s state ([`UPDATE_LEN`] numbers).
    pub fn pack_update(&self, i: usize, buf: &mut Vec<f64>) {
        for v in [&self.pos[i], &self.vel[i], &self.angvel[i]] {
            buf.extend_from_slice(v.as_slice());
        }
        buf.extend_from_slice(&[self.radius[i], self.mass[i], self.inertia[i]]);
    }

    /// Overwrites the moving part of grain `k`'s state from an update record.
    pub fn unpack_update(&mut self, k: usize, r: &[f64]) {
        let v = |j: usize| Vector3::new(r[j], r[j + 1], r[j + 2]);
        self.pos[k] = v(0);
        self.vel[k] = v(3);
        self.angvel[k] = v(6);
        self.radius[k] = r[9];
        self.mass[k] = r[10];
        self.inertia[k] = r[11];
    }
}
