//! `dataset`: under construction.
