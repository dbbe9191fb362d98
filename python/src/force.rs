//! A force term written in Python: a callable `force(t, x, v) -> f` with `x`, `v` and the
//! returned `f` of shape `(nv,)` (the state's coordinates as `stiffbench` lays them out: `dim`
//! numbers per particle, fixed ones included), added to the scene's forces for the explicit
//! integrators (it has no Jacobian, so the implicit ones are refused).
//!
//! Overhead per force evaluation, in counts: one GIL acquisition (the step loop runs with the
//! GIL released), two numpy arrays made by copying `x` and `v` (2 allocations of `nv` doubles),
//! one Python call, one read of the returned array (checked for dtype float64 and length `nv`),
//! `nv` additions. An error inside the callable (or a bad result) is kept, the force is made NaN
//! so that the run ends at that step as diverged, and the error is raised when the run returns.
//! Its energy is unknown: the energy watch is off for such runs ([`PyForce::energy_scale`]).

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1, PyUntypedArrayMethods};
use pyo3::prelude::*;
use std::sync::{Arc, Mutex};
use stiffbench::model::{Force, ForceDecl, ForceJacobian};

/// The Python callable as a [`Force`] term named `python`.
pub struct PyForce {
    callable: Py<PyAny>,
    /// the first error the callable raised (shared with the caller, who raises it)
    pub error: Arc<Mutex<Option<PyErr>>>,
}

/// Where a [`PyForce`] keeps its error.
pub type ErrorSlot = Arc<Mutex<Option<PyErr>>>;

/// The error kept in `slot`, if any (taken).
pub fn take_error(slot: &ErrorSlot) -> Option<PyErr> {
    slot.lock().unwrap_or_else(|p| p.into_inner()).take()
}

impl PyForce {
    /// The term of `callable` and the slot of its error.
    pub fn new(callable: Py<PyAny>) -> (Self, ErrorSlot) {
        let error = ErrorSlot::default();
        (
            PyForce {
                callable,
                error: error.clone(),
            },
            error,
        )
    }

    fn call(&self, py: Python<'_>, t: f64, x: &[f64], v: &[f64], f: &mut [f64]) -> PyResult<()> {
        let xa = PyArray1::from_slice(py, x);
        let va = PyArray1::from_slice(py, v);
        let out = self.callable.bind(py).call1((t, xa, va))?;
        let arr: PyReadonlyArray1<f64> = out.extract().map_err(|_| {
            pyo3::exceptions::PyValueError::new_err("force: must return a float64 array of shape (nv,)")
        })?;
        if arr.len() != f.len() {
            return Err(pyo3::exceptions::PyValueError::new_err(format!(
                "force: returned {} numbers, the state has {}",
                arr.len(),
                f.len()
            )));
        }
        for (fi, a) in f.iter_mut().zip(arr.as_slice()?) {
            *fi += a;
        }
        Ok(())
    }
}

impl Force for PyForce {
    fn name(&self) -> &str {
        "python"
    }
    fn declared(&self) -> ForceDecl {
        ForceDecl {
            elements: 1,
            variational: false,
            velocity_dependent: true,
            symmetric_exact: false,
            symmetric_projected: false,
        }
    }
    fn add_force(&self, t: f64, x: &[f64], v: &[f64], f: &mut [f64]) {
        let mut failed = self.error.lock().unwrap_or_else(|p| p.into_inner());
        if failed.is_none() {
            if let Err(e) = Python::attach(|py| self.call(py, t, x, v, f)) {
                *failed = Some(e);
            }
        }
        if failed.is_some() {
            f.iter_mut().for_each(|fi| *fi = f64::NAN);
        }
    }
    /// Unknown, so infinite: the energy watch does not end a run with a Python force (whose
    /// energy it cannot judge); non-finite states and failed steps still do.
    fn energy_scale(&self, _x: &[f64]) -> f64 {
        f64::INFINITY
    }
    fn jacobian(&self) -> Option<&dyn ForceJacobian> {
        None
    }
}
