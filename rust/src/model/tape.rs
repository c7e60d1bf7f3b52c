//! A straight-line program read from a casadi `SX` function: evaluated on any
//! [`Scalar`] (forward derivatives for free) and differentiated in reverse
//! (its vector-Jacobian product).
//!
//! casadi lists an `SX` function's algorithm as instructions on a work vector
//! whose slots it reuses. The tape renames them to single assignment, so that
//! slot `i` holds the value of instruction `i` (a product fused into the one
//! sum that uses it excepted) and the reverse sweep can read every operand it
//! needs. An operation the tape does not implement is an error
//! at construction, naming it; it never evaluates to a wrong result.

use super::Scalar;
use crate::error::{FimError, Result};

/// A smooth or piecewise function of one operand.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Unary {
    Neg,
    Sq,
    Twice,
    Inv,
    Sqrt,
    Exp,
    Log,
    Log1p,
    Expm1,
    Sin,
    Cos,
    Tan,
    Asin,
    Acos,
    Atan,
    Sinh,
    Cosh,
    Tanh,
    Asinh,
    Acosh,
    Atanh,
    Fabs,
    Sign,
    Floor,
    Ceil,
    Not,
    /// `x^c` for a constant exponent `c`.
    Powc(f64),
}

/// A function of two operands.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Binary {
    Add,
    Sub,
    Mul,
    Div,
    Pow,
    Atan2,
    Fmin,
    Fmax,
    Hypot,
    Copysign,
    /// `a != 0 ? b : 0`.
    IfElseZero,
    Lt,
    Le,
    Eq,
    Ne,
    And,
    Or,
}

/// One single-assignment instruction; operands are earlier slots.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Instr {
    Const(f64),
    /// Entry `nz` of argument `arg` (0: x, 1: u, 2: θ).
    Input {
        arg: usize,
        nz: usize,
    },
    Unary(Unary, usize),
    Binary(Binary, usize, usize),
}

/// One casadi instruction as the Python layer reads it.
#[derive(Clone, Debug, PartialEq)]
pub struct RawInstr {
    /// casadi's operation name without the `OP_` prefix (`"SIN"`, `"MUL"`, ...).
    pub op: String,
    pub inputs: Vec<usize>,
    pub outputs: Vec<usize>,
    pub constant: f64,
}

/// The tape of `y = f(a₀, a₁, a₂)` with dense vector arguments and output.
///
/// The instructions are ordered inputs first, then constants, then the
/// operations (a topological order like casadi's, whose values it keeps bit
/// for bit): the interpreter copies the inputs and constants in two plain
/// loops and dispatches only on the operations, each by one jump ([`Op`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Tape {
    sizes: [usize; 3],
    instr: Vec<Instr>,
    /// Slot of each output entry (`None`: structurally zero).
    outputs: Vec<Option<usize>>,
    /// `(argument, entry)` of the input slots `0..inputs.len()`.
    inputs: Vec<(usize, usize)>,
    /// Values of the constant slots that follow the inputs.
    consts: Vec<f64>,
    /// The operations, each with the slot it writes (`dst`): the instructions
    /// after the inputs and constants, a product used once by a sum or a
    /// difference fused into it ([`Op::MulAdd`], ...), so its slot is not written.
    ops: Vec<Op>,
    dst: Vec<u32>,
}

/// An operation of the interpreter: the frequent arithmetic of casadi's
/// listings as variants of their own, so that each instruction costs one
/// dispatch, and the others through [`Unary`] and [`Binary`]. Operands are
/// slots.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Op {
    /// `a · b + c`, from a sum with a product used nowhere else (the same value
    /// as the two instructions: no fused rounding).
    MulAdd(u32, u32, u32),
    /// `a · b − c`.
    MulSub(u32, u32, u32),
    /// `c − a · b`.
    SubMul(u32, u32, u32),
    Add(u32, u32),
    Sub(u32, u32),
    Mul(u32, u32),
    Div(u32, u32),
    Neg(u32),
    Sq(u32),
    Twice(u32),
    Unary(Unary, u32),
    Binary(Binary, u32, u32),
}

impl Op {
    fn of(ins: Instr) -> Self {
        let s = |a: usize| a as u32;
        match ins {
            Instr::Unary(Unary::Neg, a) => Op::Neg(s(a)),
            Instr::Unary(Unary::Sq, a) => Op::Sq(s(a)),
            Instr::Unary(Unary::Twice, a) => Op::Twice(s(a)),
            Instr::Unary(op, a) => Op::Unary(op, s(a)),
            Instr::Binary(Binary::Add, a, b) => Op::Add(s(a), s(b)),
            Instr::Binary(Binary::Sub, a, b) => Op::Sub(s(a), s(b)),
            Instr::Binary(Binary::Mul, a, b) => Op::Mul(s(a), s(b)),
            Instr::Binary(Binary::Div, a, b) => Op::Div(s(a), s(b)),
            Instr::Binary(op, a, b) => Op::Binary(op, s(a), s(b)),
            Instr::Const(_) | Instr::Input { .. } => unreachable!("not an operation"),
        }
    }
}

