//! Finds Debian's Bullet (`bullet-float64` ≥ 3.0) through pkg-config (flags only), insists on the
//! double-precision build (`BT_USE_DOUBLE_PRECISION` among its defines, so `btScalar` is `double`
//! as the shim's `static_assert` and the bindings assume), compiles the C ABI shim
//! `ffi/bullet/pilqr_bullet.cpp` with `cc`, links Bullet's float64 libraries and, with the
//! `bindgen` feature, regenerates the bindings of `ffi/bullet/pilqr_bullet.h` into
//! `OUT_DIR/bindings.rs`.

use std::path::PathBuf;

const SHIM_DIR: &str = "../../ffi/bullet";

fn main() {
    let shim = PathBuf::from(SHIM_DIR);
    let header = shim.join("pilqr_bullet.h");
    let source = shim.join("pilqr_bullet.cpp");
    println!("cargo:rerun-if-changed={}", header.display());
    println!("cargo:rerun-if-changed={}", source.display());
    println!("cargo:rerun-if-env-changed=PKG_CONFIG_PATH");
    let lib = match pkg_config::Config::new()
        .atleast_version("3.0")
        .cargo_metadata(false)
        .probe("bullet-float64")
    {
        Ok(lib) => lib,
        Err(e) => panic!(
            "bullet-sys: Bullet's double-precision build (bullet-float64 >= 3.0) not found through \
             pkg-config: {e}\nOn Debian: `sudo apt-get install libbullet-dev` (or run `make test`, \
             which installs it)."
        ),
    };
    if !lib.defines.contains_key("BT_USE_DOUBLE_PRECISION") {
        panic!(
            "bullet-sys: bullet-float64.pc does not define BT_USE_DOUBLE_PRECISION (defines: {:?}); \
             pilqr needs Bullet's double-precision build, Debian's libbullet-dev",
            lib.defines
        );
    }

    let mut build = cc::Build::new();
    build
        .cpp(true)
        .std("c++17")
        .file(&source)
        .include(&shim)
        .flag_if_supported("-Wno-unused-parameter");
    for p in &lib.include_paths {
        build.include(p);
    }
    for (k, v) in &lib.defines {
        build.define(k, v.as_deref());
    }
    // Emits the static shim library and cc's `stdc++` (needed for __gxx_personality_v0).
    build.compile("pilqr_bullet");

    for p in &lib.link_paths {
        println!("cargo:rustc-link-search=native={}", p.display());
    }
    for l in [
        "BulletDynamics-float64",
        "BulletCollision-float64",
        "LinearMath-float64",
    ] {
        println!("cargo:rustc-link-lib=dylib={l}");
    }

    #[cfg(feature = "bindgen")]
    generate(&header);
}

/// Regenerates the bindings (the settings of the checked-in file; see its header).
#[cfg(feature = "bindgen")]
fn generate(header: &std::path::Path) {
    let bindings = bindgen::Builder::default()
        .header(header.to_string_lossy())
        .allowlist_function("pilqr_bt_.*")
        .allowlist_type("pilqr_bt_.*")
        .allowlist_var("PILQR_BT_.*")
        // The opaque world, written by hand: bindgen's zero-length `u8` array would make it
        // `Send + Sync + Unpin`; the safe layer decides what a world handle may do.
        .blocklist_type("pilqr_bt_world")
        .raw_line("/// The shim's opaque world (`pilqr_bt_world`): only ever behind a pointer; neither `Send`,")
        .raw_line("/// `Sync` nor `Unpin` (the safe layer adds what a world handle may do).")
        .raw_line("#[repr(C)]")
        .raw_line("pub struct pilqr_bt_world {")
        .raw_line("    _data: [u8; 0],")
        .raw_line("    _marker: ::core::marker::PhantomData<(*mut u8, ::core::marker::PhantomPinned)>,")
        .raw_line("}")
        .default_enum_style(bindgen::EnumVariation::Consts)
        .prepend_enum_name(false)
        .layout_tests(false)
        .derive_default(true)
        .generate_comments(true)
        .generate()
        .unwrap_or_else(|e| panic!("bullet-sys: bindgen failed: {e}"));
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets OUT_DIR"));
    bindings
        .write_to_file(out.join("bindings.rs"))
        .unwrap_or_else(|e| panic!("bullet-sys: cannot write the bindings: {e}"));
}
