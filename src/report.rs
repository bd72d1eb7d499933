//! What `ovcm experiment` ([`crate::experiment`]) measured, and its Markdown and HTML
//! reports: the command line, the machine and the parameters of every run; per scene a table,
//! with several budgets a convergence table and plot (relMSE against seconds); the HTML adds
//! the reference and each algorithm's render, relative-error and σ images side by side, with
//! their centre quarters at 2×, and the colour scales. Image paths are relative to the report.

use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;

use crate::image_io::{self, ImageError};
use crate::settings::{Algorithm, Heuristics};

/// The percentile of a scene's σ values (over all its algorithms) that is the top of its σ
/// colour scale.
pub const SIGMA_SCALE_PERCENTILE: f64 = 0.99;

/// Everything an experiment measured; serialised as the `--json` file.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub command: String,
    /// UTC, ISO 8601.
    pub date: String,
    pub machine: Machine,
    /// `"8 iterations per run"` or `"5 s per run"`, or a list of budgets.
    pub budget: String,
    /// `"iterations"` or `"seconds"`: the unit of [`Report::budgets`].
    pub budget_unit: String,
    /// The budgets, ascending: the points of each run's convergence (the last is the table's).
    pub budgets: Vec<f64>,
    pub seed: u64,
    /// The bidirectional algorithms' parameters of every run.
    pub heuristics: Heuristics,
    /// Stopped early ([`crate::experiment::Config::stop`]): a run has fewer iterations than asked for (or, with a
    /// time budget, less time), the runs after it are not run.
    pub interrupted: bool,
    pub scenes: Vec<SceneReport>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Machine {
    pub threads: usize,
    pub cores: usize,
    pub cpu: Option<String>,
    pub os: String,
    pub ovcm_version: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct SceneReport {
    pub name: String,
    pub width: u32,
    pub height: u32,
    pub max_depth: u32,
    /// Light sub-paths per iteration of the bidirectional algorithms (`--light-paths`, else
    /// one per pixel).
    pub light_paths: usize,
    /// The reference the relMSE is against, if any.
    pub reference: Option<String>,
    /// Why there is no relMSE, when there is none.
    pub reference_note: Option<String>,
    /// The σ value shown as the top (yellow) of this scene's σ PNGs.
    pub sigma_scale: f32,
    /// The relative error shown as the top of this scene's error PNGs (with a reference).
    pub error_scale: Option<f32>,
    pub files: SceneFiles,
    pub runs: Vec<RunReport>,
}

/// A scene's own files, relative to the output folder.
#[derive(Debug, Clone, Serialize)]
pub struct SceneFiles {
    /// The reference as the relMSE saw it (box-downsampled to the renders' size).
    pub reference_png: Option<String>,
    pub reference_crop_png: Option<String>,
    /// relMSE against seconds, log-log, one line per algorithm (with several budgets and a
    /// reference).
    pub convergence_svg: Option<String>,
}

impl SceneFiles {
    pub(crate) fn new(scene: &str, reference: bool, several_budgets: bool) -> SceneFiles {
        let f = |name: &str| reference.then(|| format!("{scene}/{name}"));
        SceneFiles {
            reference_png: f("reference.png"),
            reference_crop_png: f("reference-crop.png"),
            convergence_svg: (reference && several_budgets)
                .then(|| format!("{scene}/convergence.svg")),
        }
    }
}

/// One budget's point of a run: what the image measured after the first iteration that
/// reached the budget.
#[derive(Debug, Clone, Serialize)]
pub struct ConvergencePoint {
    /// The budget (iterations or seconds, [`Report::budget_unit`]).
    pub budget: f64,
    pub iterations: u32,
    /// Render time to this point, without the snapshots' own time.
    pub seconds: f64,
    pub mean_pixel_std: Option<f64>,
    pub rel_mse: Option<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct RunReport {
    pub algorithm: Algorithm,
    /// Why the algorithm was not run on this scene (then the numbers are absent).
    pub not_run: Option<String>,
    pub iterations: Option<u32>,
    pub seconds: Option<f64>,
    /// s̄: the image mean of σ.
    pub mean_pixel_std: Option<f64>,
    pub rel_mse: Option<f64>,
    pub rmse: Option<f64>,
    /// 1 / (relMSE × seconds).
    pub efficiency: Option<f64>,
    /// Efficiency over the best of the scene's.
    pub relative_efficiency: Option<f64>,
    pub nonfinite_samples: Option<u64>,
    /// The run was stopped before its budget was spent.
    pub interrupted: bool,
    /// One point per budget reached, ascending ([`Report::budgets`]); the last is this row.
    pub convergence: Vec<ConvergencePoint>,
    pub files: Option<RunFiles>,
}

/// A run's files, relative to the output folder.
#[derive(Debug, Clone, Serialize)]
pub struct RunFiles {
    pub image_exr: String,
    pub image_png: String,
    pub image_crop_png: String,
    pub sigma_exr: String,
    pub sigma_png: String,
    pub sigma_crop_png: String,
    /// The per-pixel relative error against the reference (with a reference).
    pub error_exr: Option<String>,
    pub error_png: Option<String>,
    pub error_crop_png: Option<String>,
}

impl RunFiles {
    /// The PNGs, in the order the HTML shows them: render, relative error, σ, render crop,
    /// relative-error crop, σ crop (the error images when there is a reference).
    pub fn pngs(&self) -> [Option<&str>; 6] {
        [
            Some(&self.image_png),
            self.error_png.as_deref(),
            Some(&self.sigma_png),
            Some(&self.image_crop_png),
            self.error_crop_png.as_deref(),
            Some(&self.sigma_crop_png),
        ]
    }

    pub(crate) fn new(scene: &str, algorithm: Algorithm) -> RunFiles {
        let f = |suffix: &str| format!("{scene}/{algorithm}{suffix}");
        RunFiles {
            image_exr: f(".exr"),
            image_png: f(".png"),
            image_crop_png: f("-crop.png"),
            sigma_exr: f("-sigma.exr"),
            sigma_png: f("-sigma.png"),
            sigma_crop_png: f("-sigma-crop.png"),
            error_exr: Some(f("-error.exr")),
            error_png: Some(f("-error.png")),
            error_crop_png: Some(f("-error-crop.png")),
        }
    }
}

/// Writes `DIR/report.md` and `DIR/report.html`.
pub fn write_all(report: &Report, dir: &Path) -> Result<(), ImageError> {
    for (name, text) in [("report.md", markdown(report)), ("report.html", html(report))] {
        image_io::write_file_atomically(dir.join(name), |w| {
            std::io::Write::write_all(w, text.as_bytes())
        })?;
    }
    Ok(())
}

/// `x` with `digits` significant digits: plain between 10⁻³ and 10⁶, otherwise scientific.
pub fn significant(x: f64, digits: usize) -> String {
    if !x.is_finite() {
        return x.to_string();
    }
    if x == 0.0 {
        return "0".to_owned();
    }
    let magnitude = x.abs().log10().floor() as i64;
    if (-3..6).contains(&magnitude) {
        let decimals = (digits as i64 - 1 - magnitude).max(0) as usize;
        format!("{x:.decimals$}")
    } else {
        format!("{x:.prec$e}", prec = digits.saturating_sub(1))
    }
}

fn opt(x: Option<f64>, digits: usize) -> String {
    x.map_or_else(|| "–".to_owned(), |x| significant(x, digits))
}

const HEADERS: [&str; 7] =
    ["algorithm", "iterations", "seconds", "s̄", "relMSE", "efficiency", "rel. efficiency"];

/// A run's cells, after the algorithm's.
fn cells(run: &RunReport) -> Vec<String> {
    let interrupted = if run.interrupted { " (interrupted)" } else { "" };
    vec![
        run.iterations.map_or_else(|| "–".to_owned(), |n| format!("{n}{interrupted}")),
        opt(run.seconds, 3),
        opt(run.mean_pixel_std, 4),
        opt(run.rel_mse, 4),
        opt(run.efficiency, 4),
        opt(run.relative_efficiency, 3),
    ]
}

fn budget_line(report: &Report) -> String {
    format!(
        "{}, seed {}; {} threads on {} cores ({}), {}; ovcm {}",
        report.budget,
        report.seed,
        report.machine.threads,
        report.machine.cores,
        report.machine.cpu.as_deref().unwrap_or("CPU unknown"),
        report.machine.os,
        report.machine.ovcm_version
    )
}

/// The parameters of every run, as (name, value): the budget, seed, threads and the
/// bidirectional algorithms' settings (per scene: resolution, max depth and light paths, in
/// its line).
pub fn parameters(report: &Report) -> Vec<(&'static str, String)> {
    let h = &report.heuristics;
    vec![
        ("budget", report.budget.clone()),
        ("seed", report.seed.to_string()),
        ("threads", report.machine.threads.to_string()),
        (
            "light paths per iteration",
            h.light_paths.map_or_else(|| "one per pixel".to_owned(), |n| n.to_string()),
        ),
        ("merge radius r0 (of the scene's bounding radius)", h.radius.to_string()),
        ("radius exponent α", h.radius_alpha.to_string()),
        ("OVCM c (Eq. 10)", h.ovcm_c.to_string()),
        ("OVCM ϵ (Eq. 5)", h.ovcm_epsilon.to_string()),
        ("OVCM δ (banded reuse)", h.ovcm_delta.to_string()),
        ("OVCM footprint window (events; 0: exact)", h.ovcm_window.to_string()),
        ("VCM* density cells", h.density_cells.to_string()),
        ("vcm-corr cone half-angle (degrees)", h.corr_angle.to_string()),
    ]
}

/// The header of a convergence table's budget column.
fn budget_header(report: &Report, budget: f64) -> String {
    match report.budget_unit.as_str() {
        "seconds" => format!("{budget} s"),
        _ => format!("{budget} it."),
    }
}

/// A convergence table's cell: relMSE (iterations, seconds) at the budget, "–" where the run
/// did not reach it.
fn convergence_cell(run: &RunReport, budget: f64) -> String {
    run.convergence.iter().find(|p| p.budget == budget).map_or_else(
        || "–".to_owned(),
        |p| format!("{} ({} it, {} s)", opt(p.rel_mse, 4), p.iterations, significant(p.seconds, 3)),
    )
}

fn scene_line(scene: &SceneReport) -> String {
    let reference = match (&scene.reference, &scene.reference_note) {
        (_, Some(note)) => note.clone(),
        (Some(r), None) => format!("relMSE against {r}"),
        (None, None) => "no reference".to_owned(),
    };
    format!(
        "{}x{}, max depth {}, {} light paths per iteration; {reference}; σ images: viridis from 0 \
         to {} (the {}th percentile of the scene's σ), the same for every algorithm{}",
        scene.width,
        scene.height,
        scene.max_depth,
        scene.light_paths,
        significant(f64::from(scene.sigma_scale), 3),
        (SIGMA_SCALE_PERCENTILE * 100.0).round(),
        scene.error_scale.map_or_else(String::new, |e| format!(
            "; relative-error images: viridis from 0 to {} (the same percentile)",
            significant(f64::from(e), 3)
        ))
    )
}

const LEGEND: &str = "σ: per pixel, the sample standard deviation of one iteration's estimate \
    (Figure 31-6); s̄: its image mean; efficiency: 1 / (relMSE × seconds); rel. efficiency: \
    over the scene's best; relative error: per pixel, sqrt of the channel mean of \
    (render − reference)² / (reference² + 0.01), whose image mean of squares is relMSE.";

const INTERRUPTED: &str = "Interrupted: the run marked (interrupted) stopped before its budget \
    was spent, the runs after it were not run.";

fn md_escape(text: &str) -> String {
    text.replace('|', "\\|").replace('\n', " ")
}

/// The Markdown table of one scene.
pub fn markdown_table(scene: &SceneReport) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "| {} |", HEADERS.join(" | "));
    let _ = writeln!(s, "|{}", "---|".repeat(HEADERS.len()));
    for run in &scene.runs {
        match &run.not_run {
            Some(reason) => {
                let _ = writeln!(
                    s,
                    "| {} | not run: {} |{}",
                    run.algorithm,
                    md_escape(reason),
                    " |".repeat(HEADERS.len() - 2)
                );
            }
            None => {
                let _ = writeln!(s, "| {} | {} |", run.algorithm, cells(run).join(" | "));
            }
        }
    }
    s
}

