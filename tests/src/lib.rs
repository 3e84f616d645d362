//! Whole-run tests live in tests/tests.
