//! `fuel`: under construction.
