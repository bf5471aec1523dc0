//! The committed header must be what cbindgen makes of the source now: a stale header fails.
//! `REFGOV_BLESS=1 cargo test -p refgov-capi --test header` rewrites it.

use std::path::Path;

#[test]
fn committed_header_matches_a_fresh_generation() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(dir.join("cbindgen.toml")).expect("cbindgen.toml");
    let mut fresh = Vec::new();
    cbindgen::Builder::new()
        .with_config(config)
        // The crate root; cbindgen follows its `mod` declarations.
        .with_src(dir.join("src/lib.rs"))
        .generate()
        .expect("cbindgen generates the header")
        .write(&mut fresh);
    let path = dir.join("include/refgov.h");
    if std::env::var_os("REFGOV_BLESS").is_some() {
        std::fs::write(&path, &fresh).expect("write include/refgov.h");
    }
    let committed = std::fs::read(&path).unwrap_or_default();
    assert!(
        committed == fresh,
        "include/refgov.h is stale: regenerate it with \
         `REFGOV_BLESS=1 cargo test -p refgov-capi --test header` and commit it"
    );
}
