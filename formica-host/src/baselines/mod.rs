//! The baselines FORMICA is measured against, beside the communication-free `amf` and
//! `greedy` of `formica_core`: the centralised sequential [`auction`] (CBBA's fixed point with a
//! perfect radio), the exact [`milp`] (HiGHS, and the paper's time-limited CBC) and the
//! mean-field equilibrium [`mfe`], the best anonymous communication-free policy.

pub mod auction;
pub mod mfe;
#[cfg(any(feature = "milp", feature = "cbc"))]
pub mod milp;
