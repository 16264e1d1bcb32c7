//! The figures of `swell-hpc plot`: which series each figure takes from which run, and the
//! section maps. See [`super`] for the list and `docs/postprocessing.md` for the files.

use super::chart::{xy_chart, Axes, Curve, Style};
use super::fit::{fit_alpha, wetted_fraction, AlphaFit};
use super::run::RunData;
use super::section::{self, Panel, Plane, Scale};
use super::PostError;
use crate::swell::timescales as ts;
use std::path::{Path, PathBuf};

/// Where the section maps cut the bed, and when.
#[derive(Debug, Clone)]
pub struct SectionOptions {
    /// Normal of the vertical plane: 0 = x, 1 = y.
    pub axis: usize,
    /// Position of the plane along its normal \[m\]; `None` = the middle of the bed.
    pub at: Option<f64>,
    /// Times \[s\] of the panels (the nearest flow snapshot each); `None` = spread over the run.
    pub times: Option<Vec<f64>>,
    /// Most panels in a map.
    pub max_panels: usize,
}

impl Default for SectionOptions {
    fn default() -> Self {
        Self { axis: 1, at: None, times: None, max_panels: 6 }
    }
}

/// Options of the plot command.
#[derive(Debug, Clone)]
pub struct PlotOptions {
    /// Folder the figures go to (created).
    pub out: PathBuf,
    pub section: SectionOptions,
}

/// What was drawn.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct PlotReport {
    /// Every file written.
    pub files: Vec<PathBuf>,
    /// The Eq. 22 fit of each coupled run: (legend name, fit or why none).
    pub fits: Vec<(String, Result<AlphaFit, String>)>,
    /// What was left out, and why.
    pub notes: Vec<String>,
}

/// The experiment of Mirnyy et al. (2013) placed in Fig. 5, with the inputs the paper gives for it
/// (Sect. 3.3): k0 = 5e-3 1/s, l = 0.2 m, K = 1e-11 m^2 (Diersch et al. 2011); f_w = 1, and the
/// paper's grains (D = 460 um, rho = 1000 kg/m^3, E = 10 kPa) for tau_def.
pub fn mirnyy_ratios() -> (f64, f64) {
    let abs = ts::tau_abs(1.0, 5e-3);
    let flow = ts::tau_flow(0.2, 1e-3, 1e-11);
    let def = ts::tau_def(460e-6, 1000.0, 1e4);
    (def / abs, flow / abs)
}

/// A run's legend name: its case name, or with its folder when two runs share a name.
fn legend(runs: &[RunData]) -> Vec<String> {
    runs.iter()
        .map(|r| {
            let dup = runs.iter().filter(|o| o.name == r.name).count() > 1;
            if dup {
                format!("{} ({})", r.name, r.dir.display())
            } else {
                r.name.clone()
            }
        })
        .collect()
}

/// Pairs of two columns of one series group, finite rows only, with `fx`, `fy` applied.
fn pairs(r: &RunData, group: &str, x: &str, y: &str, fx: f64, fy: f64) -> Option<Vec<(f64, f64)>> {
    let (a, b) = (r.column(group, x)?, r.column(group, y)?);
    Some(a.iter().zip(b).map(|(&u, &v)| (u * fx, v * fy)).filter(|(u, v)| u.is_finite() && v.is_finite()).collect())
}

/// The time-scale ratios of a run's summary (`time_scales`): (tau_def/tau_abs, tau_flow/tau_abs),
/// each `None` when its time is unknown; infinite where a time is.
fn ratios(r: &RunData) -> Option<(f64, f64)> {
    let t = r.summary.get("time_scales")?;
    let v = |k: &str| -> Option<f64> {
        let s = t.get(k)?;
        if s.get("infinite").and_then(|b| b.as_bool()) == Some(true) {
            return Some(f64::INFINITY);
        }
        s.get("seconds").and_then(|x| x.as_f64())
    };
    let (a, d, f) = (v("tau_abs")?, v("tau_def")?, v("tau_flow")?);
    Some((d / a, f / a))
}

