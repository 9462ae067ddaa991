//! The binaries' logs on stderr (`RUST_LOG`, default `info`): human-readable lines, or with
//! `--log-json` one JSON object per line (time in Unix seconds, level, target, message) for log collectors.

use std::io::Write;

pub fn init(json: bool) {
    let mut b = env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info"));
    if json {
        b.format(|buf, r| {
            let time = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0.0, |d| d.as_secs_f64());
            let line = serde_json::json!({
                "time": time,
                "level": r.level().as_str(),
                "target": r.target(),
                "message": r.args().to_string(),
            });
            writeln!(buf, "{line}")
        });
    }
    b.init();
}
