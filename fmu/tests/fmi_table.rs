//! The FMU's variable table and the description generated from it.

use crane_fmu::Crane;
use fmi2::description::{model_description, model_guid};
use fmi2::variables::guid;
use fmi2::{FmuModel, Value, Variable};
use model_description::{Causality, ModelDescription, VariableKind};

#[test]
fn the_generated_description_reads_back_equal() {
    let md = model_description::<Crane>().unwrap();
    let xml = md.to_xml().unwrap();
    assert_eq!(ModelDescription::from_xml(&xml).unwrap(), md);
    assert_eq!(md.guid, model_guid::<Crane>());
    // Value references are unique per base type, and every start value lies within its bounds.
    let table = Crane::table();
    for (i, v) in table.iter().enumerate() {
        assert!(
            table[..i]
                .iter()
                .all(|w| w.value_reference != v.value_reference),
            "{}",
            v.name
        );
    }
    for v in &md.model_variables.variables {
        if let VariableKind::Real(r) = &v.kind {
            if let Some(s) = r.start {
                assert!(
                    r.min.is_none_or(|m| s >= m) && r.max.is_none_or(|m| s <= m),
                    "{}",
                    v.name
                );
            }
        }
    }
}

#[test]
fn the_guid_changes_exactly_when_the_interface_does() {
    let row = |name: &'static str, vr: u32, causality: Causality| Variable::<()> {
        name,
        value_reference: vr,
        description: "d",
        causality,
        variability: model_description::Variability::Continuous,
        initial: None,
        depends_on: &[],
        value: Value::Real {
            unit: "m",
            min: None,
            max: None,
            get: Box::new(|_| 0.0),
            set: None,
        },
    };
    let base = guid("M", "1", &[row("a", 0, Causality::Output)]);
    assert_eq!(base, guid("M", "1", &[row("a", 0, Causality::Output)]));
    assert_ne!(base, guid("M", "1", &[row("b", 0, Causality::Output)]));
    assert_ne!(base, guid("M", "1", &[row("a", 1, Causality::Output)]));
    assert_ne!(base, guid("M", "1", &[row("a", 0, Causality::Local)]));
    assert_ne!(base, guid("M", "2", &[row("a", 0, Causality::Output)]));
    assert!(
        base.starts_with('{') && base.ends_with('}') && base.len() == 38,
        "{base}"
    );
}

