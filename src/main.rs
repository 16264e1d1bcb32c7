//! The `swell-hpc` command line. No physics here: parse arguments, initialise MPI, read the case,
//! call the library, print on rank 0, set the exit code.

use clap::{Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use swell_hpc::case::Case;
use swell_hpc::par::Comm;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use swell_hpc::sim::{Derived, EndReason, Progress, RunOptions, Simulation, TimeScales};

#[derive(Parser, Debug)]
#[command(name = "swell-hpc", version, about = "Unsaturated flow in deforming packings of swelling grains (DEM + pore units + IMPES)")]
#[command(args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(clap::Args, Debug, Clone)]
struct RunArgs {
    /// Case file (TOML).
    case: Option<PathBuf>,
    /// Output directory; overrides `output.dir` of the case.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the time spent in each stage at the end.
    #[arg(long)]
    timings: bool,
    /// Continue from a checkpoint (written by any number of ranks).
    #[arg(long, value_name = "CHECKPOINT")]
    restart: Option<PathBuf>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run a case (same as giving the case file alone).
    Run(RunArgs),
    /// Validate a case file and exit: its keys, its packing file, its time step and loads against
    /// the physics, and its memory estimate.
    Check {
        case: PathBuf,
        /// Ranks the run will use (the memory estimate is per rank); default: the ranks of this call.
        #[arg(long)]
        ranks: Option<usize>,
    },
    /// Print derived quantities of a case (time steps, solid volume, expected box size) and the
    /// paper's time scales tau_abs, tau_def, tau_flow (Eqs. 13-18, with K from a saturated solve of
    /// the case's packing) and its regime of Fig. 5.
    Info {
        case: PathBuf,
        /// Also write the figures as JSON: to FILE, or with no FILE (or `-`) to stdout in place of
        /// the text.
        #[arg(long, value_name = "FILE", num_args = 0..=1, default_missing_value = "-")]
        json: Option<PathBuf>,
    },
    /// Draw the figures of one or several runs (the paper's Figs. 5-11, drainage pc-S and Sw(t),
    /// the water balance, section maps of saturation and pressure) as PNG and SVG, fit Eq. 22 to
    /// each swelling run and write alpha_exp into its summary.json. Serial (rank 0 draws).
    Plot {
        /// Run output folders (each with summary.json and its HDF5 file).
        #[arg(required = true)]
        runs: Vec<PathBuf>,
        /// Folder for the figures; default RUN/figures for one run, PARENT/figures for several
        /// (the first run's parent).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Normal of the vertical section of the maps: x or y.
        #[arg(long, default_value = "y", value_parser = ["x", "y"])]
        section_axis: String,
        /// Position of the section along its normal [m]; default the middle of the bed.
        #[arg(long, value_name = "M")]
        section_at: Option<f64>,
        /// Times of the map panels [s], comma-separated (the nearest flow snapshot each); default
        /// spread over the run.
        #[arg(long, value_delimiter = ',', value_name = "T,...")]
        times: Option<Vec<f64>>,
        /// Most panels in a section map.
        #[arg(long, default_value_t = 6)]
        panels: usize,
    },
    /// DEM benchmark: run a case (by default cases/bench-dem.toml) without per-step output and report
    /// grain-steps per second.
    Bench {
        /// Case file of the benchmark scene.
        #[arg(default_value = "cases/bench-dem.toml")]
        case: PathBuf,
        /// Number of DEM steps to time (overrides run.max_steps).
        #[arg(long, default_value_t = 20000)]
        steps: u64,
        /// Output directory for the benchmark's summary.json.
        #[arg(long, default_value = "out/bench-dem")]
        out: PathBuf,
    },
}

fn main() -> ExitCode {
    let Some(universe) = mpi::initialize() else {
        eprintln!("swell-hpc: MPI could not be initialised");
        return ExitCode::from(2);
    };
    let comm = Comm::new(mpi::topology::SimpleCommunicator::world());
    init_logging(&comm);
    let cli = Cli::parse();
    let code = match dispatch(cli, &comm) {
        Ok(Done::Finished) => ExitCode::SUCCESS,
        // Every rank stopped together after writing the checkpoint: no abort needed.
        Ok(Done::Interrupted(msg)) => {
            if comm.is_root() {
                eprintln!("swell-hpc: {msg}");
            }
            ExitCode::from(130)
        }
        Err(msg) => {
            if comm.size() > 1 {
                // This rank may have failed alone (a file only it reads, a non-finite force in its slab,
                // a failed write): the others would wait for it in the next collective. Stop them all.
                eprintln!("swell-hpc: error on rank {} of {}: {msg}", comm.rank(), comm.size());
                comm.abort(1);
            }
            eprintln!("swell-hpc: error: {msg}");
            ExitCode::from(1)
        }
    };
    drop(universe);
    code
}

fn init_logging(comm: &Comm) {
    let filter = tracing_subscriber::EnvFilter::try_from_env("SWELL_LOG").unwrap_or_else(|_| "warn".into());
    let _ = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).with_target(false).try_init();
    tracing::debug!(rank = comm.rank(), size = comm.size(), "MPI initialised");
}

