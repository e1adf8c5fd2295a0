//! firmware-sim (skeleton).
fn main() {}
