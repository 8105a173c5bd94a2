//! Table-1 evaluation.