fn unary(op: &str) -> Option<Unary> {
    use Unary::*;
    Some(match op {
        "NEG" => Neg,
        "SQ" => Sq,
        "TWICE" => Twice,
        "INV" => Inv,
        "SQRT" => Sqrt,
        "EXP" => Exp,
        "LOG" => Log,
        "LOG1P" => Log1p,
        "EXPM1" => Expm1,
        "SIN" => Sin,
        "COS" => Cos,
        "TAN" => Tan,
        "ASIN" => Asin,
        "ACOS" => Acos,
        "ATAN" => Atan,
        "SINH" => Sinh,
        "COSH" => Cosh,
        "TANH" => Tanh,
        "ASINH" => Asinh,
        "ACOSH" => Acosh,
        "ATANH" => Atanh,
        "FABS" => Fabs,
        "SIGN" => Sign,
        "FLOOR" => Floor,
        "CEIL" => Ceil,
        "NOT" => Not,
        _ => return None,
    })
}

fn binary(op: &str) -> Option<Binary> {
    use Binary::*;
    Some(match op {
        "ADD" => Add,
        "SUB" => Sub,
        "MUL" => Mul,
        "DIV" => Div,
        "POW" | "CONSTPOW" => Pow,
        "ATAN2" => Atan2,
        "FMIN" => Fmin,
        "FMAX" => Fmax,
        "HYPOT" => Hypot,
        "COPYSIGN" => Copysign,
        "IF_ELSE_ZERO" => IfElseZero,
        "LT" => Lt,
        "LE" => Le,
        "EQ" => Eq,
        "NE" => Ne,
        "AND" => And,
        "OR" => Or,
        _ => return None,
    })
}

/// The operations [`Tape::from_casadi`] accepts (casadi names without `OP_`).
pub const SUPPORTED: &[&str] = &[
    "CONST",
    "INPUT",
    "OUTPUT",
    "ASSIGN",
    "NEG",
    "SQ",
    "TWICE",
    "INV",
    "SQRT",
    "EXP",
    "LOG",
    "LOG1P",
    "EXPM1",
    "SIN",
    "COS",
    "TAN",
    "ASIN",
    "ACOS",
    "ATAN",
    "SINH",
    "COSH",
    "TANH",
    "ASINH",
    "ACOSH",
    "ATANH",
    "FABS",
    "SIGN",
    "FLOOR",
    "CEIL",
    "NOT",
    "ADD",
    "SUB",
    "MUL",
    "DIV",
    "POW",
    "CONSTPOW",
    "ATAN2",
    "FMIN",
    "FMAX",
    "HYPOT",
    "COPYSIGN",
    "IF_ELSE_ZERO",
    "LT",
    "LE",
    "EQ",
    "NE",
    "AND",
    "OR",
];