fn load(path: &Path) -> Result<Case, String> {
    Case::from_file(path).map_err(|e| e.to_string())
}

/// How a command ended without error.
enum Done {
    Finished,
    /// Stopped by a signal after writing a checkpoint.
    Interrupted(String),
}

fn dispatch(cli: Cli, comm: &Comm) -> Result<Done, String> {
    let root = comm.is_root();
    match cli.command {
        Some(Command::Check { case, ranks }) => {
            let c = load(&case)?;
            let ranks = ranks.unwrap_or(comm.size()).max(1);
            let pre = swell_hpc::sim::preflight::preflight(&c, ranks, None).map_err(|e| e.to_string())?;
            if root {
                let m = &pre.memory;
                let dt = if c.run.max_steps > 0 {
                    format!("dt = {:.4e} s = {:.3} x the Rayleigh critical step; ", pre.dt, pre.dt / pre.rayleigh_dt)
                } else {
                    String::new()
                };
                println!(
                    "{}: ok ({dt}{} grains; memory estimate {:.3} GB on the busiest of {} rank(s))",
                    case.display(),
                    m.grains,
                    m.per_rank_gb(),
                    m.ranks
                );
            }
            Ok(Done::Finished)
        }
        Some(Command::Info { case, json }) => {
            let c = load(&case)?;
            let d = Simulation::derived(&c);
            let t = swell_hpc::sim::time_scales(&c, comm); // collective: the permeameter
            if root {
                let stdout_json = json.as_deref() == Some(Path::new("-"));
                if !stdout_json {
                    print_info(&c, &d, &t);
                }
                if let Some(p) = &json {
                    let v = serde_json::json!({ "case": c.run.name, "derived": d, "time_scales": t });
                    let text = serde_json::to_string_pretty(&v).map_err(|e| e.to_string())? + "\n";
                    if stdout_json {
                        print!("{text}");
                    } else {
                        std::fs::write(p, text).map_err(|e| format!("cannot write {}: {e}", p.display()))?;
                    }
                }
                if t.tau_flow.seconds.is_none() && !t.tau_flow.infinite {
                    eprintln!("swell-hpc info: warning: tau_flow {}", t.tau_flow.note);
                }
            }
            Ok(Done::Finished)
        }
        Some(Command::Bench { case, steps, out }) => {
            let mut c = load(&case)?;
            c.run.max_steps = steps;
            c.output.timeseries_every = steps.max(1);
            c.output.snapshot_every = 0;
            c.output.final_packing = false;
            c.output.progress_interval_s = f64::INFINITY;
            run_case(c, Some(out), true, None, comm, "bench")
        }
        Some(Command::Plot { runs, out, section_axis, section_at, times, panels }) => {
            if !root {
                return Ok(Done::Finished);
            }
            let out = out.unwrap_or_else(|| match runs.as_slice() {
                [one] => one.join("figures"),
                _ => runs[0].parent().unwrap_or(Path::new(".")).join("figures"),
            });
            let section = swell_hpc::post::SectionOptions { axis: if section_axis == "x" { 0 } else { 1 }, at: section_at, times, max_panels: panels };
            let rep = swell_hpc::post::plot(&runs, &swell_hpc::post::PlotOptions { out: out.clone(), section }).map_err(|e| e.to_string())?;
            for (name, fit) in &rep.fits {
                match fit {
                    Ok(f) if f.at_bound => println!("{name}: alpha_exp at the fit's bound {} (f_w(S) is a step; Eq. 22, {} points, rms {:.3e})", f.alpha, f.points, f.rms),
                    Ok(f) => println!("{name}: alpha_exp = {:.4} +- {:.4} (Eq. 22, {} points, rms {:.3e})", f.alpha, f.stderr, f.points, f.rms),
                    Err(e) => println!("{name}: no alpha_exp: {e}"),
                }
            }
            for n in &rep.notes {
                eprintln!("swell-hpc plot: note: {n}");
            }
            println!("swell-hpc plot: {} files in {}", rep.files.len(), out.display());
            Ok(Done::Finished)
        }
        Some(Command::Run(args)) => run_args(args, comm),
        None => run_args(cli.run, comm),
    }
}

