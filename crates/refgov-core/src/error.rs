//! Construction-time errors. The per-sample step never fails: it reports through its status.

use core::fmt;

/// What is wrong with the data given to a constructor or a simulation.
#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// An argument has the wrong size: `(argument, expected, got)`.
    Shape(&'static str, usize, usize),
    /// An argument holds a NaN or an infinity (or a magnitude above [`crate::INPUT_LIMIT`]).
    NonFinite(&'static str),
    /// An argument is out of its allowed range; the message says which range.
    Range(&'static str, &'static str),
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Shape(arg, want, got) => {
                write!(f, "{arg}: expected {want} entries, got {got}")
            }
            Error::NonFinite(arg) => write!(f, "{arg}: contains a non-finite or huge value"),
            Error::Range(arg, why) => write!(f, "{arg}: {why}"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for Error {}

/// Checks that every value is finite and within [`crate::INPUT_LIMIT`].
pub(crate) fn check_finite<'a>(
    arg: &'static str,
    values: impl IntoIterator<Item = &'a f64>,
) -> Result<(), Error> {
    if values
        .into_iter()
        .all(|v| v.is_finite() && v.abs() <= crate::INPUT_LIMIT)
    {
        Ok(())
    } else {
        Err(Error::NonFinite(arg))
    }
}