/// Draws every figure the runs in `dirs` have data for into `opts.out`.
pub fn plot(dirs: &[PathBuf], opts: &PlotOptions) -> Result<PlotReport, PostError> {
    if dirs.is_empty() {
        return Err(PostError::Input("no run folder given: swell-hpc plot RUN_DIR... [--out DIR]".into()));
    }
    if opts.section.axis > 1 {
        return Err(PostError::Input(format!("section axis {} is not a horizontal axis: use x or y", opts.section.axis)));
    }
    if opts.section.max_panels == 0 {
        return Err(PostError::Input("--panels must be at least 1".into()));
    }
    let runs = dirs.iter().map(|d| RunData::open(d)).collect::<Result<Vec<_>, _>>()?;
    let names = legend(&runs);
    let coupled: Vec<usize> = (0..runs.len()).filter(|&i| runs[i].coupled()).collect();
    let drainage: Vec<usize> = (0..runs.len()).filter(|&i| !runs[i].coupled() && (runs[i].series.contains_key("flow_series") || runs[i].series.contains_key("flow_curve"))).collect();
    if coupled.is_empty() && drainage.is_empty() {
        let which: Vec<String> = runs.iter().map(|r| r.dir.display().to_string()).collect();
        return Err(PostError::Input(format!(
            "nothing to plot: {} {} none of the series the figures need (/coupled_series of a swelling run, /flow_series or /flow_curve of a drainage run)",
            which.join(", "),
            if which.len() == 1 { "has" } else { "have" }
        )));
    }
    // The section is checked against every run before anything is drawn.
    let sections = runs.iter().map(|r| section_plan(r, &opts.section)).collect::<Result<Vec<_>, _>>()?;
    std::fs::create_dir_all(&opts.out).map_err(|e| PostError::Write { path: opts.out.clone(), message: e.to_string() })?;
    let mut rep = PlotReport::default();
    for (i, r) in runs.iter().enumerate() {
        if !coupled.contains(&i) && !drainage.contains(&i) {
            rep.notes.push(format!("{}: no flow or coupled series (a DEM-only run): left out of the figures", r.dir.display()));
        }
    }
    let out = |stem: &str| opts.out.join(stem);
    if !coupled.is_empty() {
        coupled_figures(&runs, &names, &coupled, &out, &mut rep)?;
    }
    if !drainage.is_empty() {
        drainage_figures(&runs, &names, &drainage, &out, &mut rep)?;
    }
    // Water balance of every run with flow.
    let mut wb = Vec::new();
    for &i in coupled.iter().chain(&drainage) {
        let g = if runs[i].coupled() { "coupled_series" } else { "flow_series" };
        if let Some(p) = pairs(&runs[i], g, "time", "water_balance_error", 1.0, 1.0) {
            // Zero is drawn at 1e-18 on the log axis.
            wb.push(Curve { label: names[i].clone(), points: p.into_iter().map(|(t, e)| (t, e.abs().max(1e-18))).collect(), style: Style::Line, color: Some(i) });
        }
    }
    if !wb.is_empty() {
        let axes = Axes { x: "time [s]".into(), y: "largest relative water balance error [-]".into(), y_log: true, ..Default::default() };
        chart(&mut rep, out("water-balance"), "Water balance error (0 drawn at 1e-18)", &axes, &wb, &[])?;
    }
    for (i, plan) in sections.iter().enumerate() {
        match plan {
            Some(p) => section_maps(&runs[i], &names[i], p, &opts.out, &mut rep)?,
            None => rep.notes.push(format!("{}: no flow snapshot: no section map", runs[i].dir.display())),
        }
    }
    let manifest = serde_json::json!({
        "runs": runs.iter().zip(&names).map(|(r, n)| serde_json::json!({"name": n, "dir": r.dir})).collect::<Vec<_>>(),
        "files": rep.files,
        "alpha_exp": rep.fits.iter().map(|(n, f)| match f {
            Ok(f) => serde_json::json!({"run": n, "alpha_exp": f.alpha, "alpha_exp_stderr": f.stderr, "rms": f.rms, "points": f.points, "at_bound": f.at_bound}),
            Err(e) => serde_json::json!({"run": n, "error": e}),
        }).collect::<Vec<_>>(),
        "notes": rep.notes,
    });
    let mp = opts.out.join("plot.json");
    let text = serde_json::to_string_pretty(&manifest).unwrap_or_default() + "\n";
    crate::io::atomic_write(&mp, text.as_bytes()).map_err(|e| PostError::Write { path: mp.clone(), message: e.to_string() })?;
    rep.files.push(mp);
    Ok(rep)
}

