//! The FMU host's modelDescription.xml reader (bridge/src/fmu_host/: the version attribute,
//! then the FMI 2.0 reader of the modelDescription crate or the FMI 3.0 reader with its scalar
//! view, fmi3_view.rs), on arbitrary text; a description it accepts then goes through what the
//! bridge derives from it, the ground-station parameter table (bridge/src/gcs/params.rs).
//!
//! Checked: no panic, whatever the text (the reader's errors are values).
#![no_main]

use crane_bridge::config::Config;
use crane_bridge::fmu_host::read_model_description;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    let Ok(xml) = std::str::from_utf8(bytes) else {
        return;
    };
    let Ok((description, _version)) = read_model_description(xml) else {
        return;
    };
    let _ = crane_bridge::gcs::params::table(&Config::default(), &description);
});
