//! The crane's MAVLink parameters: the mapping table from MAVLink names (at most 16
//! characters, all MAV_PARAM_TYPE_REAL32) to the FMU's tunable parameters and the bridge's own
//! settings, with the range each may take. What the FMU declares of a variable comes from its
//! modelDescription.xml: the unit, whether it takes only whole numbers (Integer, Enumeration),
//! its min/max, an Enumeration's codes; the MAVLink names and the tuning ranges are the
//! bridge's. docs/gcs.md repeats this table (a test keeps the two equal). Switches (the
//! stabiliser) are commands, not parameters.

use std::collections::BTreeSet;
use std::path::Path;

use model_description::{ModelDescription, SimpleTypeKind, VariableKind};

use crate::config::Config;
/// What a parameter sets.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Target {
    /// A tunable parameter of the FMU, by name: set between steps of a running instance.
    Fmu(&'static str),
    /// A field of the bridge's configuration.
    Bridge(Field),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Field {
    /// `thrust.channels[k].newtons`.
    ChannelNewtons(usize),
    PwmCentre,
    PwmMax,
    StaleAfter,
    AirDensity,
    DragCoefficient,
    ReferenceArea,
}

impl Target {
    /// What the parameter sets, as docs/gcs.md names it.
    pub fn describe(self) -> String {
        match self {
            Target::Fmu(var) => format!("FMU `{var}`"),
            Target::Bridge(f) => format!("bridge `{}`", f.config_name()),
        }
    }
}

impl Field {
    /// The config field, as bridge.toml names it.
    pub fn config_name(self) -> String {
        match self {
            Field::ChannelNewtons(k) => format!("thrust.channels[{k}].newtons"),
            Field::PwmCentre => "thrust.pwm_centre".into(),
            Field::PwmMax => "thrust.pwm_max".into(),
            Field::StaleAfter => "thrust.stale_after".into(),
            Field::AirDensity => "weather.air_density".into(),
            Field::DragCoefficient => "weather.drag_coefficient".into(),
            Field::ReferenceArea => "weather.reference_area".into(),
        }
    }

    pub fn get(self, c: &Config) -> f64 {
        match self {
            Field::ChannelNewtons(k) => c.thrust.channels[k].newtons,
            Field::PwmCentre => c.thrust.pwm_centre,
            Field::PwmMax => c.thrust.pwm_max,
            Field::StaleAfter => c.thrust.stale_after,
            Field::AirDensity => c.weather.air_density,
            Field::DragCoefficient => c.weather.drag_coefficient,
            Field::ReferenceArea => c.weather.reference_area,
        }
    }

    pub fn set(self, c: &mut Config, v: f64) {
        match self {
            Field::ChannelNewtons(k) => c.thrust.channels[k].newtons = v,
            Field::PwmCentre => c.thrust.pwm_centre = v,
            Field::PwmMax => c.thrust.pwm_max = v,
            Field::StaleAfter => c.thrust.stale_after = v,
            Field::AirDensity => c.weather.air_density = v,
            Field::DragCoefficient => c.weather.drag_coefficient = v,
            Field::ReferenceArea => c.weather.reference_area = v,
        }
    }
}

/// One MAVLink parameter.
#[derive(Clone, Debug, PartialEq)]
pub struct Param {
    pub name: String,
    pub target: Target,
    pub min: f64,
    pub max: f64,
    /// Only whole numbers (an Integer or Enumeration of the FMU).
    pub whole: bool,
    /// An Enumeration's codes, in the FMU's order (empty for other parameters): a value must be
    /// one of them.
    pub codes: Vec<i32>,
    /// The FMU variable's unit (empty where it declares none, as for an Enumeration), or the
    /// bridge field's.
    pub unit: String,
}

impl Param {
    /// The value in force before any change: the model's default of an FMU parameter (`None`
    /// for a variable the model library does not know), the configuration's for a bridge field.
    pub fn default_value(&self, config: &Config) -> Option<f64> {
        match self.target {
            Target::Fmu(var) => crane_model::params::param(var)
                .map(|r| r.get_number(&crane_model::Params::default())),
            Target::Bridge(f) => Some(f.get(config)),
        }
    }
}

/// A row of the FMU's: a MAVLink name for a variable, and the range the bridge lets a ground
/// station tune it in, met with the variable's declared min/max; `None`: the variable's own
/// domain, which must be bounded (an Enumeration's codes).
struct FmuRow {
    name: &'static str,
    variable: &'static str,
    tuning: Option<(f64, f64)>,
}

const fn row(name: &'static str, variable: &'static str, tuning: Option<(f64, f64)>) -> FmuRow {
    FmuRow {
        name,
        variable,
        tuning,
    }
}

/// The crane's gains are non-negative (a negative gain feeds the swing); the airship's own gains
/// (`ctrl.kpA`, ...) are left out: in the bridge the autopilot flies the airship.
const FMU_ROWS: [FmuRow; 22] = [
    row("CTRL_KP_THETA", "ctrl.kpTheta", Some((0.0, 2000.0))),
    row("CTRL_KV_THETA", "ctrl.kvTheta", Some((0.0, 1500.0))),
    row("CTRL_KP_DELTA", "ctrl.kpDelta", Some((0.0, 2000.0))),
    row("CTRL_KV_DELTA", "ctrl.kvDelta", Some((0.0, 1500.0))),
    row("CTRL_KP_XC", "ctrl.kpC", Some((0.0, 1000.0))),
    row("CTRL_KV_XC", "ctrl.kvC", Some((0.0, 1000.0))),
    row("CTRL_XC_SP", "ctrl.xCd", Some((-1.0, 1.0))),
    row("GUST_AMP", "gust.A", Some((-2000.0, 2000.0))),
    row("GUST_FREQ", "gust.f", Some((0.005, 1.0))),
    row("GUST_T0", "gust.t0", Some((0.0, 10000.0))),
    row("CDPM_METHOD", "cdpm.method", None),
    // The stabiliser (the crane's force law) on or off: 1 or 0.
    row("CTRL_CRANE_ON", super::STABILISER, None),
    // Which law makes F_C (the codes of ControlLaw), the limits every law keeps, and the
    // LQR/MPC weights of the swing, the stroke and the force (docs/control.md).
    row("CTRL_LAW", "ctrl.law", None),
    row("CTRL_XC_MAX", "ctrl.xcMax", Some((0.1, 6.0))),
    row("CTRL_FC_MAX", "ctrl.fcMax", Some((10.0, 2000.0))),
    row("CTRL_Q_THETA", "ctrl.qTheta", Some((0.0, 1e6))),
    row("CTRL_Q_OMEGA", "ctrl.qOmega", Some((0.0, 1e6))),
    row("CTRL_Q_XC", "ctrl.qXC", Some((0.0, 1e4))),
    row("CTRL_Q_VC", "ctrl.qVC", Some((0.0, 1e4))),
    row("CTRL_R", "ctrl.r", Some((1e-9, 1.0))),
    // motion = spatial: the gust's direction (a little over a turn either way) and the cuboid's
    // set point across the axis.
    row("GUST_DIR", "gust.direction", Some((-7.0, 7.0))),
    row("CTRL_YC_SP", "ctrl.yCd", Some((-1.0, 1.0))),
];

/// The bridge's rows after the per-channel thrust map.
const BRIDGE_PARAMS: [(&str, Field, f64, f64, &str); 6] = [
    ("THR_PWM_MID", Field::PwmCentre, 500.0, 3000.0, "us"),
    ("THR_PWM_MAX", Field::PwmMax, 500.0, 3000.0, "us"),
    ("THR_STALE_S", Field::StaleAfter, 0.01, 10.0, "s"),
    ("WX_RHO", Field::AirDensity, 0.3, 2.0, "kg/m3"),
    ("WX_CD", Field::DragCoefficient, 0.01, 2.0, "1"),
    ("WX_AREA", Field::ReferenceArea, 1.0, 500.0, "m2"),
];

/// Every parameter, in `param_index` order: the FMU's (as `fmu` describes its variables), the
/// thrust map's `THR_CH<k>_N` (one per configured channel, 0…5000 N), then the bridge's. An
/// FMU without one of the variables, or whose declared range misses the tuning range, is
/// refused by name.
pub fn table(config: &Config, fmu: &ModelDescription) -> Result<Vec<Param>, String> {
    let mut t = FMU_ROWS
        .iter()
        .map(|r| fmu_param(fmu, r.name, r.variable, r.tuning))
        .collect::<Result<Vec<_>, _>>()?;
    for k in 0..config.thrust.channels.len() {
        t.push(Param {
            name: format!("THR_CH{}_N", k + 1),
            target: Target::Bridge(Field::ChannelNewtons(k)),
            min: 0.0,
            max: 5000.0,
            whole: false,
            codes: Vec::new(),
            unit: "N".into(),
        });
    }
    t.extend(
        BRIDGE_PARAMS
            .iter()
            .map(|&(name, f, min, max, unit)| Param {
                name: name.into(),
                target: Target::Bridge(f),
                min,
                max,
                whole: false,
                codes: Vec::new(),
                unit: unit.into(),
            }),
    );
    Ok(t)
}

/// A row of the FMU's from its variable's declaration.
fn fmu_param(
    fmu: &ModelDescription,
    name: &str,
    var: &'static str,
    tuning: Option<(f64, f64)>,
) -> Result<Param, String> {
    let (_, v) = fmu
        .variable(var)
        .ok_or_else(|| format!("{name}: the FMU has no variable {var}"))?;
    let declared = |t: &Option<String>| t.as_deref().and_then(|t| simple_type(fmu, t));
    let bound = |own: Option<f64>, of_type: Option<f64>| own.or(of_type);
    let (unit, min, max, whole, codes) = match &v.kind {
        VariableKind::Real(r) => {
            let ty = match declared(&r.declared_type) {
                Some(SimpleTypeKind::Real(a)) => Some(a),
                _ => None,
            };
            (
                r.unit.clone().or_else(|| ty.and_then(|a| a.unit.clone())),
                bound(r.min, ty.and_then(|a| a.min)),
                bound(r.max, ty.and_then(|a| a.max)),
                false,
                Vec::new(),
            )
        }
        VariableKind::Integer(i) => {
            let ty = match declared(&i.declared_type) {
                Some(SimpleTypeKind::Integer(a)) => Some(a),
                _ => None,
            };
            (
                None,
                bound(i.min.map(f64::from), ty.and_then(|a| a.min).map(f64::from)),
                bound(i.max.map(f64::from), ty.and_then(|a| a.max).map(f64::from)),
                true,
                Vec::new(),
            )
        }
        VariableKind::Enumeration(e) => {
            let Some(SimpleTypeKind::Enumeration(ty)) = simple_type(fmu, &e.declared_type) else {
                return Err(format!(
                    "{name}: {var}'s type {} is not an Enumeration of the FMU",
                    e.declared_type
                ));
            };
            let codes: Vec<i32> = ty
                .items
                .iter()
                .map(|i| i.value)
                .filter(|&c| e.min.is_none_or(|m| c >= m) && e.max.is_none_or(|m| c <= m))
                .collect();
            (
                None,
                codes.iter().min().copied().map(f64::from),
                codes.iter().max().copied().map(f64::from),
                true,
                codes,
            )
        }
        // A switch: 0 (false) or 1 (true).
        VariableKind::Boolean(_) => (None, Some(0.0), Some(1.0), true, vec![0, 1]),
        VariableKind::String(_) => return Err(format!("{name}: {var} is not a number")),
    };
    let (lo, hi) = match tuning {
        Some((lo, hi)) => (min.map_or(lo, |m| m.max(lo)), max.map_or(hi, |m| m.min(hi))),
        None => match (min, max) {
            (Some(lo), Some(hi)) => (lo, hi),
            _ => {
                return Err(format!(
                    "{name}: the FMU declares no bounded range of {var}"
                ))
            }
        },
    };
    if lo > hi {
        return Err(format!(
            "{name}: {var}'s declared range [{}, {}] leaves nothing of the tuning range",
            min.unwrap_or(f64::NEG_INFINITY),
            max.unwrap_or(f64::INFINITY)
        ));
    }
    Ok(Param {
        name: name.into(),
        target: Target::Fmu(var),
        min: lo,
        max: hi,
        whole,
        codes,
        unit: unit.unwrap_or_default(),
    })
}

/// A type definition of the FMU by name.
fn simple_type<'a>(fmu: &'a ModelDescription, name: &str) -> Option<&'a SimpleTypeKind> {
    fmu.type_definitions
        .as_ref()?
        .simple_types
        .iter()
        .find(|t| t.name == name)
        .map(|t| &t.kind)
}

