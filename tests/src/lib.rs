//! End-to-end tests of bemdem live in `tests/tests/*.rs`; this library is empty on purpose.
