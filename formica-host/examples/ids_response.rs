//! A host measurement for `formica-id`'s next step (docs/ids.md §3b): each robot's value of
//! every task against the other robots playing the deal (own tasks by bid, then the others'
//! tasks by bid) on M virtual positions, `v_kj(b) = ∫_0^b Π_{i≠k} F_ij(y) dy` as in `id-br`,
//! but one response to the deal, no sweep. Each robot then fills by `v_kj/b_kj` (or own
//! tasks first); and a second deal for the spare capacity (the task of rank r is also robot
//! (r + shift) mod N's second choice, shift 1 or N/2). On validation scenarios of the
//! training domain:
//! `ids_response SEED SCENARIOS M [small|mid]`.
use formica_core::id_deal::{deal_ranks, owner};
use formica_host::ids::learn::{mid_scale, validation_seed};
use formica_host::ids::IdDealPolicy;
use formica_host::policy::{Allocation, Policy, HOST_MAX_TASKS};
use formica_host::scenario::{generate, Domain, Preset, ScenarioData, ScenarioParams};
use rayon::prelude::*;

/// Indices sorted by `key` descending, ties by index.
fn by_desc(key: &[f32]) -> Vec<usize> {
    let mut o: Vec<usize> = (0..key.len()).collect();
    o.sort_by(|&a, &b| key[b].total_cmp(&key[a]).then(a.cmp(&b)));
    o
}

/// Fills `order` while it fits.
fn fill(order: impl Iterator<Item = usize>, bids: &[f32], cap: f32) -> Vec<u16> {
    let mut load = 0.0f32;
    let mut out = Vec::new();
    for j in order {
        if load + bids[j] <= cap {
            load += bids[j];
            out.push(j as u16);
        }
    }
    out
}

/// The deal-bid fill of a robot with own-task mask `own`.
fn deal_fill(bids: &[f32], own: &[bool], cap: f32) -> Vec<u16> {
    let o = by_desc(bids);
    let first = o.iter().copied().filter(|&j| own[j]);
    let rest = o.iter().copied().filter(|&j| !own[j]);
    fill(first.chain(rest), bids, cap)
}

