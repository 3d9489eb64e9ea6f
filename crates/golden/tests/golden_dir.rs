//! `PILQR_GOLDEN_DIR` behaviour: a folder without any golden file is an error, a prefix with no
//! file is skipped. One test in its own binary, because it sets the process environment.

use std::panic::catch_unwind;

#[test]
fn golden_dir_variable_is_honoured() {
    let base = std::env::temp_dir().join(format!("pilqr-golden-test-{}", std::process::id()));
    let empty = base.join("empty");
    let other = base.join("other");
    std::fs::create_dir_all(&empty).unwrap();
    std::fs::create_dir_all(&other).unwrap();
    std::fs::write(other.join("dyn_lr_tiny.json"), r#"{"case": "dyn_lr"}"#).unwrap();

    std::env::set_var(golden::GOLDEN_DIR_VAR, &empty);
    let err = catch_unwind(|| golden::files("dyn_lr_")).unwrap_err();
    let msg = err.downcast_ref::<String>().cloned().unwrap_or_default();
    assert!(msg.contains("holds no golden file"), "{msg}");

    std::env::set_var(golden::GOLDEN_DIR_VAR, &other);
    let found = golden::files("dyn_lr_");
    assert_eq!(found.len(), 1);
    assert_eq!(golden::get(&found[0].1, "case"), "dyn_lr");
    assert!(golden::files("fwd_kl_").is_empty());

    std::env::remove_var(golden::GOLDEN_DIR_VAR);
    assert!(!golden::files("fwd_kl_").is_empty());
    std::fs::remove_dir_all(&base).unwrap();
}
