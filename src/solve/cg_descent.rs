//! Hager-Zhang nonlinear conjugate gradient (CG_DESCENT). (Stub: to be written.)
