//! Shared set-up for the DEM validation tests: the SAP bead material and a small world that owns all
//! state and steps it with a one-process communicator.
#![allow(dead_code)]

use nalgebra::Vector3;
use swell_hpc::case::{DampingSpec, WallSpec};
use swell_hpc::dem::material::Material;
use swell_hpc::dem::walls::ServoSettings;
use swell_hpc::dem::{Contacts, DemParams, DemPipeline, Grains, StepReport, Walls};
use swell_hpc::par::Comm;

pub mod coupled_bed;

/// The paper's dry SAP bead: E = 10 kPa, nu = 0.3, rho = 1000 kg/m^3, radius 230 um.
pub const R: f64 = 230e-6;
pub const RHO: f64 = 1000.0;

pub fn sap(friction: f64) -> Material {
    Material { young: 10e3, poisson: 0.3, friction, density: RHO }
}

pub struct World {
    pub g: Grains,
    pub c: Contacts,
    pub w: Walls,
    pub p: DemParams,
    pub pipe: DemPipeline,
    pub comm: Comm,
    pub last: StepReport,
}

impl World {
    pub fn new(g: Grains, w: Walls, p: DemParams) -> Self {
        Self { g, c: Contacts::default(), w, p, pipe: DemPipeline::default(), comm: Comm::local(), last: StepReport::default() }
    }

    pub fn step(&mut self) -> StepReport {
        self.last = self.pipe.step(&mut self.g, &mut self.c, &mut self.w, &self.p, &self.comm).expect("finite step");
        self.last
    }
}

/// Walls all open: free space.
pub fn open_walls() -> Walls {
    Walls::new([WallSpec::Open; 6], [0.0; 3], [1.0; 3], ServoSettings::default())
}

/// Only a fixed floor at z = 0.
pub fn floor_only() -> Walls {
    let mut m = [WallSpec::Open; 6];
    m[4] = WallSpec::Fixed;
    Walls::new(m, [-1.0, -1.0, 0.0], [2.0, 2.0, 2.0], ServoSettings::default())
}

/// Parameters with one grain material, walls of the same material, time step `safety` x Rayleigh.
pub fn params(mat: Material, damping: DampingSpec, safety: f64, gravity: Vector3<f64>) -> DemParams {
    let dt = safety * swell_hpc::dem::timestep::critical(swell_hpc::case::CriticalStep::Rayleigh, R, RHO, mat.young, mat.poisson);
    DemParams::new(vec![mat], mat, damping, dt, gravity, 0.1)
}

/// Hertz effective modulus of two SAP beads, or of a bead on a SAP wall: E / (2 (1 - nu^2)) [Pa].
pub fn e_star_sap() -> f64 {
    10e3 / (2.0 * (1.0 - 0.09))
}

/// Path of the built binary.
pub fn bin() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_BIN_EXE_swell-hpc"))
}