fn run_args(args: RunArgs, comm: &Comm) -> Result<Done, String> {
    let Some(case) = args.case else {
        return Err("no case file given; usage: swell-hpc CASE.toml [--out DIR] (see --help)".into());
    };
    let c = load(&case)?;
    run_case(c, args.out, args.timings, args.restart, comm, "run")
}

fn run_case(case: Case, out: Option<PathBuf>, timings: bool, restart: Option<PathBuf>, comm: &Comm, what: &str) -> Result<Done, String> {
    let root = comm.is_root();
    let out_dir = out.unwrap_or_else(|| case.output.dir.clone());
    let mut sim = match &restart {
        Some(p) => Simulation::from_checkpoint(&case, p, comm),
        None => Simulation::from_case(&case, comm),
    }
    .map_err(|e| e.to_string())?;
    // SIGINT and SIGTERM ask the run to checkpoint and stop at the next step (on all ranks at once).
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop)).map_err(|e| format!("cannot install a signal handler: {e}"))?;
    }
    let grains = comm.sum(sim.grains.owned as f64); // collective: outside the rank-0 block
    if root {
        eprintln!(
            "swell-hpc {what}: case `{}`, {} grains on {} rank(s), dt = {:.4e} s ({:.3} of the critical {:.4e} s), output in {}",
            case.run.name,
            grains,
            comm.size(),
            sim.params.dt,
            sim.params.dt / sim.critical_dt,
            sim.critical_dt,
            out_dir.display()
        );
    }
    if root {
        if let Some(p) = &restart {
            eprintln!("swell-hpc {what}: restarting from {} at step {}, t = {:.4e} s", p.display(), sim.step, sim.time);
        }
    }
    let opts = RunOptions { out_dir: out_dir.clone(), stop: Some(stop) };
    let res = sim.run(comm, &opts, |p: &Progress| print_progress(p)).map_err(|e| e.to_string())?;
    if root {
        let s = &res.summary;
        let get = |k: &str| s.get(k).cloned().unwrap_or_default();
        eprintln!(
            "swell-hpc {what}: finished `{}` after {} steps, t = {:.4e} s, wall {:.2} s, {:.3e} grain-steps/s; porosity {:.4}, box {}, phase {}{}",
            case.run.name,
            get("steps"),
            res.last.time,
            get("wall_time_s").as_f64().unwrap_or(0.0),
            get("grain_steps_per_second").as_f64().unwrap_or(0.0),
            res.last.porosity,
            fmt_box(&res.last.box_size),
            get("phase"),
            match res.end {
                EndReason::Finished => "",
                EndReason::StepCap => " (NOT converged: step cap reached)",
                EndReason::Interrupted => " (interrupted)",
            }
        );
        if timings {
            eprintln!("stage times [s]: {}", get("timers_s"));
            eprintln!("DEM step parts [s]: {}", get("stage_times_s"));
        }
        eprintln!("summary: {}", out_dir.join("summary.json").display());
    }
    if res.end == EndReason::Interrupted {
        return Ok(Done::Interrupted(format!(
            "interrupted by a signal at step {}; checkpoint written; continue with --restart {}",
            sim.step,
            out_dir.join("checkpoint.h5").display()
        )));
    }
    Ok(Done::Finished)
}