/// The Markdown convergence table of one scene (relMSE at each budget), if it has several.
pub fn markdown_convergence(report: &Report, scene: &SceneReport) -> Option<String> {
    if report.budgets.len() < 2 {
        return None;
    }
    let mut s = String::new();
    let headers: Vec<String> = report.budgets.iter().map(|&b| budget_header(report, b)).collect();
    let _ = writeln!(s, "| relMSE at | {} |", headers.join(" | "));
    let _ = writeln!(s, "|---|{}", "---|".repeat(headers.len()));
    for run in scene.runs.iter().filter(|r| r.not_run.is_none()) {
        let cells: Vec<String> = report.budgets.iter().map(|&b| convergence_cell(run, b)).collect();
        let _ = writeln!(s, "| {} | {} |", run.algorithm, cells.join(" | "));
    }
    Some(s)
}

/// The whole Markdown report.
pub fn markdown(report: &Report) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# ovcm experiment\n");
    let _ = writeln!(s, "```sh\n{}\n```\n", report.command);
    let _ = writeln!(s, "{}  \n{}\n", report.date, budget_line(report));
    let _ = writeln!(s, "{LEGEND}\n");
    let _ = writeln!(s, "| parameter | value |\n|---|---|");
    for (name, value) in parameters(report) {
        let _ = writeln!(s, "| {} | {} |", md_escape(name), md_escape(&value));
    }
    s.push('\n');
    if report.interrupted {
        let _ = writeln!(s, "**{INTERRUPTED}**\n");
    }
    for scene in &report.scenes {
        let _ = writeln!(s, "## {}\n", scene.name);
        let _ = writeln!(s, "{}\n", scene_line(scene));
        let _ = writeln!(s, "{}", markdown_table(scene));
        if let Some(table) = markdown_convergence(report, scene) {
            let _ = writeln!(s, "{table}");
        }
        if let Some(svg) = &scene.files.convergence_svg {
            let _ = writeln!(s, "![relMSE against seconds, log-log]({svg})\n");
        }
        if let Some(png) = &scene.files.reference_png {
            let _ = writeln!(s, "Reference as compared: [{png}]({png})\n");
        }
    }
    s
}

