//! Layer 2, linear algebra: sparse matrices ([`sparse`]: triplets, CSC), the linear solvers
//! ([`solvers`]), SIMD lanes ([`lanes`]) and lane pairs (`pair`), dual and nested dual numbers
//! ([`dual`], [`nested_dual`]) and the one constraint the solvers enforce ([`constraint`]).
//! Nothing about models: it imports only `error` and `memory`.

pub mod constraint;
pub mod dual;
pub mod lanes;
pub mod nested_dual;
pub(crate) mod pair;
pub mod solvers;
pub mod sparse;
