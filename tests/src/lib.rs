//! Cross-crate contracts of the locotouch workspace live in `tests/`. This library holds what
//! they share that is not the project's own code: [`skins`], independent "measured data"
//! generators for the discrepancy workflow.

pub mod outsider_skins;
pub mod skins;