impl Param {
    /// Why `v` is refused, if it is (non-finite, out of range, not whole, not one of an
    /// Enumeration's codes).
    pub fn refuse(&self, v: f64) -> Option<String> {
        if !v.is_finite() {
            return Some(format!("{}: {v} is not a finite number", self.name));
        }
        if v < self.min || v > self.max {
            return Some(format!(
                "{}: {v} not in [{}, {}]",
                self.name, self.min, self.max
            ));
        }
        if self.whole && v.fract() != 0.0 {
            return Some(format!("{}: {v} must be a whole number", self.name));
        }
        if !self.codes.is_empty() && !self.codes.iter().any(|&c| f64::from(c) == v) {
            return Some(format!("{}: {v} is not one of {:?}", self.name, self.codes));
        }
        None
    }
}

/// Cross-parameter rules that one value alone cannot show: the PWM map needs max > centre.
pub fn refuse_together(table: &[Param], values: &[f64]) -> Option<String> {
    let value = |f: Field| {
        table
            .iter()
            .position(|p| p.target == Target::Bridge(f))
            .map(|i| values[i])
    };
    match (value(Field::PwmCentre), value(Field::PwmMax)) {
        (Some(c), Some(m)) if m <= c => Some(format!(
            "THR_PWM_MAX ({m}) must stay above THR_PWM_MID ({c})"
        )),
        _ => None,
    }
}

