//! Cross-crate tests of the spacebot workspace live in `tests/tests/`; this library is empty on purpose.
