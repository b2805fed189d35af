//! Layer 7, input and output: numbers and tables ([`output`]), OBJ frames ([`obj`]), the files of
//! a `pbm simulate` run ([`run_output`]), plots ([`plot`]) and the software renderer
//! ([`render`]). Imports only the layers below (up to `analysis`).

pub mod obj;
pub mod output;
pub mod plot;
pub mod render;
pub mod run_output;
