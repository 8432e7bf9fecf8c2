//! Cross-crate contracts of the locotouch workspace live in `tests/`; this library is empty.