impl Tape {
    /// Read casadi's instruction list of a function with three dense vector
    /// arguments of the given sizes and one dense vector output of `n_out`.
    pub fn from_casadi(sizes: [usize; 3], n_out: usize, raw: &[RawInstr]) -> Result<Self> {
        let mut slot_of_work: Vec<Option<usize>> = Vec::new();
        let mut instr: Vec<Instr> = Vec::with_capacity(raw.len());
        let mut outputs = vec![None; n_out];
        let operand = |map: &Vec<Option<usize>>, w: usize, k: usize| -> Result<usize> {
            map.get(w).copied().flatten().ok_or_else(|| {
                FimError::value(
                    format!("instruction {k}"),
                    "operands written by earlier instructions",
                    format!("work slot {w} read before it is written"),
                )
            })
        };
        for (k, r) in raw.iter().enumerate() {
            let bad_arity = || {
                FimError::value(
                    format!("instruction {k} ({})", r.op),
                    "casadi's operand layout",
                    format!("inputs {:?}, outputs {:?}", r.inputs, r.outputs),
                )
            };
            let new = match r.op.as_str() {
                "OUTPUT" => {
                    let (&w, &[o, nz]) = (r.inputs.first().ok_or_else(bad_arity)?, &r.outputs[..])
                    else {
                        return Err(bad_arity());
                    };
                    if o != 0 || nz >= n_out {
                        return Err(FimError::value(
                            format!("instruction {k} (OUTPUT)"),
                            format!("output 0, entry < {n_out}"),
                            format!("output {o}, entry {nz}"),
                        ));
                    }
                    outputs[nz] = Some(operand(&slot_of_work, w, k)?);
                    continue;
                }
                "ASSIGN" => {
                    let (&a, &w) = (
                        r.inputs.first().ok_or_else(bad_arity)?,
                        r.outputs.first().ok_or_else(bad_arity)?,
                    );
                    let s = operand(&slot_of_work, a, k)?;
                    set(&mut slot_of_work, w, s);
                    continue;
                }
                "CONST" => Instr::Const(r.constant),
                "INPUT" => {
                    let &[arg, nz] = &r.inputs[..] else {
                        return Err(bad_arity());
                    };
                    if arg > 2 || nz >= sizes[arg] {
                        return Err(FimError::value(
                            format!("instruction {k} (INPUT)"),
                            format!(
                                "an entry of x ({}), u ({}) or theta ({})",
                                sizes[0], sizes[1], sizes[2]
                            ),
                            format!("argument {arg}, entry {nz}"),
                        ));
                    }
                    Instr::Input { arg, nz }
                }
                op => {
                    if let Some(u) = unary(op) {
                        let a =
                            operand(&slot_of_work, *r.inputs.first().ok_or_else(bad_arity)?, k)?;
                        Instr::Unary(u, a)
                    } else if let Some(b) = binary(op) {
                        let &[wa, wb] = &r.inputs[..] else {
                            return Err(bad_arity());
                        };
                        let (a, c) = (
                            operand(&slot_of_work, wa, k)?,
                            operand(&slot_of_work, wb, k)?,
                        );
                        match (b, instr[c]) {
                            // x^c with a constant exponent: defined for negative x too.
                            (Binary::Pow, Instr::Const(e)) => Instr::Unary(Unary::Powc(e), a),
                            (Binary::Pow, _) if op == "CONSTPOW" => {
                                return Err(FimError::value(
                                    format!("instruction {k} (CONSTPOW)"),
                                    "a constant exponent",
                                    "an expression",
                                ))
                            }
                            _ => Instr::Binary(b, a, c),
                        }
                    } else {
                        return Err(FimError::value(
                            format!("instruction {k}"),
                            format!(
                                "an operation fimrs's tape supports ({})",
                                SUPPORTED.join(", ")
                            ),
                            format!("OP_{op}"),
                        ));
                    }
                }
            };
            let w = *r.outputs.first().ok_or_else(bad_arity)?;
            set(&mut slot_of_work, w, instr.len());
            instr.push(new);
        }
        Ok(Self::new(sizes, instr, outputs))
    }

    /// The tape of the single-assignment program `instr` (operands are earlier
    /// instructions) with outputs at the slots `outputs`, reordered inputs
    /// first, constants next, operations last.
    fn new(sizes: [usize; 3], instr: Vec<Instr>, outputs: Vec<Option<usize>>) -> Self {
        let lead = |i: &Instr| matches!(i, Instr::Input { .. } | Instr::Const(_));
        let order: Vec<usize> = (0..instr.len())
            .filter(|&i| matches!(instr[i], Instr::Input { .. }))
            .chain((0..instr.len()).filter(|&i| matches!(instr[i], Instr::Const(_))))
            .chain((0..instr.len()).filter(|&i| !lead(&instr[i])))
            .collect();
        let mut slot = vec![0; instr.len()];
        for (new, &old) in order.iter().enumerate() {
            slot[old] = new;
        }
        let renamed: Vec<Instr> = order
            .iter()
            .map(|&i| match instr[i] {
                Instr::Unary(op, a) => Instr::Unary(op, slot[a]),
                Instr::Binary(op, a, b) => Instr::Binary(op, slot[a], slot[b]),
                other => other,
            })
            .collect();
        let inputs: Vec<(usize, usize)> = renamed
            .iter()
            .filter_map(|i| match *i {
                Instr::Input { arg, nz } => Some((arg, nz)),
                _ => None,
            })
            .collect();
        let consts: Vec<f64> = renamed
            .iter()
            .filter_map(|i| match *i {
                Instr::Const(c) => Some(c),
                _ => None,
            })
            .collect();
        let outputs: Vec<Option<usize>> = outputs.into_iter().map(|o| o.map(|s| slot[s])).collect();
        let (ops, dst) = fuse(&renamed, &outputs, inputs.len() + consts.len());
        Self {
            sizes,
            outputs,
            instr: renamed,
            inputs,
            consts,
            ops,
            dst,
        }
    }

