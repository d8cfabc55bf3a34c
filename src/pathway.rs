//! pathway (to be written).
