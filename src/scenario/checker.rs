//! The checks a scenario file's values go through, shared by its sections.

use crate::error::{Error, Result};
use std::path::Path;

/// Validates a scenario file's values, each error naming the file and the field.
pub(super) struct Checker<'a> {
    path: &'a Path,
}

impl<'a> Checker<'a> {
    pub(super) fn new(path: &'a Path) -> Self {
        Self { path }
    }
    pub(super) fn fail(&self, field: &str, message: impl std::fmt::Display) -> Error {
        Error::bad_input(self.path, format!("{field}: {message}"))
    }
    pub(super) fn finite(&self, field: &str, v: f64) -> Result<f64> {
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.fail(field, format!("must be a finite number, found {v}")))
        }
    }
    pub(super) fn positive(&self, field: &str, v: f64) -> Result<f64> {
        self.finite(field, v)?;
        if v > 0.0 {
            Ok(v)
        } else {
            Err(self.fail(field, format!("must be positive, found {v}")))
        }
    }
    pub(super) fn non_negative(&self, field: &str, v: f64) -> Result<f64> {
        self.finite(field, v)?;
        if v >= 0.0 {
            Ok(v)
        } else {
            Err(self.fail(field, format!("must not be negative, found {v}")))
        }
    }
}
