//! Python bindings of mote: the private module `mote._mote`, wrapped by the `mote` package.

mod convert;
mod errors;
mod force;
mod integrators;
mod report;
mod scene;
mod scenefile;
mod shapes;
mod signals;
mod simulation;

use pyo3::prelude::*;

#[pymodule]
fn _mote(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<scene::PyScene>()?;
    m.add_class::<scenefile::PySceneFile>()?;
    m.add_class::<simulation::PySimulation>()?;
    m.add_class::<simulation::PyState>()?;
    m.add_class::<simulation::PyStepStats>()?;
    m.add_class::<simulation::PyTrajectory>()?;
    m.add_class::<simulation::PyEnergy>()?;
    m.add_class::<shapes::PyShape>()?;
    m.add_class::<shapes::PyMaterial>()?;
    m.add_function(wrap_pyfunction!(shapes::_material, m)?)?;
    m.add_class::<report::PyProblem>()?;
    m.add_class::<integrators::PyForwardEuler>()?;
    m.add_class::<integrators::PySymplecticEuler>()?;
    m.add_class::<integrators::PyVelocityVerlet>()?;
    m.add_class::<integrators::PyRk4>()?;
    m.add_class::<integrators::PyBackwardEuler>()?;
    m.add_class::<integrators::PyImplicitMidpoint>()?;
    m.add_class::<integrators::PyTsit5>()?;
    m.add_class::<integrators::PyDop853>()?;
    m.add_class::<integrators::PyTrBdf2>()?;
    m.add_class::<integrators::PyKenCarp4>()?;
    m.add_class::<integrators::PyNewtonOptions>()?;
    m.add_class::<integrators::PyHessian>()?;
    m.add_class::<integrators::PyLinearSolver>()?;
    m.add_function(wrap_pyfunction!(integrators::integrators, m)?)?;
    m.add_function(wrap_pyfunction!(shapes::_make_shape, m)?)?;
    m.add_function(wrap_pyfunction!(shapes::_read_obj, m)?)?;
    m.add_function(wrap_pyfunction!(scene::_scene_from_ops, m)?)?;
    m.add_class::<scene::PyLoadedScene>()?;
    m.add_function(wrap_pyfunction!(scene::_scene_data, m)?)?;
    m.add_function(wrap_pyfunction!(simulation::_simulation_from, m)?)?;
    m.add_function(wrap_pyfunction!(errors::_panic_in, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