/// Figs. 5-11 of the coupled runs `idx`, and the Eq. 22 fit of each (into its summary.json).
fn coupled_figures(runs: &[RunData], names: &[String], idx: &[usize], out: &dyn Fn(&str) -> PathBuf, rep: &mut PlotReport) -> Result<(), PostError> {
    const G: &str = "coupled_series";
    let curves = |x: &str, y: &str, fx: f64, fy: f64| -> Vec<Curve> {
        idx.iter().filter_map(|&i| pairs(&runs[i], G, x, y, fx, fy).map(|p| Curve { label: names[i].clone(), points: p, style: Style::Line, color: Some(i) })).collect()
    };
    let sw = "water saturation Sw [-]";
    let q = "absorption ratio [g/g]";
    let sat_axis = Some((0.0, 1.0));
    let axes = |x: &str, y: &str| Axes { x: x.into(), y: y.into(), ..Default::default() };
    // Fig. 6.
    let mut a = axes(sw, "capillary pressure pc = p_air - p_w (interface units) [Pa]");
    a.x_range = sat_axis;
    chart(rep, out("fig06-pc-saturation"), "Fig. 6: capillary pressure against saturation", &a, &curves("saturation", "capillary_pressure_interface_avg", 1.0, 1.0), &[])?;
    chart(rep, out("fig07-swelling-rate"), "Fig. 7: normalised swelling rate against absorption ratio", &axes(q, "(1 / (k0 R0)) dR/dt [-]"), &curves("absorption_ratio", "normalised_swelling_rate", 1.0, 1.0), &[])?;
    let mut a = axes(sw, "air-water interfacial area [mm^2]");
    a.x_range = sat_axis;
    chart(rep, out("fig08-interfacial-area"), "Fig. 8: air-water interfacial area against saturation", &a, &curves("saturation", "interfacial_area", 1.0, 1e6), &[])?;
    let mut a = axes(q, sw);
    a.y_range = Some((0.0, 1.02));
    chart(rep, out("fig09-saturation"), "Fig. 9: saturation against absorption ratio", &a, &curves("absorption_ratio", "saturation", 1.0, 1.0), &[])?;
    chart(rep, out("fig10-bed-height"), "Fig. 10: bed height against absorption ratio", &axes(q, "bed height [mm]"), &curves("absorption_ratio", "bed_height", 1.0, 1e3), &[])?;
    // Fig. 11 with the fits.
    let mut c11 = vec![Curve { label: "1:1".into(), points: vec![(0.0, 0.0), (1.0, 1.0)], style: Style::Dashed, color: None }];
    let mut notes = Vec::new();
    for &i in idx {
        let r = &runs[i];
        let (Some(s), Some(f)) = (r.column(G, "saturation"), r.column(G, "wetted_fraction")) else { continue };
        c11.push(Curve { label: names[i].clone(), points: s.iter().zip(f).map(|(&a, &b)| (a, b)).filter(|p| p.0.is_finite() && p.1.is_finite()).collect(), style: Style::Markers, color: Some(i) });
        match fit_alpha(s, f) {
            Ok(fit) => {
                let pts = (0..=100).map(|k| k as f64 / 100.0).map(|x| (x, wetted_fraction(x, fit.alpha))).collect();
                let value = if fit.at_bound { format!("at the bound {:.0} (a step)", fit.alpha) } else { format!("{:.3} +- {:.3}", fit.alpha, fit.stderr) };
                c11.push(Curve { label: format!("{} Eq. 22: alpha_exp = {value}", names[i]), points: pts, style: Style::Line, color: Some(i) });
                notes.push(format!("{}: alpha_exp = {value} (rms {:.3}, {} points)", names[i], fit.rms, fit.points));
                write_fit(r, &fit)?;
                rep.fits.push((names[i].clone(), Ok(fit)));
            }
            Err(e) => rep.fits.push((names[i].clone(), Err(e.to_string()))),
        }
    }
    let a = Axes { x: sw.into(), y: "wetted solid fraction f_w [-]".into(), x_range: sat_axis, y_range: Some((0.0, 1.02)), legend_lower: true, ..Default::default() };
    chart(rep, out("fig11-wetted-fraction"), "Fig. 11: wetted fraction against saturation, fits of Eq. 22", &a, &c11, &notes)?;
    // Fig. 5.
    let (mx, my) = mirnyy_ratios();
    let (xlo, xhi, ylo, yhi) = (1e-8, 1e2, 1e-3, 1e3);
    let mut c5 = vec![
        Curve { label: "tau_flow = tau_abs".into(), points: vec![(xlo, 1.0), (xhi, 1.0)], style: Style::Dashed, color: None },
        Curve { label: "tau_def = tau_abs".into(), points: vec![(1.0, ylo), (1.0, yhi)], style: Style::Dashed, color: Some(7) },
        Curve { label: format!("Mirnyy et al. (2013): ({mx:.2e}, {my:.1})"), points: vec![(mx, my)], style: Style::Markers, color: Some(3) },
    ];
    let mut n5 = Vec::new();
    for &i in idx {
        match ratios(&runs[i]) {
            Some((x, y)) if y.is_finite() && y > 0.0 => {
                // A rigid bed (tau_def infinite) is drawn at the right edge.
                let (xd, tag) = if x.is_finite() { (x, String::new()) } else { (xhi, " (rigid: tau_def infinite, drawn at the edge)".to_string()) };
                c5.push(Curve { label: format!("{}: ({}, {:.3}){tag}", names[i], if x.is_finite() { format!("{x:.2e}") } else { "inf".into() }, y), points: vec![(xd, y)], style: Style::Markers, color: Some(i) });
            }
            Some(_) => n5.push(format!("{}: off the map (no swelling: tau_abs infinite)", names[i])),
            None => n5.push(format!("{}: no time_scales in its summary.json", names[i])),
        }
    }
    let a = Axes { x: "tau_def / tau_abs [-]".into(), y: "tau_flow / tau_abs [-]".into(), x_log: true, y_log: true, x_range: Some((xlo, xhi)),
        y_range: Some((ylo, yhi)),
        legend_lower: true,
        // The regimes of the paper's Sect. 3.3.
        texts: vec![
            ((2e-8, 5e2), "flow slower than absorption: suction, dynamic flow (ii)".into()),
            ((2e-8, 0.6), "flow faster than absorption: quasi-static capillarity (i)".into()),
            ((1.5, 5e2), "clogging (iv)".into()),
        ],
    };
    rep.notes.extend(n5.iter().cloned());
    chart(rep, out("fig05-regime-map"), "Fig. 5: time scales (Eqs. 13-18) at the start, f_w = 1", &a, &c5, &n5)?;
    Ok(())
}

