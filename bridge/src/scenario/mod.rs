//! The paper's gust scenario (Figs 10–14) and others from files: what to run ([`Scenario`], from
//! a TOML or JSON file and the command line, with timed commands and named cases), running it,
//! and writing its CSV files, plots and the energy balance of free runs.

mod csv;
mod energy;
mod plot;

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use crane_model::outputs::INPUTS;
use crane_model::params::{param, Tunability};
use crane_model::spatial::SpatialSimulation;
use crane_model::{
    all_outputs, Enumerated, Inputs, ModelError, Motion, Outputs, Param, Params, Simulation,
    Variant, PARAMS,
};
use serde::Deserialize;

use crate::fmu_host::{Fmu, HostError};

pub use csv::{write_csv, write_table};
pub use energy::{energy_balance, Balance};
pub use plot::{
    write_energy_plot, write_heatmap, write_plots, ENERGY_FIGURE, FIGURES, HOIST_FIGURES, PLOT_SIZE,
};

/// Everything that defines one scenario run.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// The variants to run, each on the same parameters; plotted on the same axes.
    pub models: Vec<Variant>,
    /// Parameters (the variant in it is overridden by each of `models`).
    pub params: Params,
    pub horizon: f64,
    pub output_step: f64,
    pub output_dir: PathBuf,
    /// Timed commands of every case, in the file's order.
    pub at: Vec<Timed>,
    /// Named variations run one after the other; none: one run per model on `params` alone.
    pub cases: Vec<Case>,
}

/// A timed command: at the communication point t (which must be on the output grid), set one
/// tunable parameter or input by its public name, as the text a file or command line gives.
#[derive(Clone, Debug, PartialEq)]
pub struct Timed {
    pub t: f64,
    pub name: String,
    pub value: String,
}

/// One case: its own parameters on top of the scenario's, its own timed commands after the
/// scenario's, and whether it is a free run whose energy balance is checked.
#[derive(Clone, Debug, PartialEq)]
pub struct Case {
    pub name: String,
    pub parameters: Vec<(String, String)>,
    pub at: Vec<Timed>,
    pub energy_balance: bool,
}

/// What one case resolves to: its parameters and its commands, each at its output step.
#[derive(Clone, Debug)]
pub struct Plan {
    pub case: Option<String>,
    pub params: Params,
    pub commands: Vec<Command>,
    pub energy_balance: bool,
}

/// A checked timed command: applied after the outputs of step `step − 1` and before those of
/// step `step` are read, i.e. at the communication point t = step · output step.
#[derive(Clone, Debug)]
pub struct Command {
    pub step: usize,
    pub t: f64,
    pub name: String,
    pub target: Target,
    /// The value as a number (Boolean 0/1, an enumeration's code), as the FMU takes it.
    pub value: f64,
}

/// What a timed command sets.
#[derive(Clone, Copy)]
pub enum Target {
    Param(&'static Param),
    /// Index into [`INPUTS`].
    Input(usize),
}

impl fmt::Debug for Target {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Target::Param(p) => write!(f, "Param({})", p.name),
            Target::Input(i) => write!(f, "Input({})", INPUTS[*i]),
        }
    }
}

impl Default for Scenario {
    /// The paper's scenario: 100 s, Table 1, the default gust, reduced model, 10 ms output.
    fn default() -> Self {
        Scenario {
            models: vec![Variant::Reduced],
            params: Params::default(),
            horizon: 100.0,
            output_step: 0.01,
            output_dir: PathBuf::from("out/scenario"),
            at: Vec::new(),
            cases: Vec::new(),
        }
    }
}

/// A scenario file: every key optional, parameters by their public names.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    pub models: Option<Vec<String>>,
    pub horizon: Option<f64>,
    pub output_step: Option<f64>,
    pub output_dir: Option<PathBuf>,
    #[serde(default)]
    pub parameters: BTreeMap<String, Setting>,
    /// `[[at]]`: timed commands of every case.
    #[serde(default)]
    pub at: Vec<AtFile>,
    /// `[[cases]]`: named variations, each run on every model.
    #[serde(default)]
    pub cases: Vec<CaseFile>,
}

/// `[[at]]`: `t = 5.0`, `set = { "hoist.target" = 25.0 }`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AtFile {
    pub t: f64,
    pub set: BTreeMap<String, Setting>,
}

/// `[[cases]]`: `name`, optional `parameters`, `[[cases.at]]` and `energy_balance`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaseFile {
    pub name: String,
    #[serde(default)]
    pub parameters: BTreeMap<String, Setting>,
    #[serde(default)]
    pub at: Vec<AtFile>,
    #[serde(default)]
    pub energy_balance: bool,
}

