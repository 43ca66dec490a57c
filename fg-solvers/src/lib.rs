//! fg-solvers: Gauss-Newton, Levenberg-Marquardt and constrained optimisation on sparse
//! factorisations, as registered plugins. It holds nothing yet.
