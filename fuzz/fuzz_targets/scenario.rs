//! The scenario-file reader (bridge/src/scenario/: `ScenarioFile::read`, TOML or JSON by the
//! extension, then `apply` onto the built-in scenario and its checks: the runs it plans and
//! their step counts). Input: one selector byte (even: .toml, odd: .json), then the file.
//! Checked: no panic, whatever the file says (its errors are values); nothing is simulated.
#![no_main]

use crane_bridge::scenario::{Scenario, ScenarioFile};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|input: &[u8]| {
    let Some((&selector, text)) = input.split_first() else {
        return;
    };
    let name = if selector % 2 == 1 {
        "scenario.json"
    } else {
        "scenario.toml"
    };
    let path = crane_fuzz::scratch_file(name, text);
    let Ok(file) = ScenarioFile::read(&path) else {
        return;
    };
    let mut scenario = Scenario::default();
    if file.apply(&mut scenario).is_err() {
        return;
    }
    if scenario.check().is_ok() {
        let _ = scenario.run_count();
        let _ = scenario.steps();
        let _ = scenario.plans();
    }
});
