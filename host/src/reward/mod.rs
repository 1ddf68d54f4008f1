//! `reward`: under construction.