/// Draws a chart into `rep`, or, when no run has a point for it, notes why it is left out (no
/// empty image).
fn chart(rep: &mut PlotReport, stem: PathBuf, title: &str, axes: &Axes, curves: &[Curve], notes: &[String]) -> Result<(), PostError> {
    if curves.iter().all(|c| c.points.is_empty() || c.label == "1:1") {
        let name = stem.file_name().map_or(String::new(), |f| f.to_string_lossy().into_owned());
        rep.notes.push(format!("{name}: no run has the series it needs: left out"));
        return Ok(());
    }
    rep.files.extend(xy_chart(&stem, title, axes, curves, notes)?);
    Ok(())
}

/// Writes the fit into the run's summary.json (`alpha_exp`, `alpha_exp_stderr`), atomically.
fn write_fit(r: &RunData, fit: &AlphaFit) -> Result<(), PostError> {
    let p = r.dir.join("summary.json");
    let mut s = r.summary.clone();
    if let Some(m) = s.as_object_mut() {
        m.insert("alpha_exp".into(), serde_json::json!(fit.alpha));
        m.insert("alpha_exp_stderr".into(), serde_json::json!(fit.stderr));
        m.insert("alpha_exp_points".into(), serde_json::json!(fit.points));
        m.insert("alpha_exp_at_bound".into(), serde_json::json!(fit.at_bound));
    }
    let text = serde_json::to_string_pretty(&s).unwrap_or_default() + "\n";
    crate::io::atomic_write(&p, text.as_bytes()).map_err(|e| PostError::Write { path: p.clone(), message: e.to_string() })
}

