//! Python class `fimrs._core.Tape`: a casadi `SX` function's instruction list
//! evaluated and differentiated by the Rust tape.

use super::convert::{array, vector, IntoPyResult};
use crate::jet::Jet;
use crate::model::tape::{RawInstr, Tape};
use numpy::PyArrayDyn;
use pyo3::prelude::*;

/// The tape of ``y = f(x, u, theta)`` read from a casadi ``SX`` function.
///
/// Built by :func:`fimrs.tape.from_casadi`; evaluates ``f``, its forward
/// Jacobians and its vector-Jacobian product in Rust on the same scalar types
/// as the built-in models.
///
/// Parameters
/// ----------
/// sizes : tuple of int
///     ``(nx, nu, ntheta)``.
/// n_out : int
///     Output size.
/// instructions : list of tuple
///     ``(op, inputs, outputs, constant)`` per casadi instruction, ``op`` the
///     operation's name without ``OP_``.
#[pyclass(name = "Tape", module = "fimrs._core", frozen)]
pub struct PyTape {
    pub tape: Tape,
    /// The instructions as given (pickling rebuilds from them).
    raw: Vec<Raw>,
}

type Raw = (String, Vec<usize>, Vec<usize>, f64);

impl PyTape {
    fn args(
        &self,
        x: &Bound<'_, PyAny>,
        u: &Bound<'_, PyAny>,
        theta: &Bound<'_, PyAny>,
    ) -> PyResult<[Vec<f64>; 3]> {
        let [nx, nu, np] = self.tape.sizes();
        Ok([
            vector(x, "x", nx)?,
            vector(u, "u", nu)?,
            vector(theta, "theta", np)?,
        ])
    }
}

#[pymethods]
impl PyTape {
    #[new]
    fn py_new(
        sizes: (usize, usize, usize),
        n_out: usize,
        instructions: Vec<Raw>,
    ) -> PyResult<Self> {
        let raw: Vec<RawInstr> = instructions
            .iter()
            .map(|(op, inputs, outputs, constant)| RawInstr {
                op: op.clone(),
                inputs: inputs.clone(),
                outputs: outputs.clone(),
                constant: *constant,
            })
            .collect();
        let tape = Tape::from_casadi([sizes.0, sizes.1, sizes.2], n_out, &raw).py()?;
        Ok(Self {
            tape,
            raw: instructions,
        })
    }

    /// Pickles as its sizes and instruction list.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, pyo3::types::PyTuple>> {
        let py = slf.py();
        let me = slf.get();
        let [a, b, c] = me.tape.sizes();
        let args = ((a, b, c), me.tape.n_out(), me.raw.clone()).into_pyobject(py)?;
        pyo3::types::PyTuple::new(py, [slf.get_type().into_any(), args.into_any()])
    }

    /// ``(nx, nu, ntheta)``.
    #[getter]
    fn sizes(&self) -> (usize, usize, usize) {
        let [a, b, c] = self.tape.sizes();
        (a, b, c)
    }

    /// Output size.
    #[getter]
    fn n_out(&self) -> usize {
        self.tape.n_out()
    }

    /// Number of (single-assignment) instructions.
    fn __len__(&self) -> usize {
        self.tape.len()
    }

    /// ``f(x, u, theta)``, shape ``(n_out,)``.
    #[pyo3(text_signature = "($self, x, u, theta)")]
    fn eval<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
        theta: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let [x, u, t] = self.args(x, u, theta)?;
        let mut out = vec![0.0; self.tape.n_out()];
        self.tape.eval([&x, &u, &t], &mut out, &mut Vec::new());
        Ok(array(py, out, &[self.tape.n_out()]))
    }

    /// Forward-mode Jacobians ``(df/dx, df/du, df/dtheta)``, each ``(n_out, n)``.
    #[pyo3(text_signature = "($self, x, u, theta)")]
    #[allow(clippy::type_complexity)]
    fn jacobian<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
        theta: &Bound<'py, PyAny>,
    ) -> PyResult<(
        Bound<'py, PyArrayDyn<f64>>,
        Bound<'py, PyArrayDyn<f64>>,
        Bound<'py, PyArrayDyn<f64>>,
    )> {
        let args = self.args(x, u, theta)?;
        let m = self.tape.n_out();
        let mut jac: Vec<Vec<f64>> = args.iter().map(|a| vec![0.0; m * a.len()]).collect();
        let mut work = Vec::new();
        let mut out = vec![Jet::<1>::constant(0.0); m];
        for (arg, a) in args.iter().enumerate() {
            for col in 0..a.len() {
                let seeded: Vec<Vec<Jet<1>>> = args
                    .iter()
                    .enumerate()
                    .map(|(k, v)| {
                        v.iter()
                            .enumerate()
                            .map(|(i, &r)| {
                                if k == arg && i == col {
                                    Jet::variable(r, 0)
                                } else {
                                    Jet::constant(r)
                                }
                            })
                            .collect()
                    })
                    .collect();
                self.tape
                    .eval([&seeded[0], &seeded[1], &seeded[2]], &mut out, &mut work);
                for (row, o) in out.iter().enumerate() {
                    jac[arg][row * a.len() + col] = o.eps[0];
                }
            }
        }
        let mk = |k: usize| array(py, jac[k].clone(), &[m, args[k].len()]);
        Ok((mk(0), mk(1), mk(2)))
    }

    /// Vector-Jacobian product ``(lam @ df/dx, lam @ df/du, lam @ df/dtheta)``
    /// by one reverse sweep.
    #[pyo3(text_signature = "($self, x, u, theta, lam)")]
    #[allow(clippy::type_complexity)]
    fn vjp<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
        theta: &Bound<'py, PyAny>,
        lam: &Bound<'py, PyAny>,
    ) -> PyResult<(
        Bound<'py, PyArrayDyn<f64>>,
        Bound<'py, PyArrayDyn<f64>>,
        Bound<'py, PyArrayDyn<f64>>,
    )> {
        let [x, u, t] = self.args(x, u, theta)?;
        let lam = vector(lam, "lam", self.tape.n_out())?;
        let (mut gx, mut gu, mut gt) = (vec![0.0; x.len()], vec![0.0; u.len()], vec![0.0; t.len()]);
        self.tape.vjp(
            [&x, &u, &t],
            &lam,
            [&mut gx, &mut gu, &mut gt],
            &mut Vec::new(),
            &mut Vec::new(),
        );
        let (nx, nu, np) = (gx.len(), gu.len(), gt.len());
        Ok((
            array(py, gx, &[nx]),
            array(py, gu, &[nu]),
            array(py, gt, &[np]),
        ))
    }

    fn __repr__(&self) -> String {
        let [a, b, c] = self.tape.sizes();
        format!(
            "Tape(nx={a}, nu={b}, ntheta={c}, n_out={}, instructions={})",
            self.tape.n_out(),
            self.tape.len()
        )
    }
}
