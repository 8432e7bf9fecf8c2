//! Detects whether rapier3d is the locotouch fork (third_party/rapier3d, through a
//! `[patch.crates-io]`) or the crates.io release, and sets `cfg(rapier_patched)` for the
//! former: the world then uses the two items the fork adds (per-collider contact prediction
//! margins, joint rows built once per physics step). The released rapier gives the same task
//! at a lower speed (docs/performance.md).
fn main() {
    println!("cargo::rustc-check-cfg=cfg(rapier_patched)");
    println!("cargo::rerun-if-changed=build.rs");
    println!("cargo::rerun-if-env-changed=DEP_LOCOTOUCH_RAPIER_PATCHES_CHANGES");
    if std::env::var_os("DEP_LOCOTOUCH_RAPIER_PATCHES_CHANGES").is_some() {
        println!("cargo::rustc-cfg=rapier_patched");
    }
}
