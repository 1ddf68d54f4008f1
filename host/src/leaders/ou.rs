//! `ou`: under construction.
