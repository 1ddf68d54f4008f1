//! `controller`: under construction.
