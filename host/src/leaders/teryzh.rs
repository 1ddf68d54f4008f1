//! `teryzh`: under construction.
