//! The FMU side of the bridge: one instance per run, parameters and the airship's inputs and
//! outputs addressed by the names in the config, and the run recorded (every output of the FMU,
//! whatever it is) for CSV files and plots.

use std::path::Path;
use std::time::Instant;

use model_description::{Causality, VariableKind};

use crate::config::Config;
use crate::fmu_host::{Fmu, HostError, Instance};
use crate::sensors::AxisState;

/// Every output of the FMU at every step: `time` first.
pub struct Record {
    pub columns: Vec<String>,
    pub rows: Vec<Vec<f64>>,
    real: (Vec<usize>, Vec<u32>),
    integer: (Vec<usize>, Vec<u32>),
    boolean: (Vec<usize>, Vec<u32>),
}

impl Record {
    fn new(fmu: &Fmu) -> Record {
        let mut r = Record {
            columns: vec!["time".into()],
            rows: Vec::new(),
            real: (vec![], vec![]),
            integer: (vec![], vec![]),
            boolean: (vec![], vec![]),
        };
        for v in &fmu.description().model_variables.variables {
            if v.causality != Some(Causality::Output) {
                continue;
            }
            let column = r.columns.len();
            let list = match v.kind {
                VariableKind::Real(_) => &mut r.real,
                VariableKind::Integer(_) | VariableKind::Enumeration(_) => &mut r.integer,
                VariableKind::Boolean(_) => &mut r.boolean,
                VariableKind::String(_) => continue,
            };
            list.0.push(column);
            list.1.push(v.value_reference);
            r.columns.push(v.name.clone());
        }
        r
    }

    fn sample(&mut self, inst: &mut Instance, t: f64) -> Result<(), HostError> {
        let mut row = vec![t; self.columns.len()];
        let mut reals = vec![0.0; self.real.1.len()];
        inst.get_real(&self.real.1, &mut reals)?;
        for (&j, v) in self.real.0.iter().zip(reals) {
            row[j] = v;
        }
        let mut ints = vec![0; self.integer.1.len()];
        inst.get_integer(&self.integer.1, &mut ints)?;
        for (&j, v) in self.integer.0.iter().zip(ints) {
            row[j] = f64::from(v);
        }
        let mut bools = vec![false; self.boolean.1.len()];
        inst.get_boolean(&self.boolean.1, &mut bools)?;
        for (&j, v) in self.boolean.0.iter().zip(bools) {
            row[j] = f64::from(u8::from(v));
        }
        self.rows.push(row);
        Ok(())
    }

    /// Writes the CSV (the scenario command's format), making its folder.
    pub fn write_csv(&self, path: &Path) -> std::io::Result<()> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)?;
        }
        crate::scenario::write_table(path, &self.columns, &self.rows)
    }
}

/// A running FMU instance with the bridge's view of it.
pub struct Plant<'a> {
    inst: Instance<'a>,
    /// Value references of the thrust and gust inputs, x then y: (F_Ax, F_gust,x, F_Ay, F_gust,y).
    inputs: [u32; 4],
    /// ... and of position, velocity, acceleration, x then y.
    outputs: [u32; 6],
    /// The FMU's gravity in force (a fixed parameter: read once, after initialisation).
    gravity: f64,
    step: f64,
    steps: u64,
    record: Option<Record>,
    /// Wall time spent in the FMU.
    pub busy: std::time::Duration,
}