/// The declared direct dependencies are the true ones: perturbing each input changes, at the
/// same instant, exactly the outputs that list it.
#[test]
fn declared_feedthrough_matches_a_numerical_probe() {
    use crane_model::outputs::{OutputKind, INPUTS};
    use crane_model::spatial::{self, SpatialSimulation};
    use crane_model::{all_outputs, Inputs, Outputs, Params, Simulation};
    let md = model_description::<Crane>().unwrap();
    let mut p = Params::default();
    p.control.airship_internal = false;
    p.control.crane_internal = false;
    // Hoisting at 0.3 m/s, so that the drive's outputs (power: F_l l̇) respond to the forces.
    p.hoist.internal = false;
    let rate = Inputs {
        hoist_rate: 0.3,
        ..Inputs::default()
    };
    let mut sim = Simulation::new(p).unwrap();
    sim.set_inputs(rate).unwrap();
    sim.advance(25.0).unwrap();
    // motion = spatial, forces external, into a 40° gust's response: every y term non-zero.
    let mut q = spatial::defaults();
    q.control = p.control;
    q.spatial.gust_direction = 40f64.to_radians();
    let mut sp = SpatialSimulation::new(q).unwrap();
    sp.advance(25.0).unwrap();
    let perturbed = |k: usize| {
        let mut i = rate;
        match k {
            0 => i.fa = 10.0,
            1 => i.fc = 10.0,
            2 => i.fgust = 10.0,
            // A new rate starts a ramp at once: l̈ jumps.
            3 => i.hoist_rate = 0.1,
            4 => i.fa_y = 10.0,
            5 => i.fc_y = 10.0,
            _ => i.fgust_y = 10.0,
        }
        i
    };
    let outputs = |k: Option<usize>| -> [Outputs; 2] {
        let i = k.map_or(rate, perturbed);
        let (mut a, mut b) = (sim.clone(), sp.clone());
        a.set_inputs(i).unwrap();
        b.set_inputs(i.spatial()).unwrap();
        [a.outputs().unwrap(), b.outputs().unwrap().with_crane(&q)]
    };
    let base = outputs(None);
    for (k, input) in INPUTS.iter().enumerate() {
        let o = outputs(Some(k));
        let (input_index, _) = md.variable(input).unwrap();
        for spec in all_outputs() {
            // In either motion (one description serves both); bits, so that what a motion
            // does not compute (NaN) is unchanged.
            let changed =
                (0..2).any(|m| (spec.get)(&o[m]).to_bits() != (spec.get)(&base[m]).to_bits());
            let (index, _) = md.variable(spec.name).unwrap();
            let unknown = md
                .model_structure
                .outputs
                .as_ref()
                .unwrap()
                .unknowns
                .iter()
                .find(|u| u.index == index)
                .unwrap();
            let declared = unknown
                .dependencies
                .as_ref()
                .unwrap()
                .contains(&input_index);
            if matches!(spec.kind, OutputKind::Enumeration(_)) {
                // A status code need not change for a small perturbation.
                assert!(declared || !changed, "{} on {input}", spec.name);
            } else {
                assert_eq!(changed, declared, "{} on {input}", spec.name);
            }
        }
    }
}

/// Value references are a contract with every saved master configuration: each variable keeps
/// its number and base type. `fmu/value_references.txt` is the register (one `vr type name`
/// line per variable) the table takes its numbers from; a new variable is appended there with a
/// new number, and a registered one may never go.
#[test]
fn value_references_are_those_registered() {
    let register = include_str!("../value_references.txt");
    let registered: Vec<(u32, &str, &str)> = register
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let mut f = l.split_whitespace();
            let vr = f.next().unwrap().parse().unwrap();
            (vr, f.next().unwrap(), f.next().unwrap())
        })
        .collect();
    // Lines of type Float64 are the FMI 3.0 description's own variables (the independent
    // `time`), not rows of the table: their numbers are taken all the same.
    let (fmi3_only, registered): (Vec<_>, Vec<_>) =
        registered.into_iter().partition(|r| r.1 == "Float64");
    let table = Crane::table();
    for r in &fmi3_only {
        assert!(
            table
                .iter()
                .all(|v| v.name != r.2 && v.value_reference != r.0),
            "{}: an FMI 3-only register line must not name or number a table row",
            r.2
        );
    }
    for v in table {
        let row = registered.iter().find(|r| r.2 == v.name);
        assert_eq!(
            row.map(|r| (r.0, r.1)),
            Some((v.value_reference, v.value.type_name())),
            "{}: register fmu/value_references.txt",
            v.name
        );
    }
    assert_eq!(
        registered.len(),
        table.len(),
        "a registered variable is gone"
    );
}

/// The knowns of Initialization Mode a probe perturbs, with the way to perturb each.
mod init_probe {
    use crane_fmu::Crane;
    use fmi2::description::model_guid;
    use fmi2::instance::Instance;
    use fmi2::variables::BaseType;
    use fmi2::{FmuModel, Value};

    /// An instance in Initialization Mode (after fmi2SetupExperiment and
    /// fmi2EnterInitializationMode), with `settings` applied.
    pub fn instance(settings: &[(&str, f64)]) -> Box<Instance<Crane>> {
        let mut inst =
            Instance::<Crane>::new("probe", &model_guid::<Crane>(), None, None, false).unwrap();
        inst.setup_experiment(None, 0.0, None).unwrap();
        inst.enter_initialization().unwrap();
        for (name, value) in settings {
            assert!(set(&mut inst, name, *value), "{name} = {value}");
        }
        inst
    }

