//! aperture (to be written).
