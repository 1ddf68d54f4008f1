//! `slcan`: under construction.
