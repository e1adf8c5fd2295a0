//! What the quantised model consists of (docs/weights-format.md, docs/quantization.md): the
//! ordered list of its 21 linear maps, the 26 activation tensors that carry a scale, and the
//! sizes of every blob section, all as functions of the run-time [`Shape`].
//!
//! Two maps of the float model are folded by the exporter (exact in real arithmetic):
//! - `MAB_a`'s query projection of the inducing points, `q_I = W_q I + b_q`, does not depend on
//!   the tasks: it is evaluated in float and stored as quantised constants ("inducing
//!   queries", `M × D` activations per block), needed for the residual `q_I + attention`;
//! - `MAB_a`'s key projection enters only through the scores
//!   `s_{m,h}(x) = q_{I,m,h} · (W_k x + b_k)_h / √(D/H)`, which is linear in x:
//!   `U_{m,h} · x + c_{m,h}` with `U_{m,h} = W_{k,h}ᵀ q_{I,m,h} / √(D/H)`. The constant
//!   `c_{m,h}` is the same for every task and cancels in the softmax over the tasks, so the
//!   `a.score` linear (D → M·H, rows in (m, h) order, bias 0) gives the scores directly, in Q.12
//!   log2 units, and no key vector is ever formed.
//!
//! | id     | linear        | in → out | input tensor        | output tensor   | kind     |
//! |--------|---------------|----------|---------------------|-----------------|----------|
//! | 0      | `embed`       | 5 → D    | features (per-input scales folded into W) | `x0` | plain |
//! | 1+9l   | `isab{l}.a.score` | D → M·H | `x_l`          | scores, Q.12 log2 units | logits |
//! | 2+9l   | `isab{l}.a.value` | D → D | `x_l`            | `isab{l}.a.v`   | plain    |
//! | 3+9l   | `isab{l}.a.ff1`   | D → F | `isab{l}.a.h`    | `isab{l}.a.u`   | relu     |
//! | 4+9l   | `isab{l}.a.ff2`   | F → D | `isab{l}.a.u`    | `isab{l}.a.out` | residual `a.h` |
//! | 5+9l   | `isab{l}.b.key`   | D → D | `isab{l}.a.out`  | `isab{l}.b.k`   | plain    |
//! | 6+9l   | `isab{l}.b.value` | D → D | `isab{l}.a.out`  | `isab{l}.b.v`   | plain    |
//! | 7+9l   | `isab{l}.b.query` | D → D | `x_l`            | `isab{l}.b.q`   | plain    |
//! | 8+9l   | `isab{l}.b.ff1`   | D → F | `isab{l}.b.h`    | `isab{l}.b.u`   | relu     |
//! | 9+9l   | `isab{l}.b.ff2`   | F → D | `isab{l}.b.u`    | `isab{l}.b.out` = `x_{l+1}` | residual `b.h` |
//! | 19     | `head1`       | D → G    | `x_2`               | `head.u`        | relu     |
//! | 20     | `head2`       | G → 64   | `head.u`            | logits, Q.12 log2 units | logits |
//!
//! `x_0` is `x0`, `x_1` is `isab0.b.out`, `x_2` is `isab1.b.out`.

use crate::grid::BINS;
use crate::model::{LinearLayout, Shape, INPUTS, LAYERS};

/// Linear maps per ISAB block.
pub const BLOCK_LINEARS: usize = 9;
/// Linear maps of the quantised model.
pub const LINEARS: usize = 1 + BLOCK_LINEARS * LAYERS + 2;
/// Activation tensors per ISAB block that carry a scale.
pub const BLOCK_TENSORS: usize = 12;
/// Activation tensors with a scale: `x0`, 12 per block, `head.u`.
pub const ACT_TENSORS: usize = 1 + BLOCK_TENSORS * LAYERS + 1;

