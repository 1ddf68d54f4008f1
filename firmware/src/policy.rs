//! `policy`: under construction.