/// What [`load`] found.
#[derive(Debug, Default)]
pub struct Loaded {
    /// Indices of the values taken from the file.
    pub indices: BTreeSet<usize>,
    /// Unknown names and refused values, skipped.
    pub problems: Vec<String>,
}

/// Values saved by an earlier run (TOML: name = value); unknown names and refused values are
/// reported and skipped.
pub fn load(path: &Path, table: &[Param], values: &mut [f64]) -> Result<Loaded, String> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Loaded::default()),
        Err(e) => return Err(format!("{}: {e}", path.display())),
    };
    let saved: std::collections::BTreeMap<String, f64> =
        toml::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut found = Loaded::default();
    for (name, v) in saved {
        match table.iter().position(|p| p.name == name) {
            None => found
                .problems
                .push(format!("{}: unknown parameter {name}", path.display())),
            Some(i) => match table[i].refuse(v) {
                Some(why) => found.problems.push(format!("{}: {why}", path.display())),
                None => {
                    values[i] = v;
                    found.indices.insert(i);
                }
            },
        }
    }
    if let Some(why) = refuse_together(table, values) {
        return Err(format!("{}: {why}", path.display()));
    }
    Ok(found)
}

/// Saves the values a ground station set (`changed`), so edits of bridge.toml still apply to
/// the others. Replaced whole ([`crate::atomic`]): a crash at any moment leaves the old file or
/// the new one, both complete.
pub fn save(
    path: &Path,
    table: &[Param],
    values: &[f64],
    changed: &BTreeSet<usize>,
) -> std::io::Result<()> {
    let mut text = String::from("# Crane parameters set from a ground station (crane-bridge).\n");
    for &i in changed {
        text.push_str(&format!("{} = {:?}\n", table[i].name, values[i]));
    }
    crate::atomic::write(path, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crane_model::params::param;
    use model_description::{EnumerationType, Item, SimpleType, TypeDefinitions};

    /// The crane FMU's description, as the packager writes it.
    fn crane() -> ModelDescription {
        fmi2::description::model_description::<crane_fmu::Crane>().unwrap()
    }

    fn crane_table() -> Vec<Param> {
        table(&Config::default(), &crane()).unwrap()
    }

    #[test]
    fn names_fit_mavlink_and_ranges_allow_tuning_by_half_either_way() {
        let c = Config::default();
        let t = crane_table();
        let mut names: Vec<_> = t.iter().map(|p| p.name.as_str()).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), t.len(), "duplicate names");
        for p in &t {
            assert!(p.name.len() <= 16 && p.name.is_ascii(), "{}", p.name);
            if matches!(p.target, Target::Fmu(_)) && p.whole {
                continue;
            }
            let default = p
                .default_value(&c)
                .unwrap_or_else(|| panic!("{} unknown", p.name));
            assert!(p.refuse(default).is_none(), "{}: default refused", p.name);
            if default != 0.0 {
                for v in [0.5 * default, 1.5 * default] {
                    assert!(p.refuse(v).is_none(), "{}: {v} refused", p.name);
                }
            }
        }
    }

    #[test]
    fn the_fmu_rows_take_units_whole_numbers_and_codes_from_the_model_description() {
        use crane_model::cdpm::Method;
        use crane_model::Enumerated;
        let t = crane_table();
        for p in &t {
            let Target::Fmu(var) = p.target else { continue };
            // The model's own declaration, independent of the XML.
            let row = param(var).unwrap();
            assert_eq!(p.unit, row.unit, "{}", p.name);
        }
        let method = t.iter().find(|p| p.name == "CDPM_METHOD").unwrap();
        let (lo, hi) = Method::INFO.code_range();
        assert_eq!((method.min, method.max), (f64::from(lo), f64::from(hi)));
        assert!(method.whole);
        let codes: Vec<i32> = Method::INFO.items.iter().map(|i| i.1).collect();
        assert_eq!(method.codes, codes);
        for bad in [2.5, 0.0, 5.0] {
            assert!(method.refuse(bad).is_some(), "{bad}");
        }
        for &c in &codes {
            assert!(method.refuse(f64::from(c)).is_none(), "{c}");
        }
        // The stabiliser's switch, a Boolean: 0 or 1.
        let on = t.iter().find(|p| p.name == "CTRL_CRANE_ON").unwrap();
        assert_eq!(on.target, Target::Fmu("ctrl.craneInternal"));
        assert_eq!((on.min, on.max, on.whole), (0.0, 1.0, true));
        for bad in [0.5, 2.0, -1.0, f64::NAN] {
            assert!(on.refuse(bad).is_some(), "{bad}");
        }
        assert!(on.refuse(0.0).is_none() && on.refuse(1.0).is_none());
    }

    #[test]
    fn declared_bounds_narrow_the_tuning_range_and_codes_outside_the_items_are_refused() {
        let mut md = crane();
        let set = |md: &mut ModelDescription, var: &str, f: &dyn Fn(&mut VariableKind)| {
            let v = md
                .model_variables
                .variables
                .iter_mut()
                .find(|v| v.name == var)
                .unwrap();
            f(&mut v.kind);
        };
        set(&mut md, "ctrl.kpTheta", &|k| {
            if let VariableKind::Real(r) = k {
                (r.min, r.max, r.unit) = (Some(100.0), Some(5000.0), Some("N/deg".into()));
            }
        });
        // An Enumeration whose codes have a gap: 3 is inside the range but no item.
        let types = md
            .type_definitions
            .get_or_insert_with(TypeDefinitions::default);
        types.simple_types.push(SimpleType {
            name: "Gappy".into(),
            description: None,
            kind: SimpleTypeKind::Enumeration(EnumerationType {
                quantity: None,
                items: [(2, "two"), (4, "four"), (7, "seven")]
                    .map(|(value, name)| Item {
                        name: name.into(),
                        value,
                        description: None,
                    })
                    .to_vec(),
            }),
        });
        set(&mut md, "cdpm.method", &|k| {
            if let VariableKind::Enumeration(e) = k {
                e.declared_type = "Gappy".into();
            }
        });
        let t = table(&Config::default(), &md).unwrap();
        let kp = t.iter().find(|p| p.name == "CTRL_KP_THETA").unwrap();
        assert_eq!((kp.min, kp.max, kp.unit.as_str()), (100.0, 2000.0, "N/deg"));
        let m = t.iter().find(|p| p.name == "CDPM_METHOD").unwrap();
        assert_eq!(
            (m.min, m.max, m.codes.as_slice()),
            (2.0, 7.0, &[2, 4, 7][..])
        );
        assert!(m.refuse(3.0).unwrap().contains("not one of"));
        assert!(m.refuse(4.0).is_none());
        // A declared range that misses the tuning range, a String and a missing variable are
        // refused by name.
        set(&mut md, "ctrl.kpTheta", &|k| {
            if let VariableKind::Real(r) = k {
                r.min = Some(3000.0);
            }
        });
        let e = table(&Config::default(), &md).unwrap_err();
        assert!(e.contains("CTRL_KP_THETA") && e.contains("3000"), "{e}");
        let mut md = crane();
        set(&mut md, "gust.f", &|k| {
            *k = VariableKind::String(Default::default());
        });
        let e = table(&Config::default(), &md).unwrap_err();
        assert!(e.contains("gust.f is not a number"), "{e}");
        let mut md = crane();
        md.model_variables.variables.retain(|v| v.name != "gust.t0");
        let e = table(&Config::default(), &md).unwrap_err();
        assert!(
            e.contains("GUST_T0: the FMU has no variable gust.t0"),
            "{e}"
        );
    }

    #[test]
    fn the_documented_mapping_table_is_this_table() {
        let doc =
            std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/gcs.md"))
                .unwrap();
        let section = doc.split("## Parameters").nth(1).unwrap();
        let rows: Vec<Vec<String>> = section
            .lines()
            .take_while(|l| !l.starts_with("## "))
            .filter(|l| l.starts_with("| `"))
            .map(|l| l.split('|').map(|c| c.trim().to_string()).collect())
            .collect();
        let t = crane_table();
        assert_eq!(rows.len(), t.len(), "{rows:?}");
        for (row, p) in rows.iter().zip(&t) {
            assert_eq!(row[1], format!("`{}`", p.name));
            assert_eq!(row[2], p.target.describe(), "{}", p.name);
            assert_eq!(row[3], format!("{} … {}", p.min, p.max), "{}", p.name);
            assert_eq!(row[4], p.unit, "{}", p.name);
        }
    }

    #[test]
    fn non_finite_out_of_range_and_inconsistent_values_are_refused() {
        let c = Config::default();
        let t = crane_table();
        let kp = t.iter().find(|p| p.name == "CTRL_KP_THETA").unwrap();
        assert!(kp.refuse(f64::NAN).unwrap().contains("finite"));
        assert!(kp.refuse(1e6).unwrap().contains("not in [0, 2000]"));
        let method = t.iter().find(|p| p.name == "CDPM_METHOD").unwrap();
        assert!(method.refuse(2.5).is_some());
        let mut values: Vec<f64> = t
            .iter()
            .map(|p| match p.target {
                Target::Bridge(f) => f.get(&c),
                Target::Fmu(_) => 0.0,
            })
            .collect();
        assert!(refuse_together(&t, &values).is_none());
        let mid = t.iter().position(|p| p.name == "THR_PWM_MID").unwrap();
        values[mid] = 2100.0;
        assert!(refuse_together(&t, &values)
            .unwrap()
            .contains("THR_PWM_MAX"));
    }

    #[test]
    fn saved_values_come_back_and_bad_entries_are_reported() {
        let t = crane_table();
        let dir = std::env::temp_dir().join(format!("crane-params-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("params.toml");
        let mut values: Vec<f64> = t.iter().map(|p| p.min).collect();
        values[0] = 321.5;
        let max = t.iter().position(|p| p.name == "THR_PWM_MAX").unwrap();
        values[max] = 2000.0;
        let all: BTreeSet<usize> = (0..t.len()).collect();
        save(&path, &t, &values, &all).unwrap();
        let mut back = vec![0.0; t.len()];
        let loaded = load(&path, &t, &mut back).unwrap();
        assert!(loaded.problems.is_empty() && loaded.indices == all);
        assert_eq!(back, values);
        // Only what was changed is saved: the rest keeps coming from the config.
        save(&path, &t, &values, &BTreeSet::from([0])).unwrap();
        let mut fresh = values.clone();
        fresh[0] = 1.0;
        fresh[1] = 7.0;
        assert_eq!(
            load(&path, &t, &mut fresh).unwrap().indices,
            BTreeSet::from([0])
        );
        assert_eq!((fresh[0], fresh[1]), (321.5, 7.0));
        std::fs::write(&path, "NO_SUCH = 1.0\nCTRL_KP_THETA = -5.0\n").unwrap();
        let problems = load(&path, &t, &mut back).unwrap().problems;
        assert_eq!(problems.len(), 2, "{problems:?}");
        assert_eq!(back[0], 321.5, "a refused value leaves the old one");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Replaces the declaration of `var` in `md`.
    fn redeclare(md: &mut ModelDescription, var: &str, f: impl FnOnce(&mut VariableKind)) {
        let v = md
            .model_variables
            .variables
            .iter_mut()
            .find(|v| v.name == var)
            .unwrap();
        f(&mut v.kind);
    }

    #[test]
    fn a_declared_type_gives_the_unit_the_bounds_and_whole_numbers() {
        use model_description::{IntegerAttributes, IntegerVariable, RealAttributes};
        let mut md = crane();
        let types = md
            .type_definitions
            .get_or_insert_with(TypeDefinitions::default);
        types.simple_types.push(SimpleType {
            name: "Gain".into(),
            description: None,
            kind: SimpleTypeKind::Real(RealAttributes {
                unit: Some("N/rad".into()),
                min: Some(50.0),
                max: Some(1200.0),
                ..Default::default()
            }),
        });
        types.simple_types.push(SimpleType {
            name: "Count".into(),
            description: None,
            kind: SimpleTypeKind::Integer(IntegerAttributes {
                min: Some(3),
                max: Some(40),
                ..Default::default()
            }),
        });
        // ctrl.kpTheta with nothing of its own: the type's unit and [50, 1200] within the
        // tuning range [0, 2000].
        redeclare(&mut md, "ctrl.kpTheta", |k| {
            if let VariableKind::Real(r) = k {
                r.declared_type = Some("Gain".into());
                (r.unit, r.min, r.max) = (None, None, None);
            }
        });
        // ctrl.kvTheta an Integer of type Count [3, 40] with its own max 30: [3, 30] of the
        // tuning range [0, 1500], whole numbers only.
        redeclare(&mut md, "ctrl.kvTheta", |k| {
            *k = VariableKind::Integer(IntegerVariable {
                declared_type: Some("Count".into()),
                max: Some(30),
                ..Default::default()
            });
        });
        let t = table(&Config::default(), &md).unwrap();
        let kp = t.iter().find(|p| p.name == "CTRL_KP_THETA").unwrap();
        assert_eq!(
            (kp.min, kp.max, kp.unit.as_str(), kp.whole),
            (50.0, 1200.0, "N/rad", false)
        );
        let kv = t.iter().find(|p| p.name == "CTRL_KV_THETA").unwrap();
        assert_eq!(
            (kv.min, kv.max, kv.unit.as_str(), kv.whole),
            (3.0, 30.0, "", true)
        );
        assert!(kv.refuse(3.0).is_none() && kv.refuse(30.0).is_none());
        assert!(kv.refuse(3.5).unwrap().contains("whole"));
        assert!(kv.refuse(31.0).is_some() && kv.refuse(2.0).is_some());
    }

    #[test]
    fn an_enumeration_s_own_min_and_max_narrow_its_codes_down_to_one() {
        let mut md = crane();
        md.type_definitions
            .get_or_insert_with(TypeDefinitions::default)
            .simple_types
            .push(SimpleType {
                name: "Gappy".into(),
                description: None,
                kind: SimpleTypeKind::Enumeration(EnumerationType {
                    quantity: None,
                    items: [(2, "two"), (4, "four"), (7, "seven")]
                        .map(|(value, name)| Item {
                            name: name.into(),
                            value,
                            description: None,
                        })
                        .to_vec(),
                }),
            });
        // Codes 2, 4, 7; the variable allows 3…6: only 4, a range of one value, which is
        // still a range (min = max is no empty intersection).
        redeclare(&mut md, "cdpm.method", |k| {
            if let VariableKind::Enumeration(e) = k {
                e.declared_type = "Gappy".into();
                (e.min, e.max) = (Some(3), Some(6));
            }
        });
        let t = table(&Config::default(), &md).unwrap();
        let m = t.iter().find(|p| p.name == "CDPM_METHOD").unwrap();
        assert_eq!((m.min, m.max, m.codes.as_slice()), (4.0, 4.0, &[4][..]));
        assert!(m.refuse(4.0).is_none());
        for bad in [2.0, 3.0, 7.0] {
            assert!(m.refuse(bad).is_some(), "{bad}");
        }
    }

    #[test]
    fn a_missing_file_is_no_saved_values_and_an_unreadable_one_an_error() {
        let t = crane_table();
        let dir = std::env::temp_dir().join(format!("crane-params-read-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut values = vec![1.0; t.len()];
        let none = load(&dir.join("never-saved.toml"), &t, &mut values).unwrap();
        assert!(none.indices.is_empty() && none.problems.is_empty());
        assert!(values.iter().all(|&v| v == 1.0));
        // A directory where the file should be: reading fails, and says where.
        let e = load(&dir, &t, &mut values).unwrap_err();
        assert!(e.starts_with(&dir.display().to_string()), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn each_bridge_field_sets_and_reads_its_own_config_entry() {
        let mut c = Config::default();
        let fields = [
            (Field::ChannelNewtons(0), 1.5),
            (Field::PwmCentre, 1400.0),
            (Field::PwmMax, 2100.0),
            (Field::StaleAfter, 0.75),
            (Field::AirDensity, 1.1),
            (Field::DragCoefficient, 0.45),
            (Field::ReferenceArea, 88.0),
        ];
        for (f, v) in fields {
            f.set(&mut c, v);
        }
        // Read back from the config's own fields, not through `get`.
        assert_eq!(c.thrust.channels[0].newtons, 1.5);
        assert_eq!((c.thrust.pwm_centre, c.thrust.pwm_max), (1400.0, 2100.0));
        assert_eq!(c.thrust.stale_after, 0.75);
        assert_eq!(
            (
                c.weather.air_density,
                c.weather.drag_coefficient,
                c.weather.reference_area
            ),
            (1.1, 0.45, 88.0)
        );
        for (f, v) in fields {
            assert_eq!(f.get(&c), v, "{f:?}");
        }
    }
}
