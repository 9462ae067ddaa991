//! The bridge's configuration reader (bridge/src/config.rs: a TOML file over the built-in
//! defaults, then `--set KEY=VALUE` overrides, then the checks) and the ground-station
//! parameter-file loader (bridge/src/gcs/params.rs, `load`).
//!
//! Input: one selector byte, then the text. 0: a configuration file (`Config::read`); a
//! configuration that passes must survive writing it out as TOML and reading it back (the
//! `--set` path does exactly that). 1: `--set` overrides, one per line, over the defaults.
//! 2: a saved parameter file, loaded against the crane's table: every value taken is one the
//! table accepts, alone and together.
#![no_main]

use crane_bridge::config::Config;
use crane_bridge::gcs::params;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|input: &[u8]| {
    let Some((&selector, text)) = input.split_first() else {
        return;
    };
    match selector % 3 {
        0 => {
            let path = crane_fuzz::scratch_file("bridge.toml", text);
            if let Ok(c) = Config::read(&path) {
                let again = toml::to_string(&c).expect("a checked configuration writes as TOML");
                let back = Config::from_toml(&again).expect("its own TOML reads back");
                assert_eq!(back, c, "written as\n{again}");
                let _ = c.with_overrides(&["sim.duration = 1".into()]);
            }
        }
        1 => {
            let Ok(text) = std::str::from_utf8(text) else {
                return;
            };
            let sets: Vec<String> = text.lines().map(str::to_string).collect();
            let _ = Config::default().with_overrides(&sets);
        }
        _ => {
            let config = Config::default();
            let table =
                params::table(&config, crane_fuzz::crane_description()).expect("the crane's table");
            let mut values: Vec<f64> = table
                .iter()
                .map(|p| p.default_value(&config).unwrap_or(0.0))
                .collect();
            let path = crane_fuzz::scratch_file("params.toml", text);
            if let Ok(loaded) = params::load(&path, &table, &mut values) {
                for &i in &loaded.indices {
                    assert!(
                        table[i].refuse(values[i]).is_none(),
                        "{} = {}",
                        table[i].name,
                        values[i]
                    );
                }
                assert!(params::refuse_together(&table, &values).is_none());
            }
        }
    }
});
