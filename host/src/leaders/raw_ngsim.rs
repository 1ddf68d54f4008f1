//! `raw_ngsim`: under construction.
