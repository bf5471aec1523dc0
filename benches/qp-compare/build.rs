//! Builds DAQP 0.11.0 (vendor/daqp, MIT licence, C sources from its PyPI sdist) and the
//! benchmark's shim over it with the cc crate: no cmake, no network.

fn main() {
    if std::env::var_os("CARGO_FEATURE_DAQP").is_none() {
        return;
    }
    let sources = [
        "api.c",
        "auxiliary.c",
        "avi.c",
        "bnb.c",
        "daqp.c",
        "daqp_prox.c",
        "eq_elim.c",
        "factorization.c",
        "hierarchical.c",
        "presolve.c",
        "utils.c",
    ];
    let mut daqp = cc::Build::new();
    daqp.include("vendor/daqp/include")
        .opt_level(3)
        // Third-party code: its own warnings are not this project's to fix.
        .warnings(false);
    for s in sources {
        daqp.file(format!("vendor/daqp/src/{s}"));
    }
    daqp.compile("daqp");
    // The project's own C: C99 and warning-clean.
    cc::Build::new()
        .include("vendor/daqp/include")
        .file("csrc/daqp_shim.c")
        .opt_level(3)
        .std("c99")
        .flag("-Wall")
        .flag("-Wextra")
        .flag("-Werror")
        .flag("-pedantic")
        .compile("daqp_shim");
    println!("cargo:rerun-if-changed=csrc");
    println!("cargo:rerun-if-changed=vendor/daqp");
}