impl<'a> Plant<'a> {
    /// Instantiates and initialises: the config's start values, the FMU's own gust off when a
    /// weather source supplies it.
    pub fn start(
        fmu: &'a Fmu,
        config: &Config,
        step: f64,
        name: &str,
        record: bool,
    ) -> Result<Plant<'a>, HostError> {
        let map = &config.fmu;
        let mut inst = fmu.instantiate(name, false)?;
        // The FMU's gust off first, so a start value the config (or a ground station) sets
        // for it explicitly wins.
        if config.has_weather() {
            inst.set_by_name(&map.gust_off, 0.0)?;
        }
        for (variable, value) in &map.parameters {
            inst.set_by_name(variable, value.as_f64())?;
        }
        let inputs = inst.real_refs(&[&map.thrust, &map.gust, &map.thrust_y, &map.gust_y])?;
        let outputs = inst.real_refs(&[
            &map.position,
            &map.velocity,
            &map.acceleration,
            &map.position_y,
            &map.velocity_y,
            &map.acceleration_y,
        ])?;
        let gravity_ref = inst.real_refs(&[&map.gravity])?;
        inst.setup_experiment(0.0, None)?;
        inst.enter_initialization_mode()?;
        inst.exit_initialization_mode()?;
        let mut gravity = [0.0];
        inst.get_real(&gravity_ref, &mut gravity)?;
        for m in inst.take_messages() {
            log::debug!("{}: {}", m.category, m.message);
        }
        let mut plant = Plant {
            inst,
            inputs: std::array::from_fn(|k| inputs[k]),
            outputs: std::array::from_fn(|k| outputs[k]),
            gravity: gravity[0],
            step,
            steps: 0,
            record: record.then(|| Record::new(fmu)),
            busy: Default::default(),
        };
        if let Some(r) = plant.record.as_mut() {
            r.sample(&mut plant.inst, 0.0)?;
        }
        Ok(plant)
    }

    /// Simulated time, s (k · step: no accumulated rounding).
    pub fn time(&self) -> f64 {
        self.steps as f64 * self.step
    }

    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The airship's position, velocity and acceleration now, under the FMU's gravity.
    pub fn state(&mut self) -> Result<AxisState, HostError> {
        let start = Instant::now();
        let mut v = [0.0; 6];
        self.inst.get_real(&self.outputs, &mut v)?;
        self.busy += start.elapsed();
        Ok(AxisState {
            x: v[0],
            v: v[1],
            a: v[2],
            y: v[3],
            vy: v[4],
            ay: v[5],
            g: self.gravity,
        })
    }

    /// The FMU's modelDescription.xml.
    pub fn description(&self) -> &model_description::ModelDescription {
        self.inst.fmu().description()
    }

    /// Sets a (tunable) variable between steps.
    pub fn set_by_name(&mut self, name: &str, value: f64) -> Result<(), HostError> {
        self.inst.set_by_name(name, value)
    }

    pub fn get_by_name(&mut self, name: &str) -> Result<f64, HostError> {
        self.inst.get_by_name(name)
    }

    pub fn real_refs(&self, names: &[&str]) -> Result<Vec<u32>, HostError> {
        self.inst.real_refs(names)
    }

    pub fn integer_ref(&self, name: &str) -> Result<u32, HostError> {
        self.inst.integer_ref(name)
    }

    /// Reads Real variables by value reference.
    pub fn get_reals(&mut self, refs: &[u32], out: &mut [f64]) -> Result<(), HostError> {
        let start = Instant::now();
        let r = self.inst.get_real(refs, out);
        self.busy += start.elapsed();
        r
    }

    pub fn get_integer(&mut self, vr: u32) -> Result<i32, HostError> {
        let mut v = [0];
        self.inst.get_integer(&[vr], &mut v)?;
        Ok(v[0])
    }

    /// One communication step with these inputs, (x, y) each, held over it.
    pub fn step(&mut self, thrust: [f64; 2], gust: [f64; 2]) -> Result<(), HostError> {
        let start = Instant::now();
        self.inst
            .set_real(&self.inputs, &[thrust[0], gust[0], thrust[1], gust[1]])?;
        self.inst.do_step(self.time(), self.step)?;
        self.steps += 1;
        let t = self.time();
        if let Some(r) = self.record.as_mut() {
            r.sample(&mut self.inst, t)?;
        }
        self.busy += start.elapsed();
        Ok(())
    }

    /// Terminates the instance (freed on drop) and hands over the record.
    pub fn finish(mut self) -> Result<Option<Record>, HostError> {
        self.inst.terminate()?;
        Ok(self.record.take())
    }
}