/// Id of the embedding.
pub const EMBED: usize = 0;
/// Id of the first head layer.
pub const HEAD1: usize = 1 + BLOCK_LINEARS * LAYERS;
/// Id of the logit layer.
pub const HEAD2: usize = HEAD1 + 1;

/// Offsets of a block's linears from `1 + 9·l`.
pub mod op {
    /// `MAB_a` scores of the tasks (key projection folded with the inducing queries).
    pub const A_SCORE: usize = 0;
    /// `MAB_a` value projection of the tasks.
    pub const A_VALUE: usize = 1;
    /// `MAB_a` feed-forward, first layer.
    pub const A_FF1: usize = 2;
    /// `MAB_a` feed-forward, second layer (+ residual).
    pub const A_FF2: usize = 3;
    /// `MAB_b` key projection of the summary.
    pub const B_KEY: usize = 4;
    /// `MAB_b` value projection of the summary.
    pub const B_VALUE: usize = 5;
    /// `MAB_b` query projection of a task.
    pub const B_QUERY: usize = 6;
    /// `MAB_b` feed-forward, first layer.
    pub const B_FF1: usize = 7;
    /// `MAB_b` feed-forward, second layer (+ residual).
    pub const B_FF2: usize = 8;
}

/// Offsets of a block's activation tensors from `1 + 12·l`.
pub mod act {
    /// Task keys of `MAB_a` (recorded by calibration; unused by the folded scores, scale 1).
    pub const A_K: usize = 0;
    /// Task values of `MAB_a`.
    pub const A_V: usize = 1;
    /// Inducing queries (constants).
    pub const A_Q: usize = 2;
    /// `q_I + attention`.
    pub const A_H: usize = 3;
    /// `relu(ff1)`.
    pub const A_U: usize = 4;
    /// The summary `MAB_a(I, X)`.
    pub const A_OUT: usize = 5;
    /// Summary keys (state).
    pub const B_K: usize = 6;
    /// Summary values (state).
    pub const B_V: usize = 7;
    /// Task queries of `MAB_b`.
    pub const B_Q: usize = 8;
    /// `q + attention`.
    pub const B_H: usize = 9;
    /// `relu(ff1)`.
    pub const B_U: usize = 10;
    /// The block's output `x_{l+1}`.
    pub const B_OUT: usize = 11;
}

/// Id of the linear `op` of block `layer`.
pub const fn block_linear(layer: usize, op: usize) -> usize {
    1 + BLOCK_LINEARS * layer + op
}

/// Index of the activation tensor `t` of block `layer`.
pub const fn block_tensor(layer: usize, t: usize) -> usize {
    1 + BLOCK_TENSORS * layer + t
}

/// Index of `x0`.
pub const X0: usize = 0;
/// Index of `head.u`.
pub const HEAD_U: usize = ACT_TENSORS - 1;

/// Index of the tensor that feeds block `layer` (`x_l`).
pub const fn block_input(layer: usize) -> usize {
    if layer == 0 {
        X0
    } else {
        block_tensor(layer - 1, act::B_OUT)
    }
}

/// What follows a linear's accumulator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kind {
    /// Requantise to the output tensor.
    Plain,
    /// Requantise, then clamp at 0.
    Relu,
    /// Add the residual input (a second requantisation term) and requantise once.
    Residual,
    /// Requantise to Q.12 log2 units (i32), no activation type (logits and scores).
    Logits,
}

/// One linear map of the quantised model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct LinearSpec {
    /// Input width I.
    pub inputs: usize,
    /// Output width O.
    pub outputs: usize,
    /// What follows the accumulator.
    pub kind: Kind,
    /// Activation tensor of the input (`None` for the features).
    pub input: Option<usize>,
    /// Activation tensor of the output (`None` for the logits).
    pub output: Option<usize>,
    /// Activation tensor of the residual term (kind [`Kind::Residual`] only).
    pub residual: Option<usize>,
}

