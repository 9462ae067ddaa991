//! Command-line pieces the binaries share.

use clap::Arg;

/// `--name X`: a number, negative allowed.
pub fn number(name: &'static str, help: String) -> Arg {
    Arg::new(name)
        .long(name)
        .value_parser(clap::value_parser!(f64))
        .allow_negative_numbers(true)
        .help(help)
}