/// The timed commands of `[[at]]` entries, one per name (a `set` table's names in
/// alphabetical order).
fn timed(at: &[AtFile]) -> Vec<Timed> {
    at.iter()
        .flat_map(|a| {
            a.set.iter().map(|(name, value)| Timed {
                t: a.t,
                name: name.clone(),
                value: value.to_string(),
            })
        })
        .collect()
}

/// A parameter value in a file: a number, a boolean or a name.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
pub enum Setting {
    Bool(bool),
    Number(f64),
    Text(String),
}

impl fmt::Display for Setting {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Setting::Bool(b) => write!(f, "{b}"),
            Setting::Number(x) => write!(f, "{x}"),
            Setting::Text(s) => write!(f, "{s}"),
        }
    }
}

impl ScenarioFile {
    /// Reads a `.toml` or `.json` file.
    pub fn read(path: &Path) -> Result<ScenarioFile, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let parsed = match path.extension().and_then(|e| e.to_str()) {
            Some("json") => serde_json::from_str(&text).map_err(|e| e.to_string()),
            Some("toml") => toml::from_str(&text).map_err(|e| e.to_string()),
            _ => Err("a scenario file must end in .toml or .json".to_string()),
        };
        parsed.map_err(|e| format!("{}: {e}", path.display()))
    }

    /// Applies the file's settings on top of `scenario`.
    pub fn apply(&self, scenario: &mut Scenario) -> Result<(), String> {
        if let Some(models) = &self.models {
            scenario.models = parse_models(models)?;
        }
        if let Some(h) = self.horizon {
            scenario.horizon = h;
        }
        if let Some(h) = self.output_step {
            scenario.output_step = h;
        }
        if let Some(d) = &self.output_dir {
            scenario.output_dir = d.clone();
        }
        for (name, value) in &self.parameters {
            scenario.params.set_text(name, &value.to_string())?;
        }
        scenario.at.extend(timed(&self.at));
        for c in &self.cases {
            if c.name.is_empty()
                || !c
                    .name
                    .chars()
                    .all(|ch| ch.is_ascii_alphanumeric() || ch == '_' || ch == '-')
            {
                return Err(format!(
                    "case name '{}': use letters, digits, '_' and '-' (it names files)",
                    c.name
                ));
            }
            if scenario.cases.iter().any(|d| d.name == c.name) {
                return Err(format!("case '{}' is given twice", c.name));
            }
            scenario.cases.push(Case {
                name: c.name.clone(),
                parameters: c
                    .parameters
                    .iter()
                    .map(|(n, v)| (n.clone(), v.to_string()))
                    .collect(),
                at: timed(&c.at),
                energy_balance: c.energy_balance,
            });
        }
        Ok(())
    }
}

/// Variant names to variants; "both" is reduced and full, the paper's comparison.
pub fn parse_models<S: AsRef<str>>(names: &[S]) -> Result<Vec<Variant>, String> {
    let mut out = Vec::new();
    for name in names {
        let name = name.as_ref();
        let add = match name {
            "both" => vec![Variant::Reduced, Variant::Full],
            "all" => Variant::ALL.to_vec(),
            _ => vec![Variant::from_name(name).ok_or_else(|| {
                format!(
                    "unknown model '{name}': use reduced, full, reduced_consistent, both or all"
                )
            })?],
        };
        for v in add {
            if !out.contains(&v) {
                out.push(v);
            }
        }
    }
    if out.is_empty() {
        return Err("no model to run".into());
    }
    Ok(out)
}

/// The library's simulation of a run: planar, or spatial with `motion = spatial`
/// (docs/spatial.md §8); the same outputs table either way, the crane's cables included.
// One per run, built once and never moved in a loop: the size difference costs nothing.
#[allow(clippy::large_enum_variant)]
enum LibrarySim {
    Planar(Simulation),
    Spatial(SpatialSimulation),
}

impl LibrarySim {
    fn new(p: Params) -> Result<LibrarySim, ModelError> {
        Ok(match p.spatial.motion {
            Motion::Planar => LibrarySim::Planar(Simulation::new(p)?),
            Motion::Spatial => LibrarySim::Spatial(SpatialSimulation::new(p)?),
        })
    }

    fn params(&self) -> &Params {
        match self {
            LibrarySim::Planar(s) => s.params(),
            LibrarySim::Spatial(s) => s.model().params(),
        }
    }

