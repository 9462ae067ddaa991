//! The crane's geometry file reader (fmu/model, `cdpm::Geometry::read`: TOML or JSON by the
//! extension, then `validate`). Input: one selector byte (even: .toml, odd: .json), then the
//! file. Checked: no panic; a geometry it accepts is finite (what validate promises) and
//! survives writing it in the same format and reading it back, equal.
#![no_main]

use crane_model::cdpm::Geometry;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|input: &[u8]| {
    let Some((&selector, text)) = input.split_first() else {
        return;
    };
    let json = selector % 2 == 1;
    let name = if json {
        "geometry.json"
    } else {
        "geometry.toml"
    };
    let path = crane_fuzz::scratch_file(name, text);
    let Ok(g) = Geometry::read(&path) else {
        return;
    };
    let again = if json {
        serde_json::to_string(&g).expect("a geometry writes as JSON")
    } else {
        toml::to_string(&g).expect("a geometry writes as TOML")
    };
    let path = crane_fuzz::scratch_file(name, again.as_bytes());
    let back = Geometry::read(&path).expect("its own file reads back");
    assert_eq!(back, g, "written as\n{again}");
});