fn html_escape(text: &str) -> String {
    text.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// The viridis stops as a CSS gradient, for the σ scale bar.
fn viridis_gradient() -> String {
    let stops: Vec<String> = (0..=10)
        .map(|k| {
            let [r, g, b] = crate::colormap::viridis(k as f32 / 10.0);
            format!("rgb({r},{g},{b})")
        })
        .collect();
    format!("linear-gradient(to right, {})", stops.join(", "))
}

/// The whole HTML report.
pub fn html(report: &Report) -> String {
    let mut s = String::new();
    let _ = write!(
        s,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <title>ovcm experiment</title>\n<style>\n\
         body {{ font-family: sans-serif; margin: 2em; }}\n\
         table {{ border-collapse: collapse; margin: 1em 0; }}\n\
         th, td {{ border: 1px solid #ccc; padding: 0.2em 0.6em; text-align: right; }}\n\
         th:first-child, td:first-child {{ text-align: left; }}\n\
         td.not-run {{ text-align: left; color: #a00; }}\n\
         table.images td {{ border: none; text-align: center; vertical-align: top; }}\n\
         table.images img {{ image-rendering: pixelated; display: block; }}\n\
         .bar {{ display: inline-block; width: 16em; height: 1em; vertical-align: middle; \
         background: {}; }}\n\
         pre.command {{ white-space: pre-wrap; overflow-wrap: anywhere; }}\n\
         table.params td {{ text-align: left; }}\n\
         code, pre {{ background: #f4f4f4; }}\n\
         </style>\n</head>\n<body>\n<h1>ovcm experiment</h1>\n",
        viridis_gradient()
    );
    let _ = writeln!(s, "<pre class=\"command\">{}</pre>", html_escape(&report.command));
    let _ = writeln!(
        s,
        "<p>{}<br>{}</p>\n<p>{}</p>",
        html_escape(&report.date),
        html_escape(&budget_line(report)),
        html_escape(LEGEND)
    );
    s.push_str("<table class=\"params\">\n<tr><th>parameter</th><th>value</th></tr>\n");
    for (name, value) in parameters(report) {
        let _ =
            writeln!(s, "<tr><td>{}</td><td>{}</td></tr>", html_escape(name), html_escape(&value));
    }
    s.push_str("</table>\n");
    if report.interrupted {
        let _ = writeln!(s, "<p><strong>{}</strong></p>", html_escape(INTERRUPTED));
    }
    for scene in &report.scenes {
        html_scene(&mut s, report, scene);
    }
    s.push_str("</body>\n</html>\n");
    s
}

fn html_scene(s: &mut String, report: &Report, scene: &SceneReport) {
    let _ = writeln!(s, "<h2>{}</h2>", html_escape(&scene.name));
    let _ = writeln!(s, "<p>{}</p>", html_escape(&scene_line(scene)));
    s.push_str("<table>\n<tr>");
    for h in HEADERS {
        let _ = write!(s, "<th>{}</th>", html_escape(h));
    }
    s.push_str("</tr>\n");
    for run in &scene.runs {
        let _ = write!(s, "<tr><td>{}</td>", run.algorithm);
        match &run.not_run {
            Some(reason) => {
                let _ = write!(
                    s,
                    "<td class=\"not-run\" colspan=\"{}\">not run: {}</td>",
                    HEADERS.len() - 1,
                    html_escape(reason)
                );
            }
            None => {
                for c in cells(run) {
                    let _ = write!(s, "<td>{}</td>", html_escape(&c));
                }
            }
        }
        s.push_str("</tr>\n");
    }
    s.push_str("</table>\n");
    if report.budgets.len() > 1 {
        let _ = write!(s, "<table class=\"convergence\">\n<tr><th>relMSE at</th>");
        for &b in &report.budgets {
            let _ = write!(s, "<th>{}</th>", html_escape(&budget_header(report, b)));
        }
        s.push_str("</tr>\n");
        for run in scene.runs.iter().filter(|r| r.not_run.is_none()) {
            let _ = write!(s, "<tr><td>{}</td>", run.algorithm);
            for &b in &report.budgets {
                let _ = write!(s, "<td>{}</td>", html_escape(&convergence_cell(run, b)));
            }
            s.push_str("</tr>\n");
        }
        s.push_str("</table>\n");
    }
    if let Some(svg) = &scene.files.convergence_svg {
        let path = html_escape(svg);
        let _ = writeln!(
            s,
            "<p><a href=\"{path}\"><img class=\"plot\" src=\"{path}\" alt=\"{} relMSE against \
             seconds, log-log\"></a></p>",
            html_escape(&scene.name)
        );
    }
    let _ = writeln!(
        s,
        "<p>σ scale: 0 <span class=\"bar\"></span> {}</p>",
        significant(f64::from(scene.sigma_scale), 3)
    );
    if let Some(e) = scene.error_scale {
        let _ = writeln!(
            s,
            "<p>relative-error scale: 0 <span class=\"bar\"></span> {}</p>",
            significant(f64::from(e), 3)
        );
    }

    let rendered: Vec<&RunReport> = scene.runs.iter().filter(|r| r.files.is_some()).collect();
    if rendered.is_empty() {
        return;
    }
    // Small renders are shown enlarged (whole pixels), up to 256 pixels wide.
    let zoom = (256 / scene.width.max(1)).max(1);
    let (w, h) = (scene.width * zoom, scene.height * zoom);
    let img = |path: &str, alt: &str| {
        let path = html_escape(path);
        format!(
            "<td><a href=\"{path}\"><img src=\"{path}\" width=\"{w}\" height=\"{h}\" \
             alt=\"{}\"></a></td>",
            html_escape(alt)
        )
    };
    let reference = scene.files.reference_png.is_some();
    s.push_str("<table class=\"images\">\n<tr><td></td>");
    if reference {
        s.push_str("<th>reference</th>");
    }
    for run in &rendered {
        let _ = write!(s, "<th>{}</th>", run.algorithm);
    }
    s.push_str("</tr>\n");
    let rows = [
        "render",
        "relative error",
        "σ",
        "render, centre 2×",
        "relative error, centre 2×",
        "σ, centre 2×",
    ];
    for (row, label) in rows.into_iter().enumerate() {
        if rendered.iter().all(|r| r.files.as_ref().is_some_and(|f| f.pngs()[row].is_none())) {
            continue;
        }
        let _ = write!(s, "<tr><th>{}</th>", html_escape(label));
        if reference {
            let beside = match row {
                0 => scene.files.reference_png.as_deref(),
                3 => scene.files.reference_crop_png.as_deref(),
                _ => None,
            };
            match beside {
                Some(path) => s.push_str(&img(path, &format!("reference {label}"))),
                None => s.push_str("<td></td>"),
            }
        }
        for run in &rendered {
            let Some(files) = &run.files else { continue };
            match files.pngs()[row] {
                Some(path) => s.push_str(&img(path, &format!("{} {label}", run.algorithm))),
                None => s.push_str("<td></td>"),
            }
        }
        s.push_str("</tr>\n");
    }
    s.push_str("</table>\n");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn significant_digits() {
        assert_eq!(significant(0.0, 3), "0");
        assert_eq!(significant(1234.567, 3), "1235");
        assert_eq!(significant(0.012345, 3), "0.0123");
        assert_eq!(significant(1.5, 3), "1.50");
        assert_eq!(significant(1.2345e-5, 3), "1.23e-5");
        assert_eq!(significant(3.0e7, 2), "3.0e7");
        assert_eq!(significant(f64::INFINITY, 3), "inf");
    }

    #[test]
    fn escapes() {
        assert_eq!(md_escape("a|b\nc"), "a\\|b c");
        assert_eq!(html_escape("<a & \"b\">"), "&lt;a &amp; &quot;b&quot;&gt;");
    }
}
