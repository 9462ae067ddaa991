//! `crane-workspace` end to end: the fractions of docs/crane-equations.md §6 and a heat map that decodes.

use std::process::Command;

fn run(args: &[&str]) -> (bool, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_crane-workspace"))
        .args(args)
        .output()
        .unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stdout).into(),
        String::from_utf8_lossy(&o.stderr).into(),
    )
}

#[test]
fn g1_and_table_2_as_printed_give_the_spec_fractions_and_a_heat_map() {
    let dir = std::env::temp_dir().join(format!("crane-workspace-{}", std::process::id()));
    let d = dir.to_str().unwrap();
    let (ok, out, err) = run(&["--out", d]);
    assert!(ok, "{err}");
    assert!(out.contains("feasible: 4614/4617 = 0.9994"), "{out}");
    let png = dir.join("workspace_slice.png");
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&png).unwrap()));
    let info = decoder.read_info().unwrap().info().clone();
    assert_eq!((info.width, info.height), crane_bridge::scenario::PLOT_SIZE);
    let (ok, out, _) = run(&["--as-printed", "--out", d]);
    assert!(ok && out.contains("= 0.1980"), "{out}");
    let (ok, out, _) = run(&["--g2", "--out", d]);
    assert!(ok && out.contains("4617/4617"), "{out}");
    let (ok, _, err) = run(&["--mass", "-1", "--out", d]);
    assert!(!ok && err.contains("--mass"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--plane`: the 3-D stabiliser's workspace (docs/spatial.md §5). The force the default crane
/// can apply in every direction at home is what the exact test says (held at the printed value,
/// not 2 N more), the stroke disk is the library's, and the heat map decodes.
#[test]
fn the_plane_map_gives_the_capacity_at_home_and_the_stroke_disk() {
    use crane_model::cdpm::workspace::{holds_any_direction, stroke_radius};
    let dir = std::env::temp_dir().join(format!("crane-workspace-plane-{}", std::process::id()));
    let d = dir.to_str().unwrap();
    let (ok, out, err) = run(&["--plane", "--step", "0.5", "--out", d]);
    assert!(ok, "{err}");
    let p = crane_model::Params::default();
    let (g, w) = (&p.crane.geometry, p.crane_weight());
    let home: f64 = out
        .split(" N at home")
        .next()
        .and_then(|s| s.rsplit(": ").next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("{out}"));
    assert!(holds_any_direction(g, [0.0, 0.0], home, w), "{out}");
    assert!(!holds_any_direction(g, [0.0, 0.0], home + 2.0, w), "{out}");
    let disk = stroke_radius(g, 300.0, w, 20.0);
    assert!(out.contains(&format!("radius {disk:.3} m")), "{out}");
    assert!(out.contains("/513 of the plane"), "{out}");
    let png = dir.join("workspace_plane.png");
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&png).unwrap()));
    let info = decoder.read_info().unwrap().info().clone();
    assert_eq!((info.width, info.height), crane_bridge::scenario::PLOT_SIZE);
    let (ok, _, err) = run(&["--plane", "--fc-max", "0", "--out", d]);
    assert!(!ok && err.contains("--fc-max"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
