//! Compile-fail cases: each mistake a user can make with `#[derive(Model)]`,
//! with the message rustc prints for it (`tests/ui/*.stderr`).

#[test]
fn ui() {
    let cases = trybuild::TestCases::new();
    cases.compile_fail("tests/ui/*.rs");
}