    fn set_params(&mut self, p: Params) -> Result<(), ModelError> {
        match self {
            LibrarySim::Planar(s) => s.set_params(p),
            LibrarySim::Spatial(s) => s.set_params(p),
        }
    }

    fn set_inputs(&mut self, i: Inputs) -> Result<(), ModelError> {
        match self {
            LibrarySim::Planar(s) => s.set_inputs(i),
            LibrarySim::Spatial(s) => s.set_inputs(i.spatial()),
        }
    }

    fn advance(&mut self, h: f64) -> Result<(), ModelError> {
        match self {
            LibrarySim::Planar(s) => s.advance(h),
            LibrarySim::Spatial(s) => s.advance(h),
        }
    }

    fn outputs(&self) -> Result<Outputs, ModelError> {
        match self {
            LibrarySim::Planar(s) => s.outputs(),
            LibrarySim::Spatial(s) => Ok(s.outputs()?.with_crane(s.model().params())),
        }
    }
}

/// The outputs of one variant at every output step, t = 0 included: `time` and then every
/// output of the model's table, by name.
pub struct Run {
    pub variant: Variant,
    /// The case's name, if the scenario has cases.
    pub case: Option<String>,
    pub columns: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

impl Run {
    fn new(variant: Variant, case: Option<String>, capacity: usize) -> Run {
        Run {
            variant,
            case,
            columns: std::iter::once("time")
                .chain(all_outputs().map(|o| o.name))
                .map(String::from)
                .collect(),
            rows: Vec::with_capacity(capacity),
        }
    }

    /// The values of one column.
    pub fn values<'a>(&'a self, name: &str) -> impl Iterator<Item = f64> + 'a {
        let j = self.columns.iter().position(|c| c == name);
        self.rows.iter().filter_map(move |r| j.map(|j| r[j]))
    }
}

/// What computes the scenario: the model library directly, or a packaged FMU through its C ABI.
#[derive(Clone, Debug, PartialEq)]
pub enum Engine {
    Library,
    Fmu(PathBuf),
}

impl Scenario {
    /// The number of output steps: the horizon is rounded to a whole number of them.
    pub fn steps(&self) -> Result<usize, String> {
        if !(self.horizon.is_finite() && self.horizon > 0.0) {
            return Err(format!(
                "horizon = {}: must be a finite number > 0",
                self.horizon
            ));
        }
        if !(self.output_step.is_finite() && self.output_step > 0.0) {
            return Err(format!(
                "output step = {}: must be a finite number > 0",
                self.output_step
            ));
        }
        let n = (self.horizon / self.output_step).round();
        if !(1.0..=1e8).contains(&n) {
            return Err(format!(
                "horizon / output step = {n}: must be between 1 and 1e8 output points"
            ));
        }
        Ok(n as usize)
    }

    /// The cases to run, resolved: each case's parameters and checked commands (one unnamed
    /// case on the scenario's own parameters if there are no cases).
    pub fn plans(&self) -> Result<Vec<Plan>, String> {
        let steps = self.steps()?;
        let bases = if self.cases.is_empty() {
            vec![Case {
                name: String::new(),
                parameters: Vec::new(),
                at: Vec::new(),
                energy_balance: false,
            }]
        } else {
            self.cases.clone()
        };
        bases
            .iter()
            .map(|c| {
                let named = !self.cases.is_empty();
                let context = |e: String| {
                    if named {
                        format!("case '{}': {e}", c.name)
                    } else {
                        e
                    }
                };
                let mut params = self.params;
                for (name, value) in &c.parameters {
                    params.set_text(name, value).map_err(context)?;
                }
                let mut timed: Vec<&Timed> = self.at.iter().chain(&c.at).collect();
                // Stable: at the same t, the scenario's commands, then the case's, in file order.
                timed.sort_by(|a, b| a.t.total_cmp(&b.t));
                let mut after = params;
                let commands = timed
                    .into_iter()
                    .map(|t| {
                        let cmd = self.command(&params, t, steps)?;
                        // Each value checked in turn against the domains, as the FMU does.
                        if let Target::Param(p) = cmd.target {
                            p.set_number(&mut after, cmd.value)?;
                            after
                                .validate()
                                .map_err(|e| format!("timed command at t = {} s: {e}", cmd.t))?;
                        }
                        Ok(cmd)
                    })
                    .collect::<Result<Vec<_>, String>>()
                    .map_err(context)?;
                Ok(Plan {
                    case: named.then(|| c.name.clone()),
                    params,
                    commands,
                    energy_balance: c.energy_balance,
                })
            })
            .collect()
    }