fn fmt_box(b: &[f64; 3]) -> String {
    format!("{:.4} x {:.4} x {:.4} mm", b[0] * 1e3, b[1] * 1e3, b[2] * 1e3)
}

fn fmt_duration(s: f64) -> String {
    let s = s.round() as u64;
    format!("{:02}:{:02}:{:02}", s / 3600, (s / 60) % 60, s % 60)
}

fn print_progress(p: &Progress) {
    let eta = p.eta.map_or("--:--:--".to_string(), fmt_duration);
    if let Some((sw, dt)) = p.flow {
        // A run that swells from its pores ends when the water is used up: its share, and an ETA
        // from it (or from the end time, whichever is sooner).
        let (used, label) = p.water_used.map_or((String::new(), "ETA(end time)"), |u| (format!("  water used {:5.1} %", 100.0 * u), "ETA"));
        eprintln!("step {:>9}  t = {:.4e} s  Sw {:.4}{used}  dt {:.3e} s  elapsed {}  {label} {}", p.step, p.time, sw, dt, fmt_duration(p.elapsed), eta);
        return;
    }
    eprintln!(
        "step {:>9}  t = {:.4e} s  porosity {:.4}  unbalanced {:.3e}  [{}]  elapsed {}  ETA(cap) {}",
        p.step,
        p.time,
        p.porosity,
        p.unbalanced,
        p.phase.name(),
        fmt_duration(p.elapsed),
        eta
    );
}

fn print_info(c: &Case, d: &Derived, t: &TimeScales) {
    println!("case                    {}", c.run.name);
    println!("grains                  {}", d.grains);
    println!("critical time step      {:.6e} s ({:?})", d.critical_time_step, c.dem.critical_step);
    println!("time step used          {:.6e} s ({:.3} x critical)", d.time_step, d.time_step / d.critical_time_step);
    println!("solid volume            {:.6e} m^3", d.solid_volume);
    match d.initial_solid_fraction {
        Some(f) => println!("initial solid fraction  {f:.4}"),
        None => println!("initial solid fraction  (set by the packing file)"),
    }
    if let (Some(n), Some(l)) = (d.target_porosity, d.expected_box_edge) {
        println!("expected box at n = {n:.3}  {:.4} mm cube", l * 1e3);
    }
    if let Some(o) = d.overlap_at_target_stress {
        println!("overlap at target stress {:.3} % of a diameter (Hertz, F = sigma d^2)", 100.0 * o);
    }
    print_time_scales(t);
}

/// The time scales block: one line per time (`name  value unit  (note)`; an infinite time prints
/// `inf`, an unknown one `unknown`) and per ratio, and the regime of Fig. 5.
fn print_time_scales(t: &TimeScales) {
    let time = |s: &swell_hpc::sim::timescales::Scale| match s.seconds {
        Some(x) => format!("{x:.6e} s"),
        None if s.infinite => "inf".to_string(),
        None => "unknown".to_string(),
    };
    println!("time scales (Sweijen et al. 2020, Sect. 3.3; f_w = {} at the start)", t.wetted_fraction);
    println!("tau_abs                 {}  ({})", time(&t.tau_abs), t.tau_abs.note);
    println!("tau_def                 {}  ({})", time(&t.tau_def), t.tau_def.note);
    println!("tau_flow                {}  ({})", time(&t.tau_flow), t.tau_flow.note);
    if let Some(f) = &t.flow {
        println!("bed height l            {:.6e} m", f.bed_height_m);
        println!("permeability K          {:.6e} m^2", f.permeability_m2);
    }
    for c in &t.comparisons {
        let ratio = if c.ratio.is_nan() { "undefined".to_string() } else { format!("{:.4e}", c.ratio) };
        let regime = if c.regime.is_empty() { String::new() } else { format!("regime {}: ", c.regime) };
        println!("{:<16} (Eq. {}) {ratio}  {}  {regime}{}", c.pair.name(), c.pair.equation(), c.relation.symbol(), c.meaning);
    }
    println!("Fig. 5                  {}", t.fig5);
}