/// pc-S and Sw(t) of the drainage runs `idx`.
fn drainage_figures(runs: &[RunData], names: &[String], idx: &[usize], out: &dyn Fn(&str) -> PathBuf, rep: &mut PlotReport) -> Result<(), PostError> {
    let mut pcs = Vec::new();
    let mut swt = Vec::new();
    for &i in idx {
        let r = &runs[i];
        if let Some(p) = pairs(r, "flow_series", "saturation", "capillary_pressure", 1.0, 1.0) {
            pcs.push(Curve { label: format!("{} (dynamic)", names[i]), points: p, style: Style::Line, color: Some(i) });
        }
        if let Some(p) = pairs(r, "flow_curve", "saturation", "pc", 1.0, 1.0) {
            pcs.push(Curve { label: format!("{} (quasi-static)", names[i]), points: p, style: Style::Markers, color: Some(i) });
        }
        if let Some(p) = pairs(r, "flow_series", "time", "saturation", 1.0, 1.0) {
            swt.push(Curve { label: names[i].clone(), points: p, style: Style::Line, color: Some(i) });
        }
    }
    if !pcs.is_empty() {
        let a = Axes { x: "water saturation Sw [-]".into(), y: "capillary pressure pc [Pa]".into(), x_range: Some((0.0, 1.0)), ..Default::default() };
        chart(rep, out("drainage-pc-saturation"), "Drainage: capillary pressure against saturation", &a, &pcs, &[])?;
    }
    if !swt.is_empty() {
        let a = Axes { x: "time [s]".into(), y: "water saturation Sw [-]".into(), y_range: Some((0.0, 1.02)), ..Default::default() };
        chart(rep, out("drainage-saturation-time"), "Drainage: saturation against time", &a, &swt, &[])?;
    }
    Ok(())
}

/// The plane and flow snapshots of a run's section maps, checked before anything is drawn;
/// `None` for a run without flow snapshots.
struct SectionPlan {
    plane: Plane,
    snaps: Vec<usize>,
}

/// The bed's extent along `axis` \[m\]: grain surfaces of a grain snapshot.
fn grain_extent(r: &RunData, group: &str, axis: usize) -> Result<(f64, f64), PostError> {
    let (x, rad) = (r.read(&format!("snapshots/{group}"), "position")?, r.read(&format!("snapshots/{group}"), "radius")?);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (p, &rr) in x.chunks_exact(3).zip(&rad) {
        lo = lo.min(p[axis] - rr);
        hi = hi.max(p[axis] + rr);
    }
    Ok((lo, hi))
}

fn section_plan(r: &RunData, o: &SectionOptions) -> Result<Option<SectionPlan>, PostError> {
    if r.flow_snaps.is_empty() || r.grain_snaps.is_empty() {
        return Ok(None);
    }
    let (lo, hi) = grain_extent(r, &r.grain_snaps[0].group, o.axis)?;
    let name = ["x", "y"][o.axis];
    let at = match o.at {
        Some(a) if !(a > lo && a < hi) => {
            return Err(PostError::Input(format!(
                "--section-at {a:e} m is outside the bed of {}: {name} in ({lo:.4e}, {hi:.4e}) m",
                r.dir.display()
            )))
        }
        Some(a) => a,
        None => 0.5 * (lo + hi),
    };
    let n = r.flow_snaps.len();
    let snaps: Vec<usize> = match &o.times {
        Some(ts) => {
            let mut v: Vec<usize> = ts
                .iter()
                .map(|&t| (0..n).min_by(|&a, &b| (r.flow_snaps[a].time - t).abs().total_cmp(&(r.flow_snaps[b].time - t).abs())).expect("n > 0"))
                .collect();
            v.dedup();
            v.truncate(o.max_panels);
            v
        }
        None if n <= o.max_panels => (0..n).collect(),
        None => {
            let m = o.max_panels;
            let mut v: Vec<usize> = (0..m).map(|k| if m == 1 { n - 1 } else { (k * (n - 1) + (m - 1) / 2) / (m - 1) }).collect();
            v.dedup();
            v
        }
    };
    Ok(Some(SectionPlan { plane: Plane { axis: o.axis, at }, snaps }))
}

