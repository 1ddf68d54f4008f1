//! `fd`: under construction.
