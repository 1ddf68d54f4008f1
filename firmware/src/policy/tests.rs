//! Unit tests of the policy blob, forward pass and kernels.
extern crate std;
