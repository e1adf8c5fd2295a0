//! Allocation over a simulated radio (docs/network.md): the [`network`] model (rounds, range,
//! loss, bursts, packets), [`cbba`] over it, the claims protocols started from a
//! communication-free decision ([`claims`]) and the sweep that draws their curves
//! ([`network_sweep`]).

pub mod cbba;
pub mod claims;
pub mod network;
pub mod network_sweep;