    /// Read a tape saved as JSON: `{"sizes": [nx, nu, nθ], "n_out": n,
    /// "instructions": [[op, inputs, outputs, constant], ...]}` (the format of
    /// `benches/make_tape_fixtures.py`), so that a model runs without casadi.
    pub fn from_json(text: &str) -> Result<Self> {
        let bad = |why: String| FimError::value("tape JSON", "sizes, n_out and instructions", why);
        let v: serde_json::Value = serde_json::from_str(text).map_err(|e| bad(e.to_string()))?;
        let ints = |a: &serde_json::Value, what: &str| -> Result<Vec<usize>> {
            a.as_array()
                .ok_or_else(|| bad(format!("{what} is not a list")))?
                .iter()
                .map(|x| x.as_u64().map(|n| n as usize))
                .collect::<Option<Vec<usize>>>()
                .ok_or_else(|| bad(format!("{what} holds a non-integer")))
        };
        let sizes = ints(&v["sizes"], "sizes")?;
        let [nx, nu, np] = sizes[..] else {
            return Err(bad(format!("sizes has {} entries", sizes.len())));
        };
        let n_out = v["n_out"]
            .as_u64()
            .ok_or_else(|| bad("no integer n_out".into()))? as usize;
        let list = v["instructions"]
            .as_array()
            .ok_or_else(|| bad("no instruction list".into()))?;
        let raw = list
            .iter()
            .enumerate()
            .map(|(k, i)| {
                Ok(RawInstr {
                    op: i[0]
                        .as_str()
                        .ok_or_else(|| bad(format!("instruction {k} has no op")))?
                        .into(),
                    inputs: ints(&i[1], "inputs")?,
                    outputs: ints(&i[2], "outputs")?,
                    constant: i[3].as_f64().unwrap_or(0.0),
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Self::from_casadi([nx, nu, np], n_out, &raw)
    }

    /// Argument sizes `[nx, nu, nθ]`.
    pub fn sizes(&self) -> [usize; 3] {
        self.sizes
    }
    /// Output size.
    pub fn n_out(&self) -> usize {
        self.outputs.len()
    }
    /// Number of instructions.
    pub fn len(&self) -> usize {
        self.instr.len()
    }
    pub fn is_empty(&self) -> bool {
        self.instr.is_empty()
    }

    /// Which entries of each argument reach an output (structurally).
    pub fn used_inputs(&self) -> [Vec<bool>; 3] {
        let mut live = vec![false; self.instr.len()];
        self.outputs.iter().flatten().for_each(|&s| live[s] = true);
        let mut used = self.sizes.map(|n| vec![false; n]);
        for i in (0..self.instr.len()).rev() {
            if !live[i] {
                continue;
            }
            match self.instr[i] {
                Instr::Const(_) => {}
                Instr::Input { arg, nz } => used[arg][nz] = true,
                Instr::Unary(_, a) => live[a] = true,
                Instr::Binary(_, a, b) => {
                    live[a] = true;
                    live[b] = true;
                }
            }
        }
        used
    }

    /// Whether the tape selects between branches (`fmin`, `fmax`, comparisons,
    /// `if_else`): its derivatives may then vanish at a point and not nearby.
    pub fn has_branches(&self) -> bool {
        use Binary::*;
        self.instr.iter().any(|i| match i {
            Instr::Binary(op, _, _) => {
                matches!(op, Fmin | Fmax | IfElseZero | Lt | Le | Eq | Ne | And | Or)
            }
            Instr::Unary(op, _) => matches!(op, Unary::Not),
            _ => false,
        })
    }

    /// Forward sweep: every slot's value into `work` (resized to [`Self::len`]).
    #[inline(always)]
    pub fn forward<T: Scalar>(&self, args: [&[T]; 3], work: &mut Vec<T>) {
        work.resize(self.instr.len(), T::zero());
        self.forward_into(args, work);
    }

    /// Forward sweep into `work` (at least [`Self::len`] values): slot `i`
    /// receives the value of instruction `i` (the slot of a product fused into
    /// a sum is left as it was).
    #[inline(always)]
    pub fn forward_into<T: Scalar>(&self, args: [&[T]; 3], work: &mut [T]) {
        let ni = self.inputs.len();
        for (v, &(arg, nz)) in work.iter_mut().zip(&self.inputs) {
            *v = args[arg][nz];
        }
        for (v, &c) in work[ni..].iter_mut().zip(&self.consts) {
            *v = T::from(c);
        }
        for (op, &d) in self.ops.iter().zip(&self.dst) {
            let w = |a: u32| work[a as usize];
            let v = match *op {
                Op::MulAdd(a, b, c) => w(a) * w(b) + w(c),
                Op::MulSub(a, b, c) => w(a) * w(b) - w(c),
                Op::SubMul(a, b, c) => w(c) - w(a) * w(b),
                Op::Add(a, b) => w(a) + w(b),
                Op::Sub(a, b) => w(a) - w(b),
                Op::Mul(a, b) => w(a) * w(b),
                Op::Div(a, b) => w(a) / w(b),
                Op::Neg(a) => -w(a),
                Op::Sq(a) => {
                    let v = w(a);
                    v * v
                }
                Op::Twice(a) => w(a) * 2.0,
                Op::Unary(op, a) => apply_unary(op, w(a)),
                Op::Binary(op, a, b) => apply_binary(op, w(a), w(b)),
            };
            work[d as usize] = v;
        }
    }

    /// `y = f(args)` into `out`.
    #[inline(always)]
    pub fn eval<T: Scalar>(&self, args: [&[T]; 3], out: &mut [T], work: &mut Vec<T>) {
        self.forward(args, work);
        self.outputs_of(work, out);
    }

    /// The outputs `y` of a forward sweep's values `work`, into `out`.
    #[inline(always)]
    pub fn outputs_of<T: Scalar>(&self, work: &[T], out: &mut [T]) {
        for (o, s) in out.iter_mut().zip(&self.outputs) {
            *o = s.map_or(T::zero(), |s| work[s]);
        }
    }

    /// Vector-Jacobian product: adds `λᵀ ∂f/∂aᵢ` to `grads[i]` (one reverse
    /// sweep after a forward one; `work` and `adj` are scratch).
    pub fn vjp<T: Scalar>(
        &self,
        args: [&[T]; 3],
        lambda: &[T],
        grads: [&mut [T]; 3],
        work: &mut Vec<T>,
        adj: &mut Vec<T>,
    ) {
        self.forward(args, work);
        adj.clear();
        adj.resize(self.instr.len(), T::zero());
        self.reverse(work, lambda, grads, adj);
    }

    /// Reverse sweep at the point whose forward sweep left the values `work`:
    /// adds `λᵀ ∂f/∂aᵢ` to `grads[i]`. `adj` (at least [`Self::len`] values)
    /// must be all zeros, and is left so: each adjoint is cleared as it is
    /// consumed, which spares clearing the whole buffer per call.
    #[inline(always)]
    pub fn reverse<T: Scalar>(
        &self,
        work: &[T],
        lambda: &[T],
        grads: [&mut [T]; 3],
        adj: &mut [T],
    ) {
        for (l, s) in lambda.iter().zip(&self.outputs) {
            if let Some(s) = *s {
                adj[s] += *l;
            }
        }
        for (op, &d) in self.ops.iter().zip(&self.dst).rev() {
            let i = d as usize;
            let bar = std::mem::replace(&mut adj[i], T::zero());
            let w = |a: u32| work[a as usize];
            // the linear operations without their unit partials (the same values:
            // `bar · 1` is `bar`), which dominate casadi's listings
            match *op {
                Op::MulAdd(a, b, c) => {
                    let (wa, wb) = (w(a), w(b));
                    adj[a as usize] += bar * wb;
                    adj[b as usize] += bar * wa;
                    adj[c as usize] += bar;
                }
                Op::MulSub(a, b, c) => {
                    let (wa, wb) = (w(a), w(b));
                    adj[a as usize] += bar * wb;
                    adj[b as usize] += bar * wa;
                    adj[c as usize] -= bar;
                }
                Op::SubMul(a, b, c) => {
                    let (wa, wb) = (w(a), w(b));
                    adj[c as usize] += bar;
                    adj[a as usize] -= bar * wb;
                    adj[b as usize] -= bar * wa;
                }
                Op::Add(a, b) => {
                    adj[a as usize] += bar;
                    adj[b as usize] += bar;
                }
                Op::Sub(a, b) => {
                    adj[a as usize] += bar;
                    adj[b as usize] -= bar;
                }
                Op::Mul(a, b) => {
                    let (wa, wb) = (w(a), w(b));
                    adj[a as usize] += bar * wb;
                    adj[b as usize] += bar * wa;
                }
                Op::Div(a, b) => {
                    let r = w(b).recip();
                    adj[a as usize] += bar * r;
                    adj[b as usize] += bar * -(work[i] * r);
                }
                Op::Neg(a) => adj[a as usize] -= bar,
                Op::Sq(a) => adj[a as usize] += bar * (w(a) * 2.0),
                Op::Twice(a) => adj[a as usize] += bar * 2.0,
                Op::Unary(op, a) => {
                    let d = unary_partial(op, w(a), work[i]);
                    adj[a as usize] += bar * d;
                }
                Op::Binary(op, a, b) => {
                    let (da, db) = binary_partials(op, w(a), w(b), work[i]);
                    adj[a as usize] += bar * da;
                    adj[b as usize] += bar * db;
                }
            }
        }
        let [gx, gu, gt] = grads;
        let g: [&mut [T]; 3] = [gx, gu, gt];
        for (&(arg, nz), bar) in self.inputs.iter().zip(adj.iter_mut()) {
            g[arg][nz] += std::mem::replace(bar, T::zero());
        }
        // the constants' adjoints (never read)
        let ni = self.inputs.len();
        adj[ni..ni + self.consts.len()]
            .iter_mut()
            .for_each(|a| *a = T::zero());
    }
}

/// The interpreter's operations of the re-ordered program `instr` (its first
/// `lead` instructions the inputs and constants) and the slot each writes: a
/// sum or difference one of whose operands is a product used nowhere else
/// (not by another instruction, not as an output) absorbs that product.
fn fuse(instr: &[Instr], outputs: &[Option<usize>], lead: usize) -> (Vec<Op>, Vec<u32>) {
    let mut uses = vec![0usize; instr.len()];
    for i in instr {
        match *i {
            Instr::Unary(_, a) => uses[a] += 1,
            Instr::Binary(_, a, b) => {
                uses[a] += 1;
                uses[b] += 1;
            }
            _ => {}
        }
    }
    outputs.iter().flatten().for_each(|&s| uses[s] += 1);
    let product = |s: usize| match instr[s] {
        Instr::Binary(Binary::Mul, a, b) if uses[s] == 1 => Some((a as u32, b as u32)),
        _ => None,
    };
    let mut absorbed = vec![false; instr.len()];
    let mut fused: Vec<Option<Op>> = vec![None; instr.len()];
    for (i, ins) in instr.iter().enumerate().skip(lead) {
        let op = match *ins {
            Instr::Binary(Binary::Add, x, y) => match (product(y), product(x)) {
                (Some((a, b)), _) => Some((y, Op::MulAdd(a, b, x as u32))),
                (None, Some((a, b))) => Some((x, Op::MulAdd(a, b, y as u32))),
                _ => None,
            },
            Instr::Binary(Binary::Sub, x, y) => match (product(x), product(y)) {
                (Some((a, b)), _) => Some((x, Op::MulSub(a, b, y as u32))),
                (None, Some((a, b))) => Some((y, Op::SubMul(a, b, x as u32))),
                _ => None,
            },
            _ => None,
        };
        if let Some((p, op)) = op {
            absorbed[p] = true;
            fused[i] = Some(op);
        }
    }
    (lead..instr.len())
        .filter(|&i| !absorbed[i])
        .map(|i| (fused[i].unwrap_or_else(|| Op::of(instr[i])), i as u32))
        .unzip()
}

fn set(map: &mut Vec<Option<usize>>, w: usize, slot: usize) {
    if map.len() <= w {
        map.resize(w + 1, None);
    }
    map[w] = Some(slot);
}

/// 1 where the real part satisfies `pred`, else 0 (a constant).
fn indicator<T: Scalar>(a: T, b: T, pred: impl Fn(f64, f64) -> bool) -> T {
    a.select(b, pred, T::from(1.0), T::zero())
}

fn apply_unary<T: Scalar>(op: Unary, a: T) -> T {
    use Unary::*;
    match op {
        Neg => -a,
        Sq => a * a,
        Twice => a * 2.0,
        Inv => a.recip(),
        Sqrt => a.sqrt(),
        Exp => a.exp(),
        Log => a.ln(),
        Log1p => a.log1p(),
        Expm1 => a.expm1(),
        Sin => a.sin(),
        Cos => a.cos(),
        Tan => a.tan(),
        Asin => a.asin(),
        Acos => a.acos(),
        Atan => a.atan(),
        Sinh => a.sinh(),
        Cosh => a.cosh(),
        Tanh => a.tanh(),
        Asinh => a.asinh(),
        Acosh => a.acosh(),
        Atanh => a.atanh(),
        Fabs => a.abs(),
        Sign => a.sign(),
        Floor => a.floor(),
        Ceil => a.ceil(),
        Not => indicator(a, T::zero(), |x, _| x == 0.0),
        Powc(c) => a.powf(c),
    }
}

fn apply_binary<T: Scalar>(op: Binary, a: T, b: T) -> T {
    use Binary::*;
    match op {
        Add => a + b,
        Sub => a - b,
        Mul => a * b,
        Div => a / b,
        Pow => a.pow(b),
        Atan2 => a.atan2(b),
        Fmin => a.min(b),
        Fmax => a.max(b),
        Hypot => (a * a + b * b).sqrt(),
        Copysign => {
            a.abs()
                * indicator(b, T::zero(), |y, _| y.is_sign_negative())
                    .map(|s| [1.0 - 2.0 * s, 0.0, 0.0])
        }
        IfElseZero => b * indicator(a, T::zero(), |c, _| c != 0.0),
        Lt => indicator(a, b, |x, y| x < y),
        Le => indicator(a, b, |x, y| x <= y),
        Eq => indicator(a, b, |x, y| x == y),
        Ne => indicator(a, b, |x, y| x != y),
        And => indicator(a, b, |x, y| x != 0.0 && y != 0.0),
        Or => indicator(a, b, |x, y| x != 0.0 || y != 0.0),
    }
}

/// `∂v/∂a` of a unary instruction with operand `a` and value `v`.
fn unary_partial<T: Scalar>(op: Unary, a: T, v: T) -> T {
    use Unary::*;
    let one = T::from(1.0);
    match op {
        Neg => -one,
        Sq => a * 2.0,
        Twice => T::from(2.0),
        Inv => -(v * v),
        Sqrt => (v * 2.0).recip(),
        Exp => v,
        Log => a.recip(),
        Log1p => (a + one).recip(),
        Expm1 => v + one,
        Sin => a.cos(),
        Cos => -a.sin(),
        Tan => one + v * v,
        Asin => (one - a * a).sqrt().recip(),
        Acos => -(one - a * a).sqrt().recip(),
        Atan => (one + a * a).recip(),
        Sinh => a.cosh(),
        Cosh => a.sinh(),
        Tanh => one - v * v,
        Asinh => (one + a * a).sqrt().recip(),
        Acosh => (a * a - one).sqrt().recip(),
        Atanh => (one - a * a).recip(),
        Fabs => a.select(T::zero(), |x, _| x < 0.0, -one, one),
        Sign | Floor | Ceil | Not => T::zero(),
        Powc(c) => a.powf(c - 1.0) * c,
    }
}

/// `(∂v/∂a, ∂v/∂b)` of a binary instruction with value `v`.
fn binary_partials<T: Scalar>(op: Binary, a: T, b: T, v: T) -> (T, T) {
    use Binary::*;
    let (zero, one) = (T::zero(), T::from(1.0));
    match op {
        Add => (one, one),
        Sub => (one, -one),
        Mul => (b, a),
        Div => {
            let r = b.recip();
            (r, -(v * r))
        }
        Pow => (b * a.pow(b - one), v * a.ln()),
        Atan2 => {
            let r = (a * a + b * b).recip();
            (b * r, -(a * r))
        }
        Fmin => (
            indicator(a, b, |x, y| x <= y),
            indicator(a, b, |x, y| x > y),
        ),
        Fmax => (
            indicator(a, b, |x, y| x >= y),
            indicator(a, b, |x, y| x < y),
        ),
        Hypot => (a / v, b / v),
        Copysign => {
            let s = indicator(a, b, |x, y| x.is_sign_negative() != y.is_sign_negative());
            (one - s * 2.0, zero)
        }
        IfElseZero => (zero, indicator(a, zero, |c, _| c != 0.0)),
        Lt | Le | Eq | Ne | And | Or => (zero, zero),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::jet::Jet;

    fn raw(op: &str, inputs: &[usize], outputs: &[usize], constant: f64) -> RawInstr {
        RawInstr {
            op: op.into(),
            inputs: inputs.to_vec(),
            outputs: outputs.to_vec(),
            constant,
        }
    }

    /// casadi's listing of `[sin(x0)·p0 + 3.5, atan2(x1, u) + x0³ + fmax(x0, p1)]`
    /// (the slot reuse is casadi's own).
    fn example() -> Tape {
        let r = vec![
            raw("INPUT", &[0, 0], &[0], 0.0),
            raw("SIN", &[0], &[1], 0.0),
            raw("INPUT", &[2, 0], &[2], 0.0),
            raw("MUL", &[1, 2], &[1], 0.0),
            raw("CONST", &[], &[2], 3.5),
            raw("ADD", &[1, 2], &[1], 0.0),
            raw("OUTPUT", &[1], &[0, 0], 0.0),
            raw("INPUT", &[0, 1], &[1], 0.0),
            raw("INPUT", &[1, 0], &[2], 0.0),
            raw("ATAN2", &[1, 2], &[1], 0.0),
            raw("SQ", &[0], &[2], 0.0),
            raw("MUL", &[0, 2], &[2], 0.0),
            raw("ADD", &[1, 2], &[1], 0.0),
            raw("INPUT", &[2, 1], &[2], 0.0),
            raw("FMAX", &[0, 2], &[0], 0.0),
            raw("ADD", &[1, 0], &[1], 0.0),
            raw("OUTPUT", &[1], &[0, 1], 0.0),
        ];
        Tape::from_casadi([2, 1, 2], 2, &r).unwrap()
    }

    fn reference(x: [f64; 2], u: f64, p: [f64; 2]) -> [f64; 2] {
        [
            x[0].sin() * p[0] + 3.5,
            x[1].atan2(u) + x[0].powi(3) + x[0].max(p[1]),
        ]
    }

    #[test]
    fn the_tape_evaluates_casadis_program_despite_slot_reuse() {
        let t = example();
        let (x, u, p) = ([0.7, -0.4], [1.3], [2.0, 0.1]);
        let mut out = [0.0; 2];
        t.eval([&x, &u, &p], &mut out, &mut Vec::new());
        let want = reference(x, u[0], p);
        assert!((out[0] - want[0]).abs() < 1e-15 && (out[1] - want[1]).abs() < 1e-15);
    }

    #[test]
    fn the_reverse_sweep_is_the_transpose_of_the_forward_jacobian() {
        let t = example();
        let (x, u, p) = ([0.7, -0.4], [1.3], [2.0, 0.1]);
        // forward Jacobian: 5 tangent directions
        let s = |v: f64, i: usize| Jet::<5>::variable(v, i);
        let (xd, ud, pd) = (
            [s(x[0], 0), s(x[1], 1)],
            [s(u[0], 2)],
            [s(p[0], 3), s(p[1], 4)],
        );
        let mut yd = [Jet::<5>::constant(0.0); 2];
        t.eval([&xd, &ud, &pd], &mut yd, &mut Vec::new());
        let lambda = [0.3, -1.7];
        let (mut gx, mut gu, mut gp) = ([0.0; 2], [0.0; 1], [0.0; 2]);
        t.vjp(
            [&x, &u, &p],
            &lambda,
            [&mut gx, &mut gu, &mut gp],
            &mut Vec::new(),
            &mut Vec::new(),
        );
        let g: Vec<f64> = gx.iter().chain(&gu).chain(&gp).copied().collect();
        for (j, gj) in g.iter().enumerate() {
            let want = lambda[0] * yd[0].eps[j] + lambda[1] * yd[1].eps[j];
            assert!((gj - want).abs() < 1e-14, "{j}: {gj} vs {want}");
        }
    }

    #[test]
    fn the_interpreter_runs_inputs_then_constants_then_operations_on_earlier_slots() {
        let t = example();
        let (ni, nc) = (t.inputs.len(), t.consts.len());
        // sin(x0)·p0 + 3.5 and x0·x0² + atan2(..) fuse: 9 instructions, 7 operations
        assert_eq!((ni, nc, t.ops.len(), t.instr.len()), (5, 1, 7, 15));
        assert_eq!(t.inputs, vec![(0, 0), (2, 0), (0, 1), (1, 0), (2, 1)]);
        assert!(t.instr[..ni]
            .iter()
            .all(|i| matches!(i, Instr::Input { .. })));
        assert_eq!(t.instr[ni], Instr::Const(3.5));
        let fused = t.ops.iter().filter(|o| matches!(o, Op::MulAdd(..))).count();
        assert_eq!(fused, 2);
        for (op, &slot) in t.ops.iter().zip(&t.dst) {
            let operands = match *op {
                Op::MulAdd(a, b, c) | Op::MulSub(a, b, c) | Op::SubMul(a, b, c) => vec![a, b, c],
                Op::Add(a, b) | Op::Sub(a, b) | Op::Mul(a, b) | Op::Div(a, b) => vec![a, b],
                Op::Binary(_, a, b) => vec![a, b],
                Op::Neg(a) | Op::Sq(a) | Op::Twice(a) | Op::Unary(_, a) => vec![a],
            };
            assert!(operands.iter().all(|&a| a < slot), "{op:?} at {slot}");
            if !matches!(op, Op::MulAdd(..)) {
                assert_eq!(Op::of(t.instr[slot as usize]), *op);
            }
        }
        assert_eq!(
            t.used_inputs(),
            [vec![true, true], vec![true], vec![true, true]]
        );
    }

    #[test]
    fn a_tape_round_trips_through_json_and_bad_json_is_a_clear_error() {
        let text = r#"{"sizes": [1, 1, 1], "n_out": 1, "instructions": [
            ["INPUT", [0, 0], [0], 0.0], ["INPUT", [2, 0], [1], 0.0],
            ["MUL", [0, 1], [0], 0.0], ["OUTPUT", [0], [0, 0], 0.0]]}"#;
        let t = Tape::from_json(text).unwrap();
        let mut out = [0.0];
        t.eval([&[3.0], &[0.0], &[2.5]], &mut out, &mut Vec::new());
        assert_eq!(out[0], 7.5);
        for (bad, why) in [
            ("{", "EOF"),
            (
                r#"{"sizes": [1, 1], "n_out": 1, "instructions": []}"#,
                "sizes has 2 entries",
            ),
            (
                r#"{"sizes": [1, 1, 1], "instructions": []}"#,
                "no integer n_out",
            ),
            (
                r#"{"sizes": [1, 1, 1], "n_out": 1, "instructions": [[1, [], [], 0]]}"#,
                "has no op",
            ),
        ] {
            let e = Tape::from_json(bad).unwrap_err().to_string();
            assert!(e.contains("tape JSON") && e.contains(why), "{e}");
        }
    }

    #[test]
    fn unsupported_and_malformed_programs_are_clear_errors() {
        let e = Tape::from_casadi(
            [1, 0, 0],
            1,
            &[
                raw("INPUT", &[0, 0], &[0], 0.0),
                raw("ERF", &[0], &[1], 0.0),
            ],
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("OP_ERF") && e.contains("instruction 1"), "{e}");
        let e = Tape::from_casadi([1, 0, 0], 1, &[raw("SIN", &[3], &[0], 0.0)])
            .unwrap_err()
            .to_string();
        assert!(e.contains("read before it is written"), "{e}");
        let e = Tape::from_casadi([1, 0, 0], 1, &[raw("INPUT", &[0, 4], &[0], 0.0)])
            .unwrap_err()
            .to_string();
        assert!(e.contains("argument 0, entry 4"), "{e}");
    }
}
