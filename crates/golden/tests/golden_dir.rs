//! `PILQR_GOLDEN_DIR` behaviour: a folder without any golden file is an error, a case with no
//! file is skipped outside the crate's own folder and an error in it. One test in its own binary, because it sets the process environment.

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
    let err = catch_unwind(|| golden::cases("dyn_lr")).unwrap_err();
    let msg = err.downcast_ref::<String>().cloned().unwrap_or_default();
    assert!(msg.contains("holds no golden file"), "{msg}");

    std::env::set_var(golden::GOLDEN_DIR_VAR, &other);
    let found = golden::cases("dyn_lr");
    assert_eq!(found.len(), 1);
    assert_eq!(golden::get(&found[0].1, "case"), "dyn_lr");
    assert!(golden::cases("fwd_kl").is_empty());

    std::env::remove_var(golden::GOLDEN_DIR_VAR);
    assert!(!golden::cases("fwd_kl").is_empty());
    // In the crate's own folder a case without a file is an error, not a skip.
    let err = catch_unwind(|| golden::cases("no_such_case")).unwrap_err();
    let msg = err.downcast_ref::<String>().cloned().unwrap_or_default();
    assert!(msg.contains("crate's own folder"), "{msg}");
    std::fs::remove_dir_all(&base).unwrap();
}
