fn main() {
    println!("cargo:rerun-if-changed=src/fmu_host/logger.c");
    cc::Build::new()
        .file("src/fmu_host/logger.c")
        .warnings(true)
        .compile("crane_host_logger");
}
