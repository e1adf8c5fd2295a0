//! The learned method: the host's batched Set Transformer ([`nn`]), the losses ([`loss`], the
//! swarm loss of the default [`swarm_loss`]) and their gradient checks ([`gradcheck`]), the
//! trainer ([`train`]), its [`checkpoint`] file, the `formica` policy built from it
//! ([`formica`]) and the training-seed sweep ([`seeds`]).

pub mod checkpoint;
pub mod formica;
pub mod gradcheck;
pub mod loss;
pub mod nn;
pub mod seeds;
pub mod swarm_loss;
pub mod train;