    fn row(name: &str) -> &'static fmi2::Variable<Crane> {
        Crane::table().iter().find(|v| v.name == name).unwrap()
    }

    /// fmi2Set* of one variable, a Real, Integer or Boolean written as f64; whether it was
    /// accepted.
    pub fn set(inst: &mut Instance<Crane>, name: &str, x: f64) -> bool {
        let v = row(name);
        let vr = [v.value_reference];
        match &v.value {
            Value::Real { .. } => inst.set(BaseType::Real, &vr, &[x], |v, m, x| match v {
                Value::Real { set, .. } => set.as_ref().map(|s| s(m, x)),
                _ => None,
            }),
            Value::Integer { .. } | Value::Enumeration { .. } => {
                inst.set(BaseType::Integer, &vr, &[x as i32], |v, m, x| match v {
                    Value::Integer { set, .. } | Value::Enumeration { set, .. } => {
                        set.as_ref().map(|s| s(m, x))
                    }
                    _ => None,
                })
            }
            Value::Boolean { .. } => {
                inst.set(BaseType::Boolean, &vr, &[x != 0.0], |v, m, x| match v {
                    Value::Boolean { set, .. } => set.as_ref().map(|s| s(m, x)),
                    _ => None,
                })
            }
        }
        .is_ok()
    }

    /// fmi2Get* of one variable as f64, or None if it cannot be computed.
    pub fn get(inst: &mut Instance<Crane>, name: &str) -> Option<f64> {
        let v = row(name);
        let vr = [v.value_reference];
        let mut real = [0.0];
        let mut int = [0];
        let mut boolean = [false];
        match &v.value {
            Value::Real { .. } => inst
                .get(BaseType::Real, &vr, &mut real, |v, m| match v {
                    Value::Real { get, .. } => get(m),
                    _ => unreachable!(),
                })
                .ok()
                .map(|_| real[0]),
            Value::Integer { .. } | Value::Enumeration { .. } => inst
                .get(BaseType::Integer, &vr, &mut int, |v, m| match v {
                    Value::Integer { get, .. } | Value::Enumeration { get, .. } => get(m),
                    _ => unreachable!(),
                })
                .ok()
                .map(|_| f64::from(int[0])),
            Value::Boolean { .. } => inst
                .get(BaseType::Boolean, &vr, &mut boolean, |v, m| match v {
                    Value::Boolean { get, .. } => get(m),
                    _ => unreachable!(),
                })
                .ok()
                .map(|_| f64::from(u8::from(boolean[0]))),
        }
    }

    /// Values to try for a known: a small change first, then others, for domains that refuse
    /// some (a sign is ±1, a tolerance has a range, an enumeration has items).
    pub fn perturbations(name: &str, x: f64) -> Vec<f64> {
        match &row(name).value {
            Value::Real { .. } => vec![x * 1.01, x * 0.99, x + 0.01, x - 0.01, -x],
            // -x: the sign (an Integer in [-1, 1] without 0).
            Value::Integer { .. } => vec![x + 1.0, x - 1.0, -x],
            Value::Enumeration { .. } => (1..=4).map(f64::from).collect(),
            Value::Boolean { .. } => vec![1.0 - x],
        }
        .into_iter()
        .filter(|y| *y != x)
        .collect()
    }
}

