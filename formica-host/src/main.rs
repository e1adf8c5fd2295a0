//! formica-host CLI (skeleton).
fn main() {}