impl LinearSpec {
    /// Bytes of the i8 weights (`O · I`).
    pub const fn weight_bytes(&self) -> usize {
        self.inputs * self.outputs
    }
    /// Bytes of an i32 or u32 per-channel section (`4 · O`).
    pub const fn word_bytes(&self) -> usize {
        4 * self.outputs
    }
    /// Bytes of the residual multipliers (`4 · O` for [`Kind::Residual`], else 0).
    pub const fn residual_bytes(&self) -> usize {
        match self.kind {
            Kind::Residual => 4 * self.outputs,
            _ => 0,
        }
    }
}

/// The linear `id` of a model of `shape` (`None` for `id ≥ LINEARS`).
pub fn linear_spec(shape: &Shape, id: usize) -> Option<LinearSpec> {
    let (d, f, g, mh) = (
        shape.dim as usize,
        shape.ff as usize,
        shape.head_hidden as usize,
        shape.inducing as usize * shape.heads as usize,
    );
    let spec = |inputs, outputs, kind, input, output, residual| LinearSpec {
        inputs,
        outputs,
        kind,
        input,
        output,
        residual,
    };
    if id == EMBED {
        return Some(spec(INPUTS, d, Kind::Plain, None, Some(X0), None));
    }
    if id == HEAD1 {
        let x2 = block_tensor(LAYERS - 1, act::B_OUT);
        return Some(spec(d, g, Kind::Relu, Some(x2), Some(HEAD_U), None));
    }
    if id == HEAD2 {
        return Some(spec(g, BINS, Kind::Logits, Some(HEAD_U), None, None));
    }
    if id >= LINEARS {
        return None;
    }
    let layer = (id - 1) / BLOCK_LINEARS;
    let t = |k| Some(block_tensor(layer, k));
    let x = Some(block_input(layer));
    Some(match (id - 1) % BLOCK_LINEARS {
        op::A_SCORE => spec(d, mh, Kind::Logits, x, None, None),
        op::A_VALUE => spec(d, d, Kind::Plain, x, t(act::A_V), None),
        op::A_FF1 => spec(d, f, Kind::Relu, t(act::A_H), t(act::A_U), None),
        op::A_FF2 => spec(
            f,
            d,
            Kind::Residual,
            t(act::A_U),
            t(act::A_OUT),
            t(act::A_H),
        ),
        op::B_KEY => spec(d, d, Kind::Plain, t(act::A_OUT), t(act::B_K), None),
        op::B_VALUE => spec(d, d, Kind::Plain, t(act::A_OUT), t(act::B_V), None),
        op::B_QUERY => spec(d, d, Kind::Plain, x, t(act::B_Q), None),
        op::B_FF1 => spec(d, f, Kind::Relu, t(act::B_H), t(act::B_U), None),
        _ => spec(
            f,
            d,
            Kind::Residual,
            t(act::B_U),
            t(act::B_OUT),
            t(act::B_H),
        ),
    })
}

/// Where the float weights of linear `id` sit in the float model's flat layout
/// ([`Shape::layout`]); `None` for `id ≥ LINEARS` and for the folded `a.score` linears (the
/// exporter derives them from the key projection and the inducing queries).
pub fn float_source(shape: &Shape, id: usize) -> Option<LinearLayout> {
    let l = shape.layout();
    if id == EMBED {
        return Some(l.embed);
    }
    if id == HEAD1 {
        return Some(l.head1);
    }
    if id == HEAD2 {
        return Some(l.head2);
    }
    if id >= LINEARS {
        return None;
    }
    let isab = l.isab.get((id - 1) / BLOCK_LINEARS)?;
    Some(match (id - 1) % BLOCK_LINEARS {
        op::A_SCORE => return None,
        op::A_VALUE => isab.a.value,
        op::A_FF1 => isab.a.ff1,
        op::A_FF2 => isab.a.ff2,
        op::B_KEY => isab.b.key,
        op::B_VALUE => isab.b.value,
        op::B_QUERY => isab.b.query,
        op::B_FF1 => isab.b.ff1,
        _ => isab.b.ff2,
    })
}

