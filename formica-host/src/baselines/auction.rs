//! Baseline `auction`: the centralised sequential greedy auction, and the number of messages
//! a consensus auction would need to reach it (issue 2, SPEC.md §6).
//!
//! Algorithm: repeatedly award the highest remaining bid b_ij whose task j is still free and
//! whose robot i still has room for it (`load_i + b_ij ≤ C_i`). A pair that does not fit
//! now never fits later (loads only grow), so this is one scan: collect every pair with
//! `b_ij ≤ C_i`, sort once by bid descending (ties: lower robot, then lower task, so the
//! result is deterministic), and award each pair that is still admissible. Cost
//! O(NT log NT) time, O(NT) memory (about 16 MB at the large preset). Loads are summed in
//! f64, so the allocation is feasible exactly, not up to a tolerance.
//!
//! This is the allocation a consensus-based bundle algorithm (CBBA) with greedy bundles
//! converges to when every robot bids its raw b_ij: it needs communication, and it shows
//! what communication buys over the communication-free methods.
//!
//! Message count ([`cbba_messages`]), an explicit and deliberately simple model: the swarm
//! runs one synchronous consensus round per award on a complete communication graph
//! (diameter 1). In a round every robot sends its current best admissible bid (or "none")
//! to each of the N − 1 others, everybody computes the same maximum, and its owner takes the
//! task: N·(N − 1) point-to-point messages. A awards take A rounds, and one more round in
//! which every robot reports "none" ends the auction: (A + 1)·N·(N − 1) messages. On a
//! connected graph of diameter D, max-consensus by flooding needs D rounds per award, which
//! multiplies the count by D (neighbour messages instead of all-pairs ones); CBBA's bundle
//! phase can award several tasks per round, which divides it. The count is not simulated.

use crate::policy::{Allocation, Policy, PolicyError, RunInfo};
use crate::scenario::ScenarioData;

/// Messages of the consensus-auction model above for `awards` awards among `robots` robots:
/// `(awards + 1) · N · (N − 1)`.
///
/// # Examples
/// ```
/// // 60 awards among 16 robots: 61 rounds of 16 · 15 = 240 messages.
/// assert_eq!(formica_host::auction::cbba_messages(60, 16), 14_640);
/// ```
pub fn cbba_messages(awards: u64, robots: u64) -> u64 {
    awards
        .saturating_add(1)
        .saturating_mul(robots)
        .saturating_mul(robots.saturating_sub(1))
}

/// The sequential greedy auction on a row-major N×T bid matrix and the robots' capacities.
/// Returns the allocation (each robot's tasks in award order) and the number of awards.
pub fn sequential_auction(bids: &[f32], tasks: usize, capacities: &[f32]) -> (Allocation, u64) {
    let n = capacities.len();
    let mut pairs: Vec<(f32, u32, u32)> = Vec::with_capacity(bids.len());
    for (i, &c) in capacities.iter().enumerate() {
        let Some(row) = bids.get(i * tasks..(i + 1) * tasks) else {
            break;
        };
        for (j, &b) in row.iter().enumerate() {
            // `b > 0` also drops NaN.
            if b > 0.0 && b <= c {
                pairs.push((b, i as u32, j as u32));
            }
        }
    }
    pairs.sort_unstable_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut taken = vec![false; tasks];
    let mut load = vec![0.0f64; n];
    let mut per_robot = vec![Vec::new(); n];
    let mut awards = 0u64;
    for (b, i, j) in pairs {
        let (i, j) = (i as usize, j as usize);
        let next = load[i] + f64::from(b);
        if !taken[j] && next <= f64::from(capacities[i]) {
            taken[j] = true;
            load[i] = next;
            per_robot[i].push(j as u16);
            awards += 1;
        }
    }
    (Allocation { per_robot }, awards)
}

/// The `auction` method as a [`Policy`] (centralised: it sees every bid).
#[derive(Debug, Clone, Copy, Default)]
pub struct AuctionPolicy;

impl Policy for AuctionPolicy {
    fn name(&self) -> &str {
        "auction"
    }
    fn communication_free(&self) -> bool {
        false
    }
    fn allocate(&self, scn: &ScenarioData) -> Result<(Allocation, RunInfo), PolicyError> {
        let start = std::time::Instant::now();
        let core = scn.core()?;
        for r in &scn.robots {
            r.check(core.world())?;
        }
        let bids = scn.bid_matrix();
        let caps: Vec<f32> = scn.robots.iter().map(|r| r.capacity).collect();
        let (alloc, awards) = sequential_auction(&bids, scn.tasks.len(), &caps);
        let info = RunInfo {
            seconds: start.elapsed().as_secs_f64(),
            messages: Some(cbba_messages(awards, scn.robots.len() as u64)),
            ..RunInfo::default()
        };
        Ok((alloc, info))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiny_hand_made_case() {
        // 2 robots × 3 tasks, capacities 1.0 and 0.6.
        //            t0    t1    t2
        // robot 0:  0.9   0.8   0.3
        // robot 1:  0.7   0.5   0.4
        // Sorted admissible pairs: (0,0) 0.9, (0,1) 0.8, (1,0) 0.7, (1,1) 0.5, (1,2) 0.4,
        // (0,2) 0.3. Awards: (0,0) load 0.9; (0,1) 1.7 > 1.0 no; (1,0) task taken; (1,1)
        // load 0.5; (1,2) 0.9 > 0.6 no; (0,2) 1.2 > 1.0 no. Result r0 = [0], r1 = [1].
        let bids = [0.9, 0.8, 0.3, 0.7, 0.5, 0.4];
        let (a, awards) = sequential_auction(&bids, 3, &[1.0, 0.6]);
        assert_eq!(a.per_robot, vec![vec![0], vec![1]]);
        assert_eq!(awards, 2);
        assert_eq!(cbba_messages(awards, 2), 3 * 2);
    }

    #[test]
    fn bids_above_capacity_are_never_awarded_and_ties_go_to_the_lower_robot() {
        // robot 0 cannot take t0 (1.2 > 1.0) at all; both bid 0.5 on t1: robot 0 wins it.
        let bids = [1.2, 0.5, 0.4, 0.5];
        let (a, _) = sequential_auction(&bids, 2, &[1.0, 1.0]);
        assert_eq!(a.per_robot, vec![vec![1], vec![0]]);
    }

    #[test]
    fn small_preset_is_feasible_and_conflict_free() {
        use crate::metrics::evaluate;
        use crate::scenario::{generate, Domain, Preset, ScenarioParams};
        let p = ScenarioParams::preset(Preset::Small);
        for s in 0..5 {
            let scn = generate(&p, Domain::Eval, 11, s);
            let (a, info) = AuctionPolicy.allocate(&scn).expect("valid scenario");
            let m = evaluate(&scn, &scn.bid_matrix(), &a).expect("feasible");
            assert_eq!(m.conflicts, 0);
            assert!(m.objective <= m.sum_capacity + 1e-9);
            assert!(info.messages.expect("counted") > 0);
        }
    }
}
