//! How results reach the disk and the terminal: whole-or-nothing files ([`atomic`]) and
//! progress bars ([`progress`]).

pub mod atomic;
pub mod progress;
