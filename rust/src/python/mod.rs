//! Python bindings (`fimrs._core`): a thin layer of numpy conversion, shape
//! checks and error mapping over the core. Heavy calls release the GIL.

pub mod convert;
pub mod detection;
pub mod feedback;
pub mod fisher;
pub mod models;
pub mod qp;
pub mod tape;
pub mod ukf;

use pyo3::prelude::*;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    crate::interrupt::set_hook(convert::interrupt_hook);
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("FimrsError", py.get_type::<convert::FimrsError>())?;
    m.add("NumericalError", py.get_type::<convert::NumericalError>())?;
    m.add("QUATERNION_TOLERANCE", crate::model::QUATERNION_TOLERANCE)?;
    m.add_class::<models::PyRigidBody6>()?;
    m.add_class::<models::PyPlanar3>()?;
    m.add_class::<models::PyTapeModel>()?;
    m.add_class::<models::PyRollout>()?;
    m.add_function(wrap_pyfunction!(fisher::fisher_information, m)?)?;
    m.add_function(wrap_pyfunction!(fisher::info_cost, m)?)?;
    m.add_class::<qp::PyQpStage>()?;
    m.add_function(wrap_pyfunction!(fisher::info_gauss_newton, m)?)?;
    m.add_class::<tape::PyTape>()?;
    m.add_class::<ukf::PyUkf>()?;
    m.add_function(wrap_pyfunction!(ukf::restore_ukf, m)?)?;
    m.add_class::<ukf::PyUkfHistory>()?;
    m.add_class::<detection::PyChangeDetector>()?;
    m.add_function(wrap_pyfunction!(feedback::lqr_gains, m)?)?;
    m.add_function(wrap_pyfunction!(feedback::fly_closed_loop, m)?)?;
    Ok(())
}
