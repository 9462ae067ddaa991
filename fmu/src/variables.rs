//! The FMU's variable table, built from the model's own tables (parameters, outputs), so that
//! names, units, descriptions and defaults exist once, in the model library.

use handles::unload::Resident;

use model_description::{Causality, Initial, Variability};

use super::Crane;
use crane_model::outputs::{OutputKind, INPUTS};
use crane_model::params::{Kind, Param, Tunability, LOAD_INERTIA, LOAD_INERTIA_DESCRIPTION};
use crane_model::{all_outputs, PARAMS};
use fmi2::{Value, Variable};

/// The table, built on first use and shared, immutable, by every instance. It holds boxed
/// closures, so it cannot be a compile-time constant: it is a [`Resident`], freed when the
/// library is unloaded with no instance alive (crate::unload; docs/reliability.md, Memory).
pub(crate) static TABLE: Resident<Vec<Variable<Crane>>> = Resident::new(build);

/// The table (see [`TABLE`]). The reference is valid while an instance exists, or for good in
/// a process that never unloads the library (tests, the packager).
pub fn table() -> &'static [Variable<Crane>] {
    TABLE.get()
}

fn variability(t: Tunability) -> Variability {
    match t {
        Tunability::Fixed => Variability::Fixed,
        Tunability::Tunable => Variability::Tunable,
    }
}

/// A row of the model's parameter table as an FMU parameter: its kind decides the FMI type;
/// every change goes through `Crane::change`, which validates the whole set.
fn parameter(row: &'static Param) -> Variable<Crane> {
    let t = row.tunability;
    let value = match &row.kind {
        Kind::Real(r) => {
            let (min, max) = r.domain.bounds();
            Value::Real {
                unit: row.unit,
                min,
                max,
                get: Box::new(move |m: &Crane| (r.get)(&m.params)),
                set: Some(Box::new(move |m: &mut Crane, v| {
                    m.change(|p| (r.set)(p, v), t)
                })),
            }
        }
        Kind::Integer(i) => Value::Integer {
            min: i32::try_from(i.min).ok(),
            max: i32::try_from(i.max).ok(),
            get: Box::new(move |m: &Crane| i32::try_from((i.get)(&m.params)).unwrap_or(i32::MAX)),
            set: Some(Box::new(move |m: &mut Crane, v| {
                m.change(|p| (i.set)(p, i64::from(v)), t)
            })),
        },
        Kind::Boolean(b) => Value::Boolean {
            get: Box::new(move |m: &Crane| (b.get)(&m.params)),
            set: Some(Box::new(move |m: &mut Crane, v| {
                m.change(|p| (b.set)(p, v), t)
            })),
        },
        Kind::Enumeration(e) => Value::Enumeration {
            type_name: e.info.type_name,
            get: Box::new(move |m: &Crane| (e.get)(&m.params)),
            set: Some(Box::new(move |m: &mut Crane, code| {
                let mut q = m.params;
                (e.set)(&mut q, code)?;
                m.change(|p| *p = q, t)
            })),
        },
    };
    Variable {
        name: row.name,
        value_reference: 0,
        description: row.description,
        causality: Causality::Parameter,
        variability: variability(t),
        initial: Some(Initial::Exact),
        depends_on: &[],
        value,
    }
}

fn build() -> Vec<Variable<Crane>> {
    let mut t: Vec<Variable<Crane>> = PARAMS.iter().map(parameter).collect();
    t.push(Variable {
        name: LOAD_INERTIA,
        value_reference: 0,
        description: LOAD_INERTIA_DESCRIPTION,
        causality: Causality::CalculatedParameter,
        variability: Variability::Fixed,
        initial: Some(Initial::Calculated),
        depends_on: &["load.m", "load.r"],
        value: Value::Real {
            unit: "kg.m2",
            min: None,
            max: None,
            get: Box::new(|m| m.params.load_inertia()),
            set: None,
        },
    });
    // The inputs, in the order of the model's INPUTS (Inputs::slot): unit and description.
    let inputs: [(&str, &str); INPUTS.len()] = [
        (
            "N",
            "External thruster force F_A, used when ctrl.airshipInternal = false",
        ),
        (
            "N",
            "External crane force F_C, used when ctrl.craneInternal = false",
        ),
        (
            "N",
            "External gust force, always added to the Ricker wavelet",
        ),
        (
            "m/s",
            "Hoisting rate the hoist follows when hoist.internal = false (positive: paying out)",
        ),
        (
            "N",
            "External thruster force y, used when ctrl.airshipInternal = false (motion = spatial)",
        ),
        (
            "N",
            "External crane force y, used when ctrl.craneInternal = false (motion = spatial)",
        ),
        (
            "N",
            "External gust force y, always added to the wavelet's (motion = spatial)",
        ),
    ];
    for (k, (name, (unit, description))) in INPUTS.into_iter().zip(inputs).enumerate() {
        t.push(Variable {
            name,
            value_reference: 0,
            description,
            causality: Causality::Input,
            variability: Variability::Continuous,
            initial: None,
            depends_on: &[],
            value: Value::Real {
                unit,
                min: None,
                max: None,
                // The slot of a copy: reading needs no mutable access to the instance.
                get: Box::new(move |m| {
                    let mut i = m.inputs;
                    *i.slot(k)
                }),
                set: Some(Box::new(move |m, v| m.set_input(|i| *i.slot(k) = v))),
            },
        });
    }
    for o in all_outputs() {
        let (variability, value) = if let OutputKind::Enumeration(e) = o.kind {
            let get = move |m: &Crane| (o.get)(&m.out()) as i32;
            (
                Variability::Discrete,
                Value::Enumeration {
                    type_name: e.type_name,
                    get: Box::new(get),
                    set: None,
                },
            )
        } else {
            let get = move |m: &Crane| (o.get)(&m.out());
            (
                Variability::Continuous,
                Value::Real {
                    unit: o.unit,
                    min: None,
                    max: None,
                    get: Box::new(get),
                    set: None,
                },
            )
        };
        t.push(Variable {
            name: o.name,
            value_reference: 0,
            description: o.description,
            causality: Causality::Output,
            variability,
            initial: Some(Initial::Calculated),
            depends_on: o.feedthrough,
            value,
        });
    }
    number(&mut t);
    t
}

/// Value references from the register (fmu/value_references.txt), so that a variable keeps its
/// number whatever is added around it. A variable missing there gets a number after every
/// registered one (fmu/tests/fmi_table.rs refuses that: it must be registered).
fn number(t: &mut [Variable<Crane>]) {
    let register: Vec<(u32, &str)> = include_str!("../value_references.txt")
        .lines()
        .filter(|l| !l.starts_with('#'))
        .filter_map(|l| {
            let mut f = l.split_whitespace();
            let vr = f.next()?.parse().ok()?;
            Some((vr, f.nth(1)?))
        })
        .collect();
    let mut next = register.iter().map(|r| r.0 + 1).max().unwrap_or(0);
    for v in t {
        v.value_reference = match register.iter().find(|r| r.1 == v.name) {
            Some(r) => r.0,
            None => {
                next += 1;
                next - 1
            }
        };
    }
}