    /// Checks one timed command: a tunable parameter or an input, a value it takes, a time on
    /// the communication grid within the horizon.
    fn command(&self, params: &Params, timed: &Timed, steps: usize) -> Result<Command, String> {
        let Timed { t, name, value } = timed;
        let at = format!("timed command at t = {t} s");
        let tunables = || {
            PARAMS
                .iter()
                .filter(|p| p.tunability == Tunability::Tunable)
                .map(|p| p.name)
                .collect::<Vec<_>>()
                .join(", ")
        };
        let (target, number) = if let Some(p) = param(name) {
            if p.tunability != Tunability::Tunable {
                return Err(format!(
                    "{at}: parameter '{name}' is not tunable, it can only be set before the run \
                     ([parameters]); the tunable ones are {}",
                    tunables()
                ));
            }
            let mut q = *params;
            p.set_text(&mut q, value)
                .map_err(|e| format!("{at}: {e}"))?;
            (Target::Param(p), p.get_number(&q))
        } else if let Some(i) = INPUTS.iter().position(|n| n == name) {
            let v: f64 = value
                .trim()
                .parse()
                .ok()
                .filter(|v: &f64| v.is_finite())
                .ok_or_else(|| format!("{at}: input {name}: '{value}' is not a finite number"))?;
            (Target::Input(i), v)
        } else if Params::names().any(|n| n == name) {
            return Err(format!(
                "{at}: parameter '{name}' is not tunable, it can only be set before the run \
                 ([parameters]); the tunable ones are {}",
                tunables()
            ));
        } else {
            return Err(format!(
                "{at}: '{name}' is neither a tunable parameter ({}) nor an input ({})",
                tunables(),
                INPUTS.join(", ")
            ));
        };
        let h = self.output_step;
        let k = (t / h).round();
        if !(t.is_finite() && *t >= 0.0) || (t - k * h).abs() > 1e-9 * h {
            let below = (t / h).floor() * h;
            return Err(format!(
                "{at}: t is not on the communication grid (every output step {h} s; the nearest \
                 points are {below} s and {} s)",
                below + h
            ));
        }
        if k as usize > steps {
            return Err(format!(
                "{at}: t is after the horizon ({} s)",
                steps as f64 * h
            ));
        }
        Ok(Command {
            step: k as usize,
            t: *t,
            name: name.clone(),
            target,
            value: number,
        })
    }

    /// Validates everything before any run starts.
    pub fn check(&self) -> Result<(), String> {
        self.steps()?;
        for plan in self.plans()? {
            for &variant in &self.models {
                LibrarySim::new(Params {
                    variant,
                    ..plan.params
                })
                .map_err(|e| match &plan.case {
                    Some(c) => format!("case '{c}': {e}"),
                    None => e.to_string(),
                })?;
            }
        }
        Ok(())
    }

    /// The number of runs: every case on every model.
    pub fn run_count(&self) -> Result<usize, String> {
        Ok(self.plans()?.len() * self.models.len())
    }

    /// Runs every case on every variant on `engine`; `progress` is called after each output
    /// step. The runs come case by case, each on every model.
    pub fn run(&self, engine: &Engine, mut progress: impl FnMut()) -> Result<Vec<Run>, String> {
        self.check()?;
        let plans = self.plans()?;
        let fmu = match engine {
            Engine::Library => None,
            Engine::Fmu(path) => Some(Fmu::load(path).map_err(|e| e.to_string())?),
        };
        let mut runs = Vec::new();
        for plan in &plans {
            for &v in &self.models {
                runs.push(match &fmu {
                    None => self.run_library(plan, v, &mut progress)?,
                    Some(fmu) => self
                        .run_fmu(fmu, plan, v, &mut progress)
                        .map_err(|e| e.to_string())?,
                });
            }
        }
        Ok(runs)
    }

