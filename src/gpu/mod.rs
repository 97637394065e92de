//! The GPU mapper: WGSL kernels for the network and the rotated fusion (shaders/).