/// The declared InitialUnknowns dependencies are true in Initialization Mode: perturbing each
/// input and each exact parameter after fmi2EnterInitializationMode changes only unknowns that
/// list it, and an unknown lists exactly the inputs whose perturbation changes it. Probed with
/// the forces external (each input then acts) and internal (the PD gains then act), from a
/// swinging, deformed start so that no output sits at a symmetric rest.
#[test]
fn initial_unknowns_dependencies_match_a_numerical_probe() {
    use init_probe::{get, instance, perturbations, set};
    use model_description::Initial;
    let md = model_description::<Crane>().unwrap();
    let table = Crane::table();
    let unknowns = &md
        .model_structure
        .initial_unknowns
        .as_ref()
        .unwrap()
        .unknowns;
    // Every output and calculated parameter is listed, each with its dependencies' kinds.
    let listed: Vec<&str> = unknowns
        .iter()
        .map(|u| table[u.index as usize - 1].name)
        .collect();
    let expected: Vec<&str> = table
        .iter()
        .filter(|v| {
            matches!(
                v.causality,
                Causality::Output | Causality::CalculatedParameter
            )
        })
        .map(|v| v.name)
        .collect();
    assert_eq!(listed, expected);
    let is_known = |v: &fmi2::Variable<Crane>| {
        v.causality == Causality::Input
            || (v.causality == Causality::Parameter && v.initial == Some(Initial::Exact))
    };
    for u in unknowns {
        let deps = u.dependencies.as_ref().expect("dependencies listed");
        let kinds = u.dependencies_kind.as_deref().unwrap_or("");
        assert_eq!(kinds.split_whitespace().count(), deps.len());
        assert!(kinds.split_whitespace().all(|k| k == "dependent"));
        for d in deps {
            assert!(is_known(&table[*d as usize - 1]), "{d} is not a known");
        }
    }
    let declared = |unknown: usize, known: usize| {
        unknowns[unknown]
            .dependencies
            .as_ref()
            .unwrap()
            .contains(&(known as u32 + 1))
    };

    // Every state component off its set point, so that each gain acts; the full model, so that
    // motion = spatial is a perturbation the model accepts.
    let swinging = [
        ("model", 2.0),
        ("init.xA", 0.3),
        ("init.xC", 0.2),
        ("init.theta", 0.05),
        ("init.delta", 1e-4),
        ("init.vA", 0.2),
        ("init.vC", -0.1),
        ("init.omega", 0.1),
        ("init.deltaDot", 1e-4),
        ("in.FA", 3.0),
        ("in.FC", -2.0),
        ("in.Fgust", 1.0),
    ];
    let with = |extra: &[(&'static str, f64)]| -> Vec<(&'static str, f64)> {
        swinging.iter().chain(extra).copied().collect()
    };
    // The hoist follows in.hoistRate (0: at rest until perturbed) with the external forces,
    // and starts towards 20 m at t = 0 with the internal ones (so that its parameters act).
    let external = with(&[
        ("ctrl.airshipInternal", 0.0),
        ("ctrl.craneInternal", 0.0),
        ("hoist.internal", 0.0),
    ]);
    // The closed form is the method that uses cdpm.tMax away from the limits.
    let internal = with(&[("cdpm.method", 1.0), ("hoist.target", 20.0)]);
    // The MPC: its first move depends on every weight and setting but the period, and on the
    // grid of lengths its model is taken from (hoist.lMin).
    let predictive = with(&[("ctrl.law", 4.0)]);
    // motion = spatial (the full model), out of the plane too, with the forces external (the
    // y inputs then act) and internal (the y set points then act).
    let lateral = [
        ("model", 2.0),
        ("motion", 2.0),
        ("init.yA", -0.2),
        ("init.yC", 0.1),
        ("init.phi", 0.03),
        ("init.delta2", -1e-4),
        ("init.vyA", 0.1),
        ("init.vyC", 0.05),
        ("init.phiDot", -0.05),
        ("init.delta2Dot", 2e-4),
        ("in.FAy", -2.0),
        ("in.FCy", 1.5),
        ("in.FgustY", 0.5),
    ];
    let spatial_external = with(
        &[
            &lateral[..],
            &[("ctrl.airshipInternal", 0.0), ("ctrl.craneInternal", 0.0)],
        ]
        .concat(),
    );
    let spatial_internal = with(&[&lateral[..], &[("cdpm.method", 1.0)]].concat());
    let mut moved_something = std::collections::BTreeSet::new();
    // Whether an input moved a Real unknown in a case where the inputs act, over both motions:
    // one model description serves both, so what it declares is the union.
    let mut input_moved = std::collections::BTreeMap::new();
    for (settings, inputs_act) in [
        (&external, true),
        (&internal, false),
        (&predictive, false),
        (&spatial_external, true),
        (&spatial_internal, false),
    ] {
        let mut base = instance(settings);
        let read = |inst: &mut Box<fmi2::instance::Instance<Crane>>| -> Option<Vec<f64>> {
            unknowns
                .iter()
                .map(|u| get(inst, table[u.index as usize - 1].name))
                .collect()
        };
        let before = read(&mut base).expect("the base point has outputs");
        for (k, known) in table.iter().enumerate().filter(|(_, v)| is_known(v)) {
            let x = get(&mut base, known.name).unwrap();
            // The first perturbation the domain accepts and the model can compute outputs for.
            let after = perturbations(known.name, x).into_iter().find_map(|y| {
                let mut inst = instance(settings);
                (set(&mut inst, known.name, y)).then(|| read(&mut inst))?
            });
            let Some(after) = after else {
                // The spatial model refuses the hoist, the sampled laws and the reduced models:
                // motion = spatial is not a perturbation of the planar cases that use them, nor
                // are those settings perturbations of the spatial cases.
                let spatial_case = settings.contains(&("motion", 2.0));
                if known.name == "motion" || spatial_case {
                    continue;
                }
                panic!("no perturbation of {} = {x} was accepted", known.name)
            };
            for (u, (b, a)) in before.iter().zip(&after).enumerate() {
                let name = table[unknowns[u].index as usize - 1].name;
                // Bits, so that an output the model does not compute (NaN) is unchanged.
                let changed = a.to_bits() != b.to_bits();
                if changed {
                    moved_something.insert(known.name);
                    assert!(
                        declared(u, k),
                        "{name} changed with {} undeclared",
                        known.name
                    );
                }
                let integer = !matches!(
                    table[unknowns[u].index as usize - 1].value,
                    Value::Real { .. }
                );
                // The drive starts from rest: at the first instant l̇ = 0, so its power
                // F_l l̇ is 0 whatever the forces (it feeds through once l̇ ≠ 0: the probe
                // of the steps above).
                let power_at_rest = name == "hoist.power";
                if known.causality == Causality::Input && inputs_act && !integer && !power_at_rest {
                    *input_moved.entry((u, k)).or_insert(false) |= changed;
                }
            }
        }
    }
    // A status code need not change for a small perturbation; a Real must change exactly when
    // it feeds through (in one motion or the other).
    for (&(u, k), &moved) in &input_moved {
        let name = table[unknowns[u].index as usize - 1].name;
        assert_eq!(moved, declared(u, k), "{name} on {}", table[k].name);
    }
    // The probe is not vacuous: every known moved some unknown, except the solver's settings,
    // which act only once a step is taken, the hoist's speed limit and cruise speed, which shape
    // its profile after the first instant (where it starts at rest and accelerates at hoist.aMax
    // whatever they are; the MPC's case, at rest, shows that hoist.target acts), and the control
    // period, which says when the second sample is taken; and the run statistics' band, which
    // only places the settling time once θ has left it.
    let still: Vec<&str> = table
        .iter()
        .filter(|v| is_known(v) && !moved_something.contains(v.name))
        .map(|v| v.name)
        .collect();
    assert_eq!(
        still,
        [
            "solver.tolerance",
            "solver.maxStep",
            "solver.maxSteps",
            "hoist.vMax",
            "hoist.speed",
            "ctrl.period",
            "stats.band",
            "spatial.step"
        ]
    );
}