    fn run_library(
        &self,
        plan: &Plan,
        variant: Variant,
        progress: &mut impl FnMut(),
    ) -> Result<Run, String> {
        let steps = self.steps()?;
        let mut run = Run::new(variant, plan.case.clone(), steps + 1);
        let mut sim = LibrarySim::new(Params {
            variant,
            ..plan.params
        })
        .map_err(|e| e.to_string())?;
        let mut inputs = Inputs::default();
        let row = |o: &Outputs| {
            std::iter::once(o.time)
                .chain(all_outputs().map(|s| (s.get)(o)))
                .collect()
        };
        let fail = |e: String| match &plan.case {
            Some(c) => format!("case '{c}', {} model: {e}", variant.name()),
            None => format!("{} model: {e}", variant.name()),
        };
        let mut commands = plan.commands.iter().peekable();
        for k in 0..=steps {
            if k > 0 {
                sim.advance(self.output_step)
                    .map_err(|e| fail(e.to_string()))?;
                progress();
            }
            // One name at a time, as a master sets the FMU's variables one by one.
            while let Some(c) = commands.next_if(|c| c.step == k) {
                let applied = match c.target {
                    Target::Param(p) => {
                        let mut q = *sim.params();
                        p.set_number(&mut q, c.value)
                            .and_then(|()| q.validate().map_err(|e| e.to_string()))
                            .and_then(|()| sim.set_params(q).map_err(|e| e.to_string()))
                    }
                    Target::Input(i) => {
                        *inputs.slot(i) = c.value;
                        sim.set_inputs(inputs).map_err(|e| e.to_string())
                    }
                };
                applied.map_err(|e| fail(format!("timed command at t = {} s: {e}", c.t)))?;
            }
            run.rows
                .push(row(&sim.outputs().map_err(|e| fail(e.to_string()))?));
        }
        Ok(run)
    }

    /// The same run through the FMU: every parameter set by its FMU name, communication points
    /// t = k · output step, the timed commands set by name before the outputs of their point
    /// are read.
    fn run_fmu(
        &self,
        fmu: &Fmu,
        plan: &Plan,
        variant: Variant,
        progress: &mut impl FnMut(),
    ) -> Result<Run, HostError> {
        let steps = self.steps().map_err(|e| fmu_error(fmu, e))?;
        let p = Params {
            variant,
            ..plan.params
        };
        if p.load_inertia.is_some() {
            return Err(fmu_error(fmu, "load.I is a calculated parameter of the FMU and cannot be set; run without --fmu to override it".into()));
        }
        let instance = match &plan.case {
            Some(c) => format!("scenario-{c}-{}", variant.name()),
            None => format!("scenario-{}", variant.name()),
        };
        let mut inst = fmu.instantiate(&instance, false)?;
        // Every parameter of the table by its number (an enumeration by its code).
        for row in PARAMS {
            inst.set_by_name(row.name, row.get_number(&p))?;
        }
        inst.setup_experiment(0.0, Some(self.horizon))?;
        inst.enter_initialization_mode()?;
        inst.exit_initialization_mode()?;

        let mut run = Run::new(variant, plan.case.clone(), steps + 1);
        // Status codes are Integer outputs, everything else Real.
        let (ints, reals): (Vec<usize>, Vec<usize>) = (0..run.columns.len() - 1).partition(|&j| {
            all_outputs()
                .nth(j)
                .is_some_and(|o| matches!(o.kind, crane_model::outputs::OutputKind::Enumeration(_)))
        });
        let names = |idx: &[usize]| {
            idx.iter()
                .map(|&j| run.columns[j + 1].as_str())
                .collect::<Vec<_>>()
        };
        let real_vrs = inst.real_refs(&names(&reals))?;
        let int_vrs: Vec<u32> = names(&ints)
            .iter()
            .map(|n| fmu.variable(n).map(|v| v.0))
            .collect::<Result<_, _>>()?;
        let (mut rv, mut iv) = (vec![0.0; real_vrs.len()], vec![0; int_vrs.len()]);
        let mut commands = plan.commands.iter().peekable();
        for k in 0..=steps {
            let t = k as f64 * self.output_step;
            if k > 0 {
                inst.do_step((k - 1) as f64 * self.output_step, self.output_step)?;
                progress();
            }
            while let Some(c) = commands.next_if(|c| c.step == k) {
                inst.set_by_name(&c.name, c.value)?;
            }
            inst.get_real(&real_vrs, &mut rv)?;
            inst.get_integer(&int_vrs, &mut iv)?;
            let mut row = vec![t; run.columns.len()];
            for (&j, v) in reals.iter().zip(&rv) {
                row[j + 1] = *v;
            }
            for (&j, v) in ints.iter().zip(&iv) {
                row[j + 1] = f64::from(*v);
            }
            run.rows.push(row);
        }
        inst.terminate()?;
        Ok(run)
    }
}

fn fmu_error(fmu: &Fmu, message: String) -> HostError {
    HostError {
        fmu: fmu.name().to_string(),
        function: "scenario".into(),
        status: None,
        message,
    }
}
