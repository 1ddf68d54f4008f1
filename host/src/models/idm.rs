//! `idm`: under construction.