/// Runs the binary with `args` (no mpirun); returns (exit success, stdout, stderr).
pub fn run_bin(args: &[&str]) -> (bool, String, String) {
    let out = std::process::Command::new(bin()).args(args).output().expect("run swell-hpc");
    (out.status.success(), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

/// `mpirun` with the flags Open MPI needs as root and on a 2-core machine; `None` if not installed.
pub fn mpirun(n: usize, args: &[&str]) -> Option<(bool, String, String)> {
    let which = std::process::Command::new("sh").args(["-c", "command -v mpirun"]).output().ok()?;
    if !which.status.success() {
        return None;
    }
    let out = std::process::Command::new("mpirun")
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .args(["--oversubscribe", "-n", &n.to_string()])
        .arg(bin())
        .args(args)
        .output()
        .expect("run mpirun");
    Some((out.status.success(), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned()))
}

/// Starts `mpirun -n N swell-hpc ARGS` in the background (in its own process group, so that the
/// whole job can be signalled), with stderr piped.
pub fn spawn_mpirun(n: usize, args: &[&str]) -> std::process::Child {
    use std::os::unix::process::CommandExt;
    std::process::Command::new("mpirun")
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .args(["--oversubscribe", "-n", &n.to_string()])
        .arg(bin())
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .process_group(0)
        .spawn()
        .expect("start mpirun")
}

/// Waits until `path` exists (at most `limit`).
pub fn wait_for(path: &std::path::Path, limit: std::time::Duration) {
    let t = std::time::Instant::now();
    while !path.exists() && t.elapsed() < limit {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// Project root (for the shipped case files).
pub fn root() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

// ---- Random packings with overlaps, for the pore-unit and flow tests ----
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;
use swell_hpc::pore::cells::GrainPoint;
use swell_hpc::pore::geom;

/// A random packing with overlaps in a box: no point in three spheres (each sphere overlaps at most
/// one other), and spheres that cross a wall cross one wall only and overlap no other sphere.
pub struct Packing {
    pub grains: Vec<GrainPoint>,
    pub walls: swell_hpc::dem::WallPlanes,
    pub union_in_box: f64,
}

pub fn packing(n: usize, seed: u64) -> Packing {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let l = 14.0e-4;
    let walls = [0.0, l, 0.0, l, 0.0, 1.2 * l];
    let mut g: Vec<GrainPoint> = Vec::new();
    let mut partner: Vec<Option<usize>> = Vec::new();
    let mut crosses: Vec<bool> = Vec::new();
    let mut tries = 0;
    while g.len() < n && tries < 200_000 {
        tries += 1;
        let r = rng.gen_range(0.8e-4..1.2e-4);
        // Centres up to 0.05 R beyond the wall-contact position, so some grains cross a wall.
        let p = [0, 1, 2].map(|a| rng.gen_range(walls[2 * a] + 0.95 * r..walls[2 * a + 1] - 0.95 * r));
        let crossing: Vec<usize> = (0..6).filter(|&w| {
            let d = if w % 2 == 0 { p[w / 2] - walls[w] } else { walls[w] - p[w / 2] };
            d < r
        }).collect();
        if crossing.len() > 1 {
            continue;
        }
        let mut over = Vec::new();
        let mut ok = true;
        for (j, q) in g.iter().enumerate() {
            let d = ((p[0] - q.pos[0]).powi(2) + (p[1] - q.pos[1]).powi(2) + (p[2] - q.pos[2]).powi(2)).sqrt();
            if d < r + q.radius {
                // Overlap at most 5 % of the smaller radius.
                if d < r + q.radius - 0.05 * r.min(q.radius) {
                    ok = false;
                    break;
                }
                over.push(j);
            }
        }
        if !ok || over.len() > 1 || (!crossing.is_empty() && !over.is_empty()) {
            continue;
        }
        if let Some(&j) = over.first() {
            if partner[j].is_some() || crosses[j] {
                continue;
            }
            partner[j] = Some(g.len());
        }
        partner.push(over.first().copied());
        crosses.push(!crossing.is_empty());
        g.push(GrainPoint { id: g.len() as u64, pos: p, radius: r });
    }
    let mut union = 0.0;
    for (i, a) in g.iter().enumerate() {
        union += 4.0 / 3.0 * PI * a.radius.powi(3);
        if let Some(j) = partner[i] {
            if j > i {
                let b = &g[j];
                let d = ((a.pos[0] - b.pos[0]).powi(2) + (a.pos[1] - b.pos[1]).powi(2) + (a.pos[2] - b.pos[2]).powi(2)).sqrt();
                union -= geom::lens_volume(a.radius, b.radius, d);
            }
        }
        for w in 0..6 {
            let d = if w % 2 == 0 { a.pos[w / 2] - walls[w] } else { walls[w] - a.pos[w / 2] };
            union -= geom::sphere_plane_overlap(a.radius, d);
        }
    }
    let lenses = partner.iter().filter(|p| p.is_some()).count() / 2;
    let cross = crosses.iter().filter(|&&c| c).count();
    println!("packing: {} grains, {lenses} overlapping pairs, {cross} grains crossing a wall", g.len());
    assert!(lenses > 10 && cross > 10, "the packing must exercise lenses and caps");
    Packing { grains: g, walls: swell_hpc::dem::WallPlanes(walls), union_in_box: union }
}

pub fn write_packing(path: &std::path::Path, p: &Packing) {
    let pos: Vec<Vector3<f64>> = p.grains.iter().map(|g| Vector3::new(g.pos[0], g.pos[1], g.pos[2])).collect();
    let radius: Vec<f64> = p.grains.iter().map(|g| g.radius).collect();
    swell_hpc::io::packing_txt::write(path, &pos, &radius, (p.walls.lo(), p.walls.hi())).unwrap();
}


/// Writes `DIR/NAME.toml`: a rigid scene (no DEM step) on the packing file `packing`, with six
/// fixed walls, a `[pores]` section holding `pores` and then `rest` (e.g. a `[flow]` section).
pub fn rigid_case(dir: &std::path::Path, name: &str, packing: &std::path::Path, pores: &str, rest: &str) -> std::path::PathBuf {
    let path = dir.join(format!("{name}.toml"));
    let walls: String = ["x_min", "x_max", "y_min", "y_max", "z_min", "z_max"].iter().map(|w| format!("{w} = {{ mode = \"fixed\" }}\n")).collect();
    let text = format!(
        "[run]\nname = \"{name}\"\nmax_steps = 0\n[grains]\ndiameter = 2e-4\ndensity = 1000.0\nyoung_modulus = 10e3\n\
         poisson_ratio = 0.3\nfriction_deg = 5.5\n[box.walls]\n{walls}[protocol]\ninitial = {{ kind = \"file\", path = \"{}\" }}\n\
         [protocol.procedure]\nkind = \"dynamics\"\n[output]\nfinal_packing = false\n[pores]\n{pores}\n{rest}\n",
        packing.display()
    );
    std::fs::write(&path, text).unwrap();
    path
}
