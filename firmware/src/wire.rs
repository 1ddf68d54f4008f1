//! `wire`: under construction.