/// Names of the linears, by id.
pub static LINEAR_NAMES: [&str; LINEARS] = [
    "embed",
    "isab0.a.score",
    "isab0.a.value",
    "isab0.a.ff1",
    "isab0.a.ff2",
    "isab0.b.key",
    "isab0.b.value",
    "isab0.b.query",
    "isab0.b.ff1",
    "isab0.b.ff2",
    "isab1.a.score",
    "isab1.a.value",
    "isab1.a.ff1",
    "isab1.a.ff2",
    "isab1.b.key",
    "isab1.b.value",
    "isab1.b.query",
    "isab1.b.ff1",
    "isab1.b.ff2",
    "head1",
    "head2",
];

/// Names of the activation tensors, by index.
pub static TENSOR_NAMES: [&str; ACT_TENSORS] = [
    "x0",
    "isab0.a.k",
    "isab0.a.v",
    "isab0.a.q",
    "isab0.a.h",
    "isab0.a.u",
    "isab0.a.out",
    "isab0.b.k",
    "isab0.b.v",
    "isab0.b.q",
    "isab0.b.h",
    "isab0.b.u",
    "isab0.b.out",
    "isab1.a.k",
    "isab1.a.v",
    "isab1.a.q",
    "isab1.a.h",
    "isab1.a.u",
    "isab1.a.out",
    "isab1.b.k",
    "isab1.b.v",
    "isab1.b.q",
    "isab1.b.h",
    "isab1.b.u",
    "isab1.b.out",
    "head.u",
];

/// Name of linear `id` (`"?"` out of range).
pub fn linear_name(id: usize) -> &'static str {
    LINEAR_NAMES.get(id).copied().unwrap_or("?")
}

/// Name of activation tensor `t` (`"?"` out of range).
pub fn tensor_name(t: usize) -> &'static str {
    TENSOR_NAMES.get(t).copied().unwrap_or("?")
}

const _: () = assert!(LAYERS == 2 && LINEARS == 21 && ACT_TENSORS == 26);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ROBOT_SHAPE;

    #[test]
    fn specs_chain_tensors_and_match_the_float_layout() {
        for id in 0..LINEARS {
            let s = linear_spec(&ROBOT_SHAPE, id).unwrap();
            match float_source(&ROBOT_SHAPE, id) {
                Some(f) => assert_eq!(
                    (s.inputs, s.outputs),
                    (f.inputs, f.outputs),
                    "{}",
                    linear_name(id)
                ),
                None => {
                    // the folded scores: D → M·H, in Q.12 log2 units
                    assert_eq!((s.inputs, s.outputs), (8, 16), "{}", linear_name(id));
                    assert_eq!(s.kind, Kind::Logits);
                    assert_eq!((id - 1) % BLOCK_LINEARS, op::A_SCORE);
                }
            }
        }
        assert_eq!(linear_name(block_linear(0, op::A_SCORE)), "isab0.a.score");
        assert!(linear_spec(&ROBOT_SHAPE, LINEARS).is_none());
        // the names follow the id arithmetic
        assert_eq!(linear_name(block_linear(1, op::B_FF2)), "isab1.b.ff2");
        assert_eq!(tensor_name(block_tensor(1, act::B_OUT)), "isab1.b.out");
        assert_eq!(tensor_name(block_input(1)), "isab0.b.out");
        assert_eq!(tensor_name(HEAD_U), "head.u");
        // a block's FF1 reads what its attention wrote, FF2 adds it back
        let ff2 = linear_spec(&ROBOT_SHAPE, block_linear(0, op::A_FF2)).unwrap();
        assert_eq!(ff2.residual, Some(block_tensor(0, act::A_H)));
        assert_eq!(ff2.residual_bytes(), 32);
    }
}