/// The saturation and water-pressure maps of one run.
fn section_maps(r: &RunData, name: &str, plan: &SectionPlan, dir: &Path, rep: &mut PlotReport) -> Result<(), PostError> {
    let pl = plan.plane;
    let mut sat = Vec::new();
    let mut pres = Vec::new();
    let (mut u0, mut u1, mut z0, mut z1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for &k in &plan.snaps {
        let fs = &r.flow_snaps[k];
        let fg = format!("flow_snapshots/{}", fs.group);
        let pos = if r.has(&fg, "position") { r.read(&fg, "position")? } else { r.read("pores", "unit_position")? };
        let (s, p) = (r.read(&fg, "saturation")?, r.read(&fg, "pressure")?);
        let vol = if r.has(&fg, "volume") { r.read(&fg, "volume")? } else { r.read("pores", "unit_volume")? };
        // The grain snapshot of the same step (written with it), else the nearest in time.
        let gs = r.grain_snaps.iter().find(|g| g.step == fs.step).unwrap_or_else(|| r.grain_snaps.iter().min_by(|a, b| (a.time - fs.time).abs().total_cmp(&(b.time - fs.time).abs())).expect("checked"));
        let gg = format!("snapshots/{}", gs.group);
        let (gx, gr) = (r.read(&gg, "position")?, r.read(&gg, "radius")?);
        let mean_r = gr.iter().sum::<f64>() / gr.len().max(1) as f64;
        let mut circles = Vec::new();
        for (c, &rr) in gx.chunks_exact(3).zip(&gr) {
            let (q, d) = pl.project([c[0], c[1], c[2]]);
            u0 = u0.min(q[0] - rr);
            u1 = u1.max(q[0] + rr);
            z0 = z0.min(q[1] - rr);
            z1 = z1.max(q[1] + rr);
            if d.abs() < rr {
                circles.push((q, (rr * rr - d * d).sqrt()));
            }
        }
        let band = section::BAND_RADII * mean_r;
        let (mut pts, mut sv, mut pv) = (Vec::new(), Vec::new(), Vec::new());
        for (i, c) in pos.chunks_exact(3).enumerate() {
            let (q, d) = pl.project([c[0], c[1], c[2]]);
            if d.abs() <= band {
                pts.push(q);
                sv.push(s[i]);
                pv.push(p[i]);
            }
        }
        let (ws, wv) = s.iter().zip(&vol).fold((0.0, 0.0), |(a, b), (&si, &vi)| (a + si * vi.max(0.0), b + vi.max(0.0)));
        let title = format!("t = {:.3e} s, Sw = {:.3}", fs.time, if wv > 0.0 { ws / wv } else { f64::NAN });
        if pts.len() < 3 {
            rep.notes.push(format!("{name}: {} unit(s) near the section at t = {:.3e} s: panel left out", pts.len(), fs.time));
            continue;
        }
        sat.push(Panel { title: title.clone(), points: pts.clone(), values: sv, circles: circles.clone() });
        pres.push(Panel { title, points: pts, values: pv, circles });
    }
    if sat.is_empty() {
        rep.notes.push(format!("{name}: no panel with units near the section: no map"));
        return Ok(());
    }
    let ext = ((u0, u1), (z0, z1));
    let (plo, phi) = pres.iter().flat_map(|p| p.values.iter().copied()).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    let (plo, phi) = if phi > plo { (plo, phi) } else { (plo - 1.0, phi + 1.0) };
    let safe: String = name.chars().map(|c| if c.is_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect();
    let u_name = ["y", "x"][pl.axis];
    let head = |what: &str| format!("{name}: {what} on the section {} = {:.3} mm ({u_name}-z plane)", pl.axis_name(), pl.at * 1e3);
    for (what, panels, scale, file) in [
        ("water saturation", &sat, Scale { label: "Sw [-]".into(), lo: 0.0, hi: 1.0 }, format!("section-{safe}-saturation.png")),
        ("water pressure", &pres, Scale { label: "p_w [Pa]".into(), lo: plo, hi: phi }, format!("section-{safe}-pressure.png")),
    ] {
        let path = dir.join(file);
        section::draw_map(&path, &head(what), u_name, ext, panels, &scale)?;
        rep.files.push(path);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_experiment_sits_where_the_paper_puts_it() {
        // Sect. 3.3: tau_flow / tau_abs "in the order of 10" for Mirnyy et al. (2013).
        let (x, y) = mirnyy_ratios();
        assert!((y - 10.19).abs() < 0.01, "{y}");
        assert!(x > 1e-8 && x < 1e-5, "{x}");
    }
}
