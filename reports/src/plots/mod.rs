//! The figures, each a generic drawing function over a plotters backend and the plain data it draws.

pub(crate) mod compare;
pub(crate) mod landscape;
pub(crate) mod loads;
pub(crate) mod robot;
pub(crate) mod trajectory;
