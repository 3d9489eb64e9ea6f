//! Finds Debian's libode (≥ 0.16) through pkg-config, insists on the double-precision build
//! (`ode.pc`: `precision=dDOUBLE`, so `dReal` is `f64` as the checked-in bindings assume), and,
//! with the `bindgen` feature, regenerates the bindings into `OUT_DIR/bindings.rs`.

fn main() {
    println!("cargo:rerun-if-changed=wrapper.h");
    println!("cargo:rerun-if-env-changed=PKG_CONFIG_PATH");
    let lib = match pkg_config::Config::new()
        .atleast_version("0.16")
        .probe("ode")
    {
        Ok(lib) => lib,
        Err(e) => panic!(
            "ode-sys: libode (>= 0.16, double precision) not found through pkg-config: {e}\n\
             On Debian: `sudo apt-get install libode-dev` (or run `make test`, which installs it)."
        ),
    };
    match pkg_config::get_variable("ode", "precision") {
        Ok(p) if p == "dDOUBLE" => {}
        Ok(p) => panic!(
            "ode-sys: libode is the `{p}` build; pilqr needs the double-precision build \
             (`precision=dDOUBLE` in ode.pc), Debian's libode-dev"
        ),
        Err(e) => panic!("ode-sys: cannot read `precision` from ode.pc: {e}"),
    }
    #[cfg(feature = "bindgen")]
    generate(&lib);
    let _ = lib;
}

/// Regenerates the bindings (the settings of the checked-in file; see its header).
#[cfg(feature = "bindgen")]
fn generate(lib: &pkg_config::Library) {
    let mut builder = bindgen::Builder::default()
        .header("wrapper.h")
        .clang_arg("-DdIDEDOUBLE")
        .allowlist_function("d.*")
        .allowlist_type("d.*")
        .allowlist_var("d.*")
        .default_enum_style(bindgen::EnumVariation::Consts)
        .prepend_enum_name(false)
        .layout_tests(false)
        .derive_default(true)
        .generate_comments(false);
    for p in &lib.include_paths {
        builder = builder.clang_arg(format!("-I{}", p.display()));
    }
    let bindings = builder
        .generate()
        .unwrap_or_else(|e| panic!("ode-sys: bindgen failed: {e}"));
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets OUT_DIR"));
    bindings
        .write_to_file(out.join("bindings.rs"))
        .unwrap_or_else(|e| panic!("ode-sys: cannot write the bindings: {e}"));
}