fn run(scn: &ScenarioData, m: usize) -> anyhow::Result<[f64; 5]> {
    let core = formica_core::Scenario::new(&scn.tasks, scn.world)?;
    let mut rank = Box::new([0u16; HOST_MAX_TASKS]);
    deal_ranks(&core, &mut rank)?;
    let (t, n) = (scn.tasks.len(), scn.robots.len());
    let owners: Vec<u32> = (0..t).map(|j| owner(rank[j], n as u32)).collect();
    let own_of = |i: usize| -> Vec<bool> { owners.iter().map(|&o| o as usize == i).collect() };
    let w = scn.world;
    let cap = scn.robots[0].capacity;
    // atoms[j]: (robot, accepted bid) over the virtual points
    let mut atoms: Vec<Vec<(usize, f32)>> = vec![Vec::new(); t];
    for (px, py) in formica_host::mfe::virtual_positions(m, w.width, w.height) {
        let vb: Vec<f32> = scn
            .tasks
            .iter()
            .map(|task| formica_core::bids::bid(px, py, task, w.eps))
            .collect();
        for i in 0..n {
            for j in deal_fill(&vb, &own_of(i), cap) {
                atoms[usize::from(j)].push((i, vb[usize::from(j)]));
            }
        }
    }
    for a in atoms.iter_mut() {
        a.sort_by(|x, y| x.1.total_cmp(&y.1));
    }
    let bids = scn.bid_matrix();
    let mf = m as f64;
    let mut resp = Vec::with_capacity(n);
    let mut resp_own = Vec::with_capacity(n);
    for k in 0..n {
        let b = &bids[k * t..(k + 1) * t];
        let ratio: Vec<f32> = (0..t)
            .map(|j| {
                // counts of robot i's atoms above y; F_i(y) = 1 − above_i/M
                let mut above = vec![0usize; n];
                for &(i, _) in &atoms[j] {
                    above[i] += 1;
                }
                let prod = |above: &[usize]| -> f64 {
                    (0..n)
                        .filter(|&i| i != k)
                        .map(|i| 1.0 - above[i] as f64 / mf)
                        .product()
                };
                let bj = f64::from(b[j]);
                let (mut v, mut y) = (0.0f64, 0.0f64);
                for &(i, yi) in &atoms[j] {
                    let yi = f64::from(yi);
                    if yi >= bj {
                        break;
                    }
                    if i == k {
                        continue;
                    }
                    v += prod(&above) * (yi - y);
                    y = yi;
                    above[i] -= 1;
                }
                v += prod(&above) * (bj - y).max(0.0);
                if bj > 0.0 {
                    (v / bj) as f32
                } else {
                    0.0
                }
            })
            .collect();
        let cap_k = scn.robots[k].capacity;
        resp.push(fill(by_desc(&ratio).into_iter(), b, cap_k));
        let own = own_of(k);
        let o = by_desc(&ratio);
        let first = o.iter().copied().filter(|&j| own[j]);
        let rest = o.iter().copied().filter(|&j| !own[j]);
        resp_own.push(fill(first.chain(rest), b, cap_k));
    }
    let (deal, _) = IdDealPolicy::default().allocate(scn)?;
    let obj =
        |a: Vec<Vec<u16>>| formica_host::formica::objective(scn, &Allocation { per_robot: a }).0;
    // a second deal for the spare capacity: task of rank r is also robot (r + shift) mod N's
    // second choice; own tasks by bid, then second-choice tasks by bid, then the rest by bid
    let second = |shift: usize| -> Vec<Vec<u16>> {
        (0..n)
            .map(|k| {
                let b = &bids[k * t..(k + 1) * t];
                let o = by_desc(b);
                let own = |j: usize| owners[j] as usize == k;
                let sec = |j: usize| (usize::from(rank[j]) + shift) % n == k;
                let first = o.iter().copied().filter(|&j| own(j));
                let mid = o.iter().copied().filter(|&j| !own(j) && sec(j));
                let rest = o.iter().copied().filter(|&j| !own(j) && !sec(j));
                fill(first.chain(mid).chain(rest), b, scn.robots[k].capacity)
            })
            .collect()
    };
    Ok([
        formica_host::formica::objective(scn, &deal).0,
        obj(resp),
        obj(resp_own),
        obj(second(1)),
        obj(second(n / 2)),
    ])
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let seed: u64 = args[1].parse()?;
    let count: u64 = args[2].parse()?;
    let m: usize = args[3].parse()?;
    let params = match args.get(4).map(String::as_str) {
        Some("mid") => mid_scale(),
        _ => ScenarioParams::preset(Preset::Small),
    };
    let t0 = std::time::Instant::now();
    let rows: Vec<[f64; 5]> = (0..count)
        .into_par_iter()
        .map(|i| {
            run(
                &generate(&params, Domain::Train, validation_seed(seed), i),
                m,
            )
        })
        .collect::<anyhow::Result<_>>()?;
    let mean = |c: usize| rows.iter().map(|r| r[c]).sum::<f64>() / rows.len().max(1) as f64;
    let wins = |c: usize| rows.iter().filter(|r| r[c] > r[0]).count();
    println!(
        "M = {m}, {count} scenarios: id-deal {:.4}; response by v/b {:.4} ({} wins vs id-deal); own first, then v/b {:.4} ({} wins); second deal +1 {:.4} ({} wins), +N/2 {:.4} ({} wins); {:.1} s",
        mean(0),
        mean(1),
        wins(1),
        mean(2),
        wins(2),
        mean(3),
        wins(3),
        mean(4),
        wins(4),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}
